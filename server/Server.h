// shardmesh: a running server: the Service behind a grpc::Server with the grpc.health.v1
// health service, server reflection, optional TLS (and client certificates), and graceful
// shutdown. Used by server/main.cpp, by tests and benchmarks (with `listen` empty it serves
// only in-process channels), and by `shardmesh replay --in-process`.
#pragma once

#include "server/Service.h"

#include <thread>

#include <condition_variable>

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

namespace shardmesh::server {

struct ServerOptions {
  std::string listen = "127.0.0.1:50051";  ///< HOST:PORT; port 0 = pick a free one; empty = in-process only
  Limits limits;
  int worker_threads = 0;       ///< 0 = hardware threads
  BackendChoice backend = BackendChoice::Auto;  ///< where sessions extract (auto: the GPU when present)
  std::string state_dir;        ///< empty = no persistence
  // TLS: PEM file paths. With cert and key set the server speaks TLS only; with client_ca
  // set it also requires client certificates signed by that CA.
  std::string tls_cert, tls_key, tls_client_ca;
  /// Allow listening on non-loopback addresses (otherwise refused with FAILED_PRECONDITION).
  bool allow_remote = false;
  /// Access key: when set, CreateSession and ListSessions need metadata x-shardmesh-auth-key
  /// with this value (UNAUTHENTICATED otherwise); the health service stays open.
  std::string auth_key;
};

class Server {
 public:
  static StatusOr<std::unique_ptr<Server>> Start(const ServerOptions& options);
  ~Server();  ///< Shutdown()

  /// The port bound (0 when in-process only).
  int port() const { return port_; }
  std::string address() const;
  /// A channel to this server inside the process (no sockets).
  std::shared_ptr<grpc::Channel> InProcessChannel();
  Service& service() { return *service_; }

  /// Graceful: streams finish their in-flight frames and end with UNAVAILABLE, then the
  /// server stops (calls still running after `grace_s` are cancelled). Idempotent.
  void Shutdown(double grace_s = 5.0);
  /// Blocks until Shutdown has completed (from another thread or a signal handler's helper).
  void Wait();

 private:
  Server() = default;
  std::unique_ptr<Service> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::string host_;
  std::mutex mu_;
  bool shut_ = false;
  // The accept check (Limits::self_check_s): its thread, woken to stop by Shutdown.
  void SelfCheckLoop(double period_s);
  std::thread self_check_;
  std::condition_variable self_check_cv_;
};

/// Whether a server on the loopback address `host` (an IPv4 or IPv6 literal) at `port` takes a
/// connection and answers within 2 s: HTTP/2's client preface is sent, and anything back, or
/// the close a TLS server gives a preface it cannot read, counts. A server whose accept loop
/// is stuck leaves the connection unanswered (the kernel's backlog took it). The server's
/// self-check (Limits::self_check_s) uses it on its own port.
bool AnswersOn(const std::string& host, int port);

/// True for 127.0.0.0/8, ::1, localhost and unix: addresses.
bool IsLoopback(const std::string& host_port);
/// Reads a whole (PEM) file; Unavailable naming it.
StatusOr<std::string> ReadTextFile(const std::string& path);

}  // namespace shardmesh::server
