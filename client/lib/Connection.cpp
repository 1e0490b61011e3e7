#include "client/lib/Connection.h"

namespace shardmesh::client {

StatusOr<Connection> Open(const Endpoint& e) {
  Connection c;
  if (e.server.empty()) {
    server::ServerOptions so;
    so.listen = "";  // in-process only
    SHARDMESH_ASSIGN_OR_RETURN(c.local, server::Server::Start(so));
    c.client = std::make_unique<Client>(c.local->InProcessChannel());
    c.where = "in-process server";
    return c;
  }
  ConnectOptions co;
  co.target = e.server;
  co.tls = e.tls || !e.root_ca.empty();
  co.root_ca = e.root_ca;
  SHARDMESH_ASSIGN_OR_RETURN(c.client, Client::Connect(co));
  c.where = e.server;
  return c;
}

}  // namespace shardmesh::client
