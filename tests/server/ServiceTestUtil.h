// Helpers shared by the service tests: a small fractured scene, its reference output from the
// library directly, an in-process server, and exact surface comparison.
#pragma once

#include "client/lib/Client.h"
#include "core/extract/Extractor.h"
#include "core/scenes/Synthetic.h"
#include "server/Server.h"

#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>

#include <csignal>
#include <cstdio>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>
#include <condition_variable>
#include <mutex>

#include <memory>
#include <string>
#include <vector>

namespace shardmesh::testing {

struct Frames {
  std::vector<std::vector<float>> x;
  std::vector<std::vector<int32_t>> broken;
};

inline const SyntheticScene& SmallScene() {
  static const SyntheticScene s = [] {
    auto sc = FragmentedBlock(5, 4, 6, 7, 2);
    EXPECT_TRUE(sc.ok()) << sc.status();
    return *std::move(sc);
  }();
  return s;
}

inline Frames SceneFrames(const SyntheticScene& s) {
  Frames f;
  for (int k = 0; k < s.num_frames; ++k) {
    f.x.emplace_back();
    f.broken.emplace_back();
    s.frame(k, f.x.back(), f.broken.back());
  }
  return f;
}

/// The library's own output for every frame (CPU).
inline std::vector<Surface> Reference(const SyntheticScene& s, const Frames& f, TransformMethod m = TransformMethod::PerParticle) {
  ExtractOptions o;
  o.method = m;
  o.backend = BackendChoice::Cpu;
  auto ex = Extractor::Create(s.mesh, o);
  EXPECT_TRUE(ex.ok()) << ex.status();
  std::vector<Surface> out;
  for (size_t k = 0; k < f.x.size(); ++k) {
    auto st = (*ex)->Feed(f.x[k].data(), f.x[k].size(), f.broken[k]);
    EXPECT_TRUE(st.ok()) << st;
    out.push_back((*ex)->surface());
  }
  return out;
}

inline client::SessionSpec SpecOf(const RestMesh& m) {
  client::SessionSpec spec;
  spec.X = m.X;
  spec.tets = m.tets;
  spec.bonds = m.bonds;
  return spec;
}

inline std::unique_ptr<server::Server> InProcessServer(server::Limits limits = {}, const std::string& state_dir = "") {
  server::ServerOptions o;
  o.listen = "";
  o.limits = limits;
  o.worker_threads = 2;
  o.state_dir = state_dir;
  auto s = server::Server::Start(o);
  EXPECT_TRUE(s.ok()) << s.status();
  return *std::move(s);
}

/// Exact equality of the arrays a client receives (rest only when both have it).
inline void ExpectSameSurface(const Surface& want, const Surface& got, const std::string& what) {
  ASSERT_EQ(want.num_vertices(), got.num_vertices()) << what;
  ASSERT_EQ(want.num_triangles(), got.num_triangles()) << what;
  EXPECT_EQ(want.positions, got.positions) << what;
  EXPECT_EQ(want.normals, got.normals) << what;
  EXPECT_EQ(want.owner, got.owner) << what;
  EXPECT_EQ(want.indices, got.indices) << what;
  EXPECT_EQ(want.interior, got.interior) << what;
}

/// grpc.health.v1.Health/Check for `service` over `channel` (generic call: the health
/// protos are not installed by Debian). Returns the call status; `serving_status` gets the
/// response's status field (1 = SERVING, 2 = NOT_SERVING).
inline grpc::Status HealthCheck(const std::shared_ptr<grpc::Channel>& channel, const std::string& service,
                                int* serving_status) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  // HealthCheckRequest{service}: field 1, length-delimited (names here are < 128 bytes).
  const std::string req = std::string(1, '\x0a') + std::string(1, char(service.size())) + service;
  grpc::Slice slice(req);
  grpc::ByteBuffer req_buf(&slice, 1), resp_buf;
  grpc::GenericStub stub(channel);
  grpc::Status hs;
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  stub.UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &req_buf, &resp_buf,
                 [&](grpc::Status st) {
                   std::lock_guard<std::mutex> l(mu);
                   hs = st;
                   done = true;
                   cv.notify_all();
                 });
  std::unique_lock<std::mutex> l(mu);
  cv.wait(l, [&] { return done; });
  *serving_status = -1;
  if (!hs.ok()) return hs;
  std::vector<grpc::Slice> out;
  if (!resp_buf.Dump(&out).ok()) return grpc::Status(grpc::StatusCode::INTERNAL, "cannot read the response");
  std::string resp;
  for (auto& sl : out) resp.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
  // HealthCheckResponse{status}: field 1, varint; absent = 0 (UNKNOWN).
  *serving_status = resp.size() == 2 && resp[0] == '\x08' ? int(resp[1]) : resp.empty() ? 0 : -1;
  return hs;
}

#ifdef SHARDMESH_SERVER_BIN
/// shardmesh-server as a child process on 127.0.0.1, port 0 (it prints the port it took);
/// `extra` are more arguments. Stopped by SIGTERM (Stop) or killed (Kill) at the end.
struct ServerProcess {
  pid_t pid = -1;
  int port = 0;
  /// `nofile` > 0: the child's descriptor limit (RLIMIT_NOFILE).
  explicit ServerProcess(const std::vector<std::string>& extra = {}, int nofile = 0) {
    int fds[2];
    if (pipe(fds) != 0) return;
    pid = fork();
    if (pid == 0) {
      if (nofile > 0) {
        rlimit r{rlim_t(nofile), rlim_t(nofile)};
        setrlimit(RLIMIT_NOFILE, &r);
      }
      dup2(fds[1], 1);
      close(fds[0]);
      std::vector<std::string> args = {SHARDMESH_SERVER_BIN, "--listen", "127.0.0.1:0", "--threads", "2",
                                       "--log-level", "warn"};
      args.insert(args.end(), extra.begin(), extra.end());
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(fds[1]);
    FILE* f = fdopen(fds[0], "r");
    if (f && std::fscanf(f, "listening %d", &port) != 1) port = 0;
    if (f) std::fclose(f);
  }
  int Stop() {
    if (pid <= 0) return -1;
    kill(pid, SIGTERM);
    int status = 0;
    waitpid(pid, &status, 0);
    pid = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  /// The exit status if the process has ended by now (-1 while it runs).
  int Exited() {
    if (pid <= 0) return -1;
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) != pid) return -1;
    pid = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  /// SIGKILL, as a crash would; returns when the process is gone.
  void Kill() {
    if (pid <= 0) return;
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    pid = -1;
  }
  ~ServerProcess() {
    if (pid > 0) Stop();
  }
};
#endif

}  // namespace shardmesh::testing
