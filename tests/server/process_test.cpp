// The server as a separate process on 127.0.0.1 (port 0: the server picks a free one and
// prints it): a replay over TCP compared with the library, health service, and a graceful
// shutdown by SIGTERM.
#include "ServiceTestUtil.h"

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

}  // namespace
}  // namespace shardmesh::testing
