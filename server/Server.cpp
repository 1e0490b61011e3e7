#include "server/Server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <unistd.h>

namespace shardmesh::server {

StatusOr<std::string> ReadTextFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return Unavailable("cannot read {}", path);
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

bool IsLoopback(const std::string& hp) {
  if (hp.rfind("unix:", 0) == 0) return true;
  std::string host = hp;
  const auto colon = hp.rfind(':');
  if (colon != std::string::npos) host = hp.substr(0, colon);
  if (!host.empty() && host.front() == '[') host = host.substr(1, host.size() - 2);
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

StatusOr<std::unique_ptr<Server>> Server::Start(const ServerOptions& o) {
  if (!o.listen.empty() && !o.allow_remote && !IsLoopback(o.listen))
    return FailedPrecondition("--listen {} is not a loopback address; pass --allow-remote to serve other hosts",
                              o.listen);
  if (o.tls_cert.empty() != o.tls_key.empty())
    return InvalidArgument("TLS needs both a certificate and a key (got {} and {})", o.tls_cert.empty() ? "none" : o.tls_cert,
                           o.tls_key.empty() ? "none" : o.tls_key);
  if (!o.tls_client_ca.empty() && o.tls_cert.empty())
    return InvalidArgument("--tls-client-ca needs --tls-cert and --tls-key");
  std::unique_ptr<Server> s(new Server());
  std::unique_ptr<StateStore> store;
  if (!o.state_dir.empty()) {
    SHARDMESH_ASSIGN_OR_RETURN(store, StateStore::Open(o.state_dir));
  }
  const int threads = o.worker_threads > 0 ? o.worker_threads : int(std::max(1u, std::thread::hardware_concurrency()));
  Limits limits = o.limits;
  if (limits.max_memory_bytes <= 0) {
    const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
    limits.max_memory_bytes = pages > 0 && page > 0 ? int64_t(pages) * page / 2 : int64_t(8) << 30;
  }
  s->service_ = std::make_unique<Service>(limits, threads, std::move(store), o.backend);
  s->service_->set_auth_key(o.auth_key);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder b;
  if (!o.listen.empty()) {
    std::shared_ptr<grpc::ServerCredentials> creds = grpc::InsecureServerCredentials();
    if (!o.tls_cert.empty()) {
      grpc::SslServerCredentialsOptions ssl;
      SHARDMESH_ASSIGN_OR_RETURN(std::string cert, ReadTextFile(o.tls_cert));
      SHARDMESH_ASSIGN_OR_RETURN(std::string key, ReadTextFile(o.tls_key));
      ssl.pem_key_cert_pairs.push_back({key, cert});
      if (!o.tls_client_ca.empty()) {
        SHARDMESH_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadTextFile(o.tls_client_ca));
        ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
      }
      creds = grpc::SslServerCredentials(ssl);
    }
    b.AddListeningPort(o.listen, creds, &s->port_);
  }
  b.RegisterService(s->service_.get());
  // Idle and dead connections are closed, so that they cannot hold the process's descriptors.
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, int(limits.keepalive_s * 1000));
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20000);
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  b.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS, int(limits.max_connection_idle_s * 1000));
  // Chunks are at most max_chunk_bytes; leave room for the message around them.
  b.SetMaxReceiveMessageSize(int(std::min<int64_t>(limits.max_chunk_bytes + (64 << 10), INT32_MAX)));
  s->server_ = b.BuildAndStart();
  if (!s->server_) return Unavailable("cannot start the gRPC server on {}", o.listen.empty() ? "<in-process>" : o.listen);
  if (!o.listen.empty() && s->port_ == 0) return Unavailable("cannot listen on {}", o.listen);
  if (auto* h = s->server_->GetHealthCheckService()) {
    h->SetServingStatus(true);
    h->SetServingStatus("shardmesh.v1.Shardmesh", true);
  }
  const auto colon = o.listen.rfind(':');
  s->host_ = colon == std::string::npos ? o.listen : o.listen.substr(0, colon);
  if (!o.listen.empty() && limits.self_check_s > 0) {
    Server* raw = s.get();
    s->self_check_ = std::thread([raw, p = limits.self_check_s] { raw->SelfCheckLoop(p); });
  }
  if (!o.listen.empty())
    spdlog::info("shardmesh-server listening on {}:{} ({}; {} worker threads{})", s->host_, s->port_,
                 o.tls_cert.empty() ? "insecure" : (o.tls_client_ca.empty() ? "TLS" : "mutual TLS"), threads,
                 o.state_dir.empty() ? "" : ", state dir " + o.state_dir);
  return s;
}

std::string Server::address() const { return fmt::format("{}:{}", host_, port_); }

std::shared_ptr<grpc::Channel> Server::InProcessChannel() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  return server_->InProcessChannel(args);
}

namespace {
// Descriptors open in this process, and its limit.
std::pair<int64_t, int64_t> Descriptors() {
  int64_t open = 0;
  std::error_code ec;
  for (auto it = std::filesystem::directory_iterator("/proc/self/fd", ec); !ec && it != std::filesystem::directory_iterator();
       it.increment(ec))
    ++open;
  rlimit r{};
  getrlimit(RLIMIT_NOFILE, &r);
  return {open, int64_t(r.rlim_cur)};
}

}  // namespace

bool AnswersOn(const std::string& host, int port) {
  const bool v6 = host.find(':') != std::string::npos;
  const int fd = ::socket(v6 ? AF_INET6 : AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return true;  // no descriptor to test with: no verdict
  bool ok = false;
  sockaddr_storage ss{};
  socklen_t len = 0;
  if (v6) {
    auto* a = reinterpret_cast<sockaddr_in6*>(&ss);
    a->sin6_family = AF_INET6;
    a->sin6_port = htons(uint16_t(port));
    a->sin6_addr = in6addr_loopback;
    len = sizeof(*a);
  } else {
    auto* a = reinterpret_cast<sockaddr_in*>(&ss);
    a->sin_family = AF_INET;
    a->sin_port = htons(uint16_t(port));
    a->sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    len = sizeof(*a);
  }
  timeval tv{2, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&ss), len) == 0) {
    static const char kPreface[] = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";
    char buf[64];
    if (::send(fd, kPreface, sizeof kPreface - 1, MSG_NOSIGNAL) > 0) ok = ::recv(fd, buf, sizeof buf, 0) >= 0;
  }
  ::close(fd);
  return ok;
}

void Server::SelfCheckLoop(double period_s) {
  const std::string host = host_ == "0.0.0.0" || host_.empty() ? "127.0.0.1" : (host_ == "[::]" ? "::1" : host_);
  int failures = 0;
  std::unique_lock<std::mutex> l(mu_);
  while (!shut_) {
    self_check_cv_.wait_for(l, std::chrono::duration<double>(period_s));
    if (shut_) break;
    l.unlock();
    const bool answers = AnswersOn(host, port_);
    const auto [open, limit] = Descriptors();
    l.lock();
    if (answers) {
      failures = 0;
    } else if (open < limit - limit / 10) {  // descriptors are free, yet no connection is taken
      if (++failures >= 3) {
        spdlog::critical("shardmesh-server: no longer accepting connections on {}:{} ({} of {} descriptors in use); "
                         "exiting so that the supervisor restarts it",
                         host_, port_, open, limit);
        std::_Exit(3);
      }
    }
  }
}

void Server::Shutdown(double grace_s) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (shut_) return;
    shut_ = true;
  }
  self_check_cv_.notify_all();
  if (self_check_.joinable()) self_check_.join();
  if (auto* h = server_->GetHealthCheckService()) h->Shutdown();
  service_->BeginShutdown();
  const bool ended = service_->WaitStreamsEnded(grace_s);
  if (!ended) spdlog::warn("shutdown: streams still open after {} s are cancelled", grace_s);
  // Streams have ended (their pending reads are all that is left); unary calls are short.
  server_->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(ended ? 300 : 0));
  server_->Wait();
  spdlog::info("shardmesh-server stopped");
}

void Server::Wait() { server_->Wait(); }

Server::~Server() {
  if (server_) Shutdown();
}

}  // namespace shardmesh::server
