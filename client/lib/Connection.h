// shardmesh: one way for every command to reach the service: a remote server (HOST:PORT,
// optionally TLS) or, when no address is given, a server started inside this process and
// reached through its in-process channel (no sockets). Used by replay, sim and demo.
#pragma once

#include "client/lib/Client.h"
#include "server/Server.h"

#include <memory>
#include <string>

namespace shardmesh::client {

struct Endpoint {
  std::string server;  ///< HOST:PORT; empty = an in-process server
  bool tls = false;
  std::string root_ca;  ///< PEM of the server's CA (implies TLS)
};

struct Connection {
  std::unique_ptr<server::Server> local;  ///< set for an in-process server
  std::unique_ptr<Client> client;
  std::string where;  ///< "in-process server" or the address, for messages
};

StatusOr<Connection> Open(const Endpoint& endpoint);

}  // namespace shardmesh::client
