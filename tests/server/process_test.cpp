// The server as a separate process on 127.0.0.1 (port 0: the server picks a free one and
// prints it): a replay over TCP compared with the library, health service, and a graceful
// shutdown by SIGTERM.
#include "ServiceTestUtil.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <filesystem>
#include <thread>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <sys/wait.h>
#include <unistd.h>

namespace shardmesh::testing {
namespace {


TEST(ServiceProcess, LoopbackReplayMatchesLibraryAndShutsDownGracefully) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  ServerProcess p;
  ASSERT_GT(p.port, 0);
  client::ConnectOptions co;
  co.target = "127.0.0.1:" + std::to_string(p.port);
  auto c = client::Client::Connect(co);
  ASSERT_TRUE(c.ok());
  auto s = (*c)->CreateSession(SpecOf(*sc.mesh));
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE((*s)->OpenStream().ok());
  for (size_t k = 0; k < f.x.size(); ++k) {
    ASSERT_TRUE((*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    Surface got;
    Status st = (*s)->ReceiveSurface(&got);
    ASSERT_TRUE(st.ok()) << st;
    ExpectSameSurface(ref[k], got, "frame " + std::to_string(k));
  }
  // Health service (grpc.health.v1) answers SERVING for the service name.
  {
    auto ch = grpc::CreateChannel("127.0.0.1:" + std::to_string(p.port), grpc::InsecureChannelCredentials());
    int serving = -1;
    const grpc::Status hs = HealthCheck(ch, "shardmesh.v1.Shardmesh", &serving);
    ASSERT_TRUE(hs.ok()) << hs.error_message();
    EXPECT_EQ(serving, 1);  // SERVING
  }
  // SIGTERM while the stream is open: the stream ends UNAVAILABLE naming the resume frame.
  EXPECT_EQ(p.Stop(), 0);
  Surface got;
  Status end = (*s)->ReceiveSurface(&got);
  EXPECT_EQ(end.code(), absl::StatusCode::kUnavailable) << end;
  EXPECT_NE(std::string(end.message()).find("resumes at frame 6"), std::string::npos) << end;
}

TEST(ServiceProcess, RefusesNonLoopbackWithoutFlag) {
  const int pid = fork();
  if (pid == 0) {
    execl(SHARDMESH_SERVER_BIN, SHARDMESH_SERVER_BIN, "--listen", "0.0.0.0:0", static_cast<char*>(nullptr));
    _exit(127);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2);
}

// Out of file descriptors (a client that opens many idle connections) and back: once they are
// free again, a new client connects and streams within 5 s, or, where the accept loop stays
// stuck, the server notices (--self-check), exits with status 3, and a restarted server
// continues the session from its state dir. Either way the session goes on.
TEST(ServiceProcess, RecoversOrExitsAfterRunningOutOfDescriptors) {
  const std::string dir = (std::filesystem::temp_directory_path() / ("shardmesh_fd_" + std::to_string(::getpid()))).string();
  std::filesystem::remove_all(dir);
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  auto p = std::make_unique<ServerProcess>(std::vector<std::string>{"--state-dir", dir, "--self-check", "1"}, 96);
  ASSERT_GT(p->port, 0);
  const std::string target = "127.0.0.1:" + std::to_string(p->port);
  client::ConnectOptions co;
  co.target = target;
  auto c = client::Client::Connect(co);
  ASSERT_TRUE(c.ok());
  auto s = (*c)->CreateSession(SpecOf(*sc.mesh));
  ASSERT_TRUE(s.ok()) << s.status();
  const std::string id = (*s)->id(), token = (*s)->token();
  ASSERT_TRUE((*s)->OpenStream().ok());
  ASSERT_TRUE((*s)->SendFrame(0, f.x[0].data(), f.x[0].size(), f.broken[0]).ok());
  Surface g;
  ASSERT_TRUE((*s)->ReceiveSurface(&g).ok());
  ASSERT_TRUE((*s)->CloseStream().ok());
  // exhaust: idle TCP connections until the server has no descriptor left, then release them
  std::vector<int> socks;
  for (int k = 0; k < 200; ++k) {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(uint16_t(p->port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd >= 0 && ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) socks.push_back(fd);
    else if (fd >= 0) ::close(fd);
  }
  std::this_thread::sleep_for(std::chrono::seconds(2));
  for (int fd : socks) ::close(fd);
  // within 5 s a new client streams frame 1, or the server has exited with 3
  const auto t0 = std::chrono::steady_clock::now();
  auto since = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  bool streamed = false;
  int exit_status = -1;
  while (!streamed && exit_status < 0 && since() < 20) {
    exit_status = p->Exited();
    if (exit_status >= 0) break;
    auto c2 = client::Client::Connect(co);
    if (!c2.ok()) continue;
    auto sess = (*c2)->Attach(id, token);
    grpc::ClientContext probe;
    probe.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
    if (sess->Info().ok() && sess->OpenStream().ok() &&
        sess->SendFrame(1, f.x[1].data(), f.x[1].size(), f.broken[1]).ok() && sess->ReceiveSurface(&g).ok()) {
      ExpectSameSurface(ref[1], g, "frame 1 after the descriptors came back");
      EXPECT_LT(since(), 5.0) << "recovered, but only after " << since() << " s";
      streamed = true;
      (void)sess->CloseStream();
    }
  }
  if (!streamed) {
    ASSERT_EQ(exit_status, 3) << "neither recovered nor exited within 20 s";
    std::printf("the server stayed stuck after the descriptors came back and exited with 3 after %.1f s\n", since());
    p = std::make_unique<ServerProcess>(std::vector<std::string>{"--state-dir", dir});
    ASSERT_GT(p->port, 0);
    co.target = "127.0.0.1:" + std::to_string(p->port);
    auto c3 = client::Client::Connect(co);
    ASSERT_TRUE(c3.ok());
    auto sess = (*c3)->Attach(id, token);
    auto next = sess->OpenStream();
    ASSERT_TRUE(next.ok()) << next.status();
    ASSERT_EQ(*next, 1) << "restarted with the state intact";
    ASSERT_TRUE(sess->SendFrame(1, f.x[1].data(), f.x[1].size(), f.broken[1]).ok());
    ASSERT_TRUE(sess->ReceiveSurface(&g).ok());
    ExpectSameSurface(ref[1], g, "frame 1 after the restart");
    (void)sess->CloseStream();
  } else {
    std::printf("the server recovered after the descriptors came back (%.1f s)\n", since());
  }
  p->Stop();
  std::filesystem::remove_all(dir);
}

// The self-check's probe: a running server answers; a socket that listens but never accepts
// (as a stuck accept loop) does not.
TEST(ServiceProcess, TheSelfCheckTellsAStuckListenerFromAServer) {
  ServerProcess p;
  ASSERT_GT(p.port, 0);
  EXPECT_TRUE(server::AnswersOn("127.0.0.1", p.port));
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  ASSERT_EQ(::listen(fd, 16), 0);
  socklen_t len = sizeof a;
  ASSERT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len), 0);
  EXPECT_FALSE(server::AnswersOn("127.0.0.1", ntohs(a.sin_port))) << "a listener that never accepts";
  ::close(fd);
}

}  // namespace
}  // namespace shardmesh::testing
