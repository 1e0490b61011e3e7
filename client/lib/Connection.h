// shardmesh: one way for every command to reach the service: a remote server (HOST:PORT,
// optionally TLS) or, when no address is given, a server started inside this process and
// reached through its in-process channel (no sockets). Used by replay, sim and demo.
#pragma once

#include "client/lib/Client.h"
#include "server/Server.h"

#include <memory>
#include <string>
#include <utility>

namespace shardmesh::client {

struct Endpoint {
  Endpoint(std::string server_ = "", bool tls_ = false, std::string root_ca_ = "")
      : server(std::move(server_)), tls(tls_), root_ca(std::move(root_ca_)) {}
  std::string server;  ///< HOST:PORT; empty = an in-process server
  bool tls = false;
  std::string root_ca;  ///< PEM file of the server's CA (implies TLS)
  /// PEM files of a client certificate and its key, for servers started with
  /// --tls-client-ca (imply TLS; both or neither).
  std::string client_cert, client_key;
  /// The in-process server's extraction backend (a remote server has its own --backend).
  BackendChoice backend = BackendChoice::Auto;
};

struct Connection {
  std::unique_ptr<server::Server> local;  ///< set for an in-process server
  std::unique_ptr<Client> client;
  std::string where;  ///< "in-process server" or the address, for messages
};

StatusOr<Connection> Open(const Endpoint& endpoint);

}  // namespace shardmesh::client
