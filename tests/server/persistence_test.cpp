// Persistence that cannot lie (docs/protocol.md, "Server behaviour" and "Delivery"): a state
// dir the server cannot use stops it at start; state files are private and hold no token; a
// frame whose state cannot be written ends the stream with DATA_LOSS instead of its surface;
// a server killed (SIGKILL) at any moment of a run restarts from whole state files, never
// behind the surfaces the client received, and goes on with the uninterrupted run's bytes.
#include "ServiceTestUtil.h"
#include "server/StateStore.h"
#include "tests/common/TempDir.h"

#include <gmock/gmock.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

namespace shardmesh::testing {
namespace {

namespace fs = std::filesystem;

TEST(Persistence, UnusableStateDirStopsTheServerAtStart) {
  TempDir t("persist_bad");
  std::ofstream(t / "a-file") << "x";
  const std::pair<std::string, const char*> bad[] = {
      {t / "a-file", "is not a folder"},
      {t / "a-file/below", "cannot create folder"},
      {"/proc/self/state", "cannot create folder"},  // a file system nobody writes to, root neither
      {"/proc", "cannot be written"},
  };
  for (const auto& [dir, why] : bad) {
    server::ServerOptions o;
    o.listen = "";
    o.state_dir = dir;
    auto s = server::Server::Start(o);
    ASSERT_FALSE(s.ok()) << dir;
    EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition) << dir;
    EXPECT_THAT(std::string(s.status().message()), ::testing::HasSubstr("--state-dir " + dir)) << dir;
    EXPECT_THAT(std::string(s.status().message()), ::testing::HasSubstr(why)) << dir;
  }
}

std::string ReadAll(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A new session of the small scene on `c` that has served frame 0 (its stream still open).
std::unique_ptr<client::Session> ServedFrameZero(client::Client& c, const Frames& f) {
  auto s = c.CreateSession(SpecOf(*SmallScene().mesh));
  EXPECT_TRUE(s.ok()) << s.status();
  if (!s.ok()) return nullptr;
  EXPECT_TRUE((*s)->OpenStream().ok());
  EXPECT_TRUE((*s)->SendFrame(0, f.x[0].data(), f.x[0].size(), f.broken[0]).ok());
  Surface g;
  EXPECT_TRUE((*s)->ReceiveSurface(&g).ok());
  return std::move(s).value();
}

TEST(Persistence, StateFilesArePrivateAndHoldNoToken) {
  TempDir t("persist_private");
  const std::string dir = t / "state";
  const Frames f = SceneFrames(SmallScene());
  auto srv = InProcessServer({}, dir);
  client::Client c(srv->InProcessChannel());
  const std::unique_ptr<client::Session> session = ServedFrameZero(c, f);
  ASSERT_TRUE(session);
  client::Session* s = session.get();
  Surface g;
  ASSERT_TRUE(s->CloseStream().ok());
  auto mode = [](const fs::path& p) {
    struct stat st {};
    EXPECT_EQ(::stat(p.c_str(), &st), 0) << p;
    return st.st_mode & 0777;
  };
  const fs::path folder = fs::path(dir) / s->id();
  EXPECT_EQ(mode(dir), 0700u);
  EXPECT_EQ(mode(folder), 0700u);
  for (const char* file : {"spec.h5", "state.h5"}) {
    EXPECT_EQ(mode(folder / file), 0600u) << file;
    EXPECT_EQ(ReadAll((folder / file).string()).find(s->token()), std::string::npos) << file << " holds the token";
  }
  EXPECT_NE(ReadAll((folder / "spec.h5").string()).find(server::TokenHash(s->token())), std::string::npos)
      << "spec.h5 keeps the token's SHA-256";
  srv->Shutdown();
  // restarted: the token still opens the session, another does not
  auto again = InProcessServer({}, dir);
  client::Client c2(again->InProcessChannel());
  EXPECT_TRUE(c2.Attach(s->id(), s->token())->Info().ok());
  EXPECT_EQ(c2.Attach(s->id(), std::string(s->token().size(), 'x'))->Info().status().code(),
            absl::StatusCode::kUnauthenticated);
}

TEST(Persistence, AFrameThatCannotBePersistedEndsTheStreamWithDataLoss) {
  TempDir t("persist_fail");
  const std::string dir = t / "state";
  const Frames f = SceneFrames(SmallScene());
  auto srv = InProcessServer({}, dir);
  client::Client c(srv->InProcessChannel());
  const std::unique_ptr<client::Session> session = ServedFrameZero(c, f);
  ASSERT_TRUE(session);
  client::Session* s = session.get();
  Surface g;
  // the session's folder replaced by a file: no state can be written there (root neither)
  const fs::path folder = fs::path(dir) / s->id();
  fs::remove_all(folder);
  std::ofstream(folder.string()) << "in the way";
  ASSERT_TRUE(s->SendFrame(1, f.x[1].data(), f.x[1].size(), f.broken[1]).ok());
  const Status st = s->ReceiveSurface(&g);
  EXPECT_EQ(st.code(), absl::StatusCode::kDataLoss) << st;
  EXPECT_THAT(std::string(st.message()), ::testing::HasSubstr(folder.string())) << "names the path";
  EXPECT_THAT(std::string(st.message()), ::testing::HasSubstr("frame 1"));
}

// Streams the small scene through a server process with a state dir and kills it (SIGKILL)
// after a random number of surfaces, twice a trial; after each restart the client attaches
// and resumes after the last surface it received. The state always loads (never half
// written), is never behind the surfaces received, and the client gets every surface once, in
// order, each equal to the uninterrupted run's: those the killed server served but the client
// never received come from the persisted resend buffer.
TEST(Persistence, KilledAtAnyMomentTheStateIsWholeAndNeverBehind) {
  TempDir t("persist_kill");
  const std::string dir = t / "state";
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  const int64_t n = int64_t(f.x.size());
  std::mt19937 rng(5);
  int64_t resent = 0;
  for (int trial = 0; trial < 6; ++trial) {
    fs::remove_all(dir);
    std::string id, token;
    int64_t received = 0;  // surfaces received so far (the next frame the client needs)
    int64_t unreceived = 0;  // served before a kill, never received
    int kills = 0;
    while (received < n) {
      ServerProcess p({"--state-dir", dir});
      ASSERT_GT(p.port, 0) << "server did not start";
      client::ConnectOptions co;
      co.target = "127.0.0.1:" + std::to_string(p.port);
      auto c = client::Client::Connect(co);
      ASSERT_TRUE(c.ok()) << c.status();
      std::unique_ptr<client::Session> s;
      if (id.empty()) {
        auto made = (*c)->CreateSession(SpecOf(*sc.mesh));
        ASSERT_TRUE(made.ok()) << made.status();
        s = std::move(made).value();
        id = s->id();
        token = s->token();
      } else {
        s = (*c)->Attach(id, token);
        s->set_last_received(received - 1);  // resume: the surfaces after it again first
      }
      auto next = s->OpenStream();
      ASSERT_TRUE(next.ok()) << next.status();
      // persisted before served: the server is never behind what the client received, and
      // never ahead by more than the frames it served unreceived (at most the queue)
      ASSERT_GE(*next, received) << "trial " << trial << ": a surface the client holds was lost";
      ASSERT_LE(*next, received + 8) << "trial " << trial;
      unreceived += *next - received;  // served by the killed server; the restarted one resends them
      const int64_t kill_after = kills < 2 ? received + int64_t(rng() % 3) : n;  // two kills a trial
      bool killed = false;
      std::thread sender([&, from = *next] {
        for (int64_t k = from; k < n; ++k)
          if (!s->SendFrame(k, f.x[size_t(k)].data(), f.x[size_t(k)].size(), f.broken[size_t(k)]).ok()) break;
        (void)s->CloseWrites();
      });
      for (;;) {
        Surface g;
        const Status st = s->ReceiveSurface(&g);
        if (!st.ok()) break;
        ExpectSameSurface(ref[size_t(g.frame)], g, "trial " + std::to_string(trial) + " frame " + std::to_string(g.frame));
        EXPECT_EQ(g.frame, received);
        received = g.frame + 1;
        if (received >= kill_after && received < n) {
          // Let the frames in flight be served (and persisted) unread, then kill.
          std::this_thread::sleep_for(std::chrono::milliseconds(40));
          p.Kill();
          killed = true;
          ++kills;
          break;
        }
      }
      sender.join();
      if (!killed) break;
    }
    EXPECT_EQ(received, n) << "trial " << trial << ": every surface, each once and in order";
    EXPECT_EQ(kills, 2) << "trial " << trial;
    resent += unreceived;
    if (unreceived)
      std::printf("trial %d: %lld surface(s) served but not received before a kill, resent after the restart\n",
                  trial, (long long)unreceived);
  }
  EXPECT_GT(resent, 0) << "no kill caught a surface served but unread: the resend path went untested";
}

}  // namespace
}  // namespace shardmesh::testing
