// shardmesh-server: the long-running service (docs/protocol.md).
//   shardmesh-server [--listen 127.0.0.1:50051] [--state-dir DIR] [--tls-cert F --tls-key F
//                    [--tls-client-ca F]] [--threads N] [--max-sessions N] ...
// SIGINT/SIGTERM shut down gracefully: in-flight frames finish, streams end with UNAVAILABLE.
#include "core/extract/Backend.h"
#include "server/Server.h"

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <thread>

namespace {
volatile std::sig_atomic_t g_signal = 0;
void OnSignal(int s) { g_signal = s; }
}  // namespace

int main(int argc, char** argv) {
  shardmesh::server::ServerOptions o;
  CLI::App app{"shardmesh-server: fracture surfaces as a service"};
  app.add_option("--listen", o.listen, "HOST:PORT to listen on (port 0 picks a free one)")->capture_default_str();
  app.add_flag("--allow-remote", o.allow_remote, "Allow non-loopback listen addresses");
  app.add_option("--state-dir", o.state_dir, "Persist sessions here; they survive restarts");
  app.add_option("--tls-cert", o.tls_cert, "PEM server certificate (enables TLS)");
  app.add_option("--tls-key", o.tls_key, "PEM server private key");
  app.add_option("--tls-client-ca", o.tls_client_ca, "PEM CA; clients must present a certificate it signed");
  std::string auth_key_file;
  app.add_option("--auth-key-file", auth_key_file,
                 "File holding an access key (its first line): CreateSession and ListSessions then need it "
                 "(metadata x-shardmesh-auth-key); the health service stays open");
  app.add_option("--max-pending-creates", o.limits.max_pending_creates, "CreateSession calls under way at once")
      ->capture_default_str();
  app.add_option("--stall-timeout", o.limits.stall_timeout_s,
                 "Seconds without a message after which a frame under way ends its stream (DEADLINE_EXCEEDED)")
      ->capture_default_str();
  app.add_option("--self-check", o.limits.self_check_s,
                 "Seconds between checks that the server still accepts connections on its port (0: none); "
                 "stuck three times while descriptors are free, it exits with status 3 for its supervisor")
      ->capture_default_str();
  app.add_option("--max-connection-idle", o.limits.max_connection_idle_s,
                 "Seconds after which a connection with no call is closed")
      ->capture_default_str();
  app.add_option("--threads", o.worker_threads, "Worker threads (0 = hardware threads)")->capture_default_str();
  std::string backend = "auto";
  app.add_option("--backend", backend, "Extraction backend: auto | cpu | cuda (auto: the GPU when present)")
      ->capture_default_str();
  app.add_option("--max-sessions", o.limits.max_sessions)->capture_default_str();
  app.add_option("--max-particles", o.limits.max_particles, "Per session")->capture_default_str();
  app.add_option("--max-tets", o.limits.max_tets, "Per session")->capture_default_str();
  app.add_option("--max-memory-mb", [&](const CLI::results_t& r) {
    o.limits.max_memory_bytes = std::stoll(r[0]) << 20;
    return true;
  }, "All sessions together (estimate), MiB; default: half the physical memory");
  app.add_option("--idle-timeout", o.limits.idle_timeout_s, "Seconds before an idle session is closed")->capture_default_str();
  app.add_option("--queue-depth", o.limits.queue_depth, "Unfinished frames per stream")->capture_default_str();
  app.add_option("--resend-frames", o.limits.resend_frames,
                 "Surfaces kept per session for a client that reconnects and resumes (counted in its memory)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--max-chunk-bytes", o.limits.max_chunk_bytes)->capture_default_str();
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace|debug|info|warn|error")->capture_default_str();
  bool json_logs = false;
  app.add_flag("--json-logs", json_logs, "One JSON object per log line");
  CLI11_PARSE(app, argc, argv);
  if (!auth_key_file.empty()) {
    std::ifstream in(auth_key_file);
    if (!in || !std::getline(in, o.auth_key) || o.auth_key.empty()) {
      std::fprintf(stderr, "shardmesh-server: --auth-key-file %s: cannot read a key (the file's first line)\n",
                   auth_key_file.c_str());
      return 2;
    }
  }
  if (auto b = shardmesh::ParseBackend(backend); b.ok()) {
    o.backend = *b;
  } else {
    std::fprintf(stderr, "shardmesh-server: --backend: %s\n", std::string(b.status().message()).c_str());
    return 2;
  }
  spdlog::set_level(spdlog::level::from_str(log_level));
  if (json_logs)
    spdlog::set_pattern(R"({"time":"%Y-%m-%dT%H:%M:%S.%e%z","level":"%l","thread":%t,"msg":"%v"})");
  auto server = shardmesh::server::Server::Start(o);
  if (!server.ok()) {
    std::fprintf(stderr, "shardmesh-server: %s\n", std::string(server.status().message()).c_str());
    return 2;
  }
  // Machine-readable line for scripts and tests that pass port 0.
  std::printf("listening %d\n", (*server)->port());
  std::fflush(stdout);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  while (!g_signal) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  spdlog::info("signal {}: shutting down", int(g_signal));
  (*server)->Shutdown();
  return 0;
}
