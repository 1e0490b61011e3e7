#include "client/lib/Connection.h"

namespace shardmesh::client {

StatusOr<Connection> Open(const Endpoint& e) {
  Connection c;
  if (e.server.empty()) {
    server::ServerOptions so;
    so.listen = "";  // in-process only
    so.backend = e.backend;
    SHARDMESH_ASSIGN_OR_RETURN(c.local, server::Server::Start(so));
    c.client = std::make_unique<Client>(c.local->InProcessChannel());
    c.where = "in-process server";
    return c;
  }
  ConnectOptions co;
  co.target = e.server;
  if (e.client_cert.empty() != e.client_key.empty())
    return InvalidArgument("a client certificate needs both the certificate and its key (got {} and {})",
                           e.client_cert.empty() ? "none" : e.client_cert, e.client_key.empty() ? "none" : e.client_key);
  co.tls = e.tls || !e.root_ca.empty() || !e.client_cert.empty();
  co.root_ca = e.root_ca;
  co.client_cert = e.client_cert;
  co.client_key = e.client_key;
  SHARDMESH_ASSIGN_OR_RETURN(c.client, Client::Connect(co));
  c.where = e.server;
  return c;
}

}  // namespace shardmesh::client
