// Every bad input gets the right status and a message naming what was wrong, and the session
// stays as it was: after each rejected frame the same session, on a new stream, produces
// exactly the library's output for the correct frame.
#include "ServiceTestUtil.h"

#include <cmath>
#include <thread>
#include <limits>

namespace shardmesh::testing {
namespace {

struct Fixture {
  const SyntheticScene& sc = SmallScene();
  Frames f = SceneFrames(sc);
  std::vector<Surface> ref = Reference(sc, f);
  std::unique_ptr<server::Server> srv;
  std::unique_ptr<client::Client> c;
  std::unique_ptr<client::Session> s;
  explicit Fixture(server::Limits limits = {}) {
    srv = InProcessServer(limits);
    c = std::make_unique<client::Client>(srv->InProcessChannel(), 1024);  // several chunks an array
    auto made = c->CreateSession(SpecOf(*sc.mesh));
    EXPECT_TRUE(made.ok()) << made.status();
    s = *std::move(made);
  }
  // Opens a stream, sends frames [0, k) correctly.
  void Advance(size_t k) {
    ASSERT_TRUE(s->OpenStream().ok());
    for (size_t i = 0; i < k; ++i) {
      ASSERT_TRUE(s->SendFrame(int64_t(i), f.x[i].data(), f.x[i].size(), f.broken[i]).ok());
      Surface got;
      ASSERT_TRUE(s->ReceiveSurface(&got).ok());
    }
  }
  // The stream's final status after a bad frame.
  Status Outcome() {
    Surface got;
    Status st = s->ReceiveSurface(&got);
    (void)s->CloseStream();
    return st;
  }
  // The session still expects frame k and serves it exactly.
  void ExpectUnchangedAt(size_t k) {
    auto info = s->Info();
    ASSERT_TRUE(info.ok());
    ASSERT_EQ(info->next_frame(), int64_t(k));
    for (int i = 0; i < 500 && s->Info()->streaming(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    auto next = s->OpenStream();
    ASSERT_TRUE(next.ok());
    ASSERT_EQ(*next, int64_t(k));
    ASSERT_TRUE(s->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    Surface got;
    Status st = s->ReceiveSurface(&got);
    ASSERT_TRUE(st.ok()) << st;
    ExpectSameSurface(ref[k], got, "frame after the rejected one");
    ASSERT_TRUE(s->CloseStream().ok());
  }
};

void ExpectStatus(const Status& st, absl::StatusCode code, const std::string& needle) {
  EXPECT_EQ(st.code(), code) << st;
  EXPECT_NE(std::string(st.message()).find(needle), std::string::npos) << "message: " << st.message();
}

TEST(BadInput, WrongPositionCount) {
  Fixture fx;
  fx.Advance(2);
  std::vector<float> x(fx.f.x[2].begin(), fx.f.x[2].end() - 3);
  (void)fx.s->SendFrame(2, x.data(), x.size(), {});
  ExpectStatus(fx.Outcome(), absl::StatusCode::kInvalidArgument, "num_positions");
  fx.ExpectUnchangedAt(2);
}

TEST(BadInput, NaNAndInfinitePositions) {
  Fixture fx;
  fx.Advance(2);
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    ASSERT_TRUE(fx.s->OpenStream().ok());
    std::vector<float> x = fx.f.x[2];
    x[3 * 17 + 1] = bad;
    (void)fx.s->SendFrame(2, x.data(), x.size(), fx.f.broken[2]);
    ExpectStatus(fx.Outcome(), absl::StatusCode::kInvalidArgument, "particle 17: coordinate y is not finite");
  }
  fx.ExpectUnchangedAt(2);
}

TEST(BadInput, BondIdOutOfRange) {
  Fixture fx;
  fx.Advance(1);
  std::vector<int32_t> broken = fx.f.broken[1];
  broken.push_back(fx.sc.mesh->num_bonds());
  (void)fx.s->SendFrame(1, fx.f.x[1].data(), fx.f.x[1].size(), broken);
  ExpectStatus(fx.Outcome(), absl::StatusCode::kInvalidArgument,
               "bond " + std::to_string(fx.sc.mesh->num_bonds()) + " out of range");
  fx.ExpectUnchangedAt(1);
}

TEST(BadInput, FrameOutOfOrder) {
  Fixture fx;
  fx.Advance(2);
  (void)fx.s->SendFrame(4, fx.f.x[4].data(), fx.f.x[4].size(), {});
  ExpectStatus(fx.Outcome(), absl::StatusCode::kFailedPrecondition, "frame 4 out of order");
  fx.ExpectUnchangedAt(2);
}

TEST(BadInput, UnknownSessionAndBadToken) {
  Fixture fx;
  auto ghost = fx.c->Attach("s-nope", "x");
  ExpectStatus(ghost->Info().status(), absl::StatusCode::kNotFound, "session s-nope not found");
  auto thief = fx.c->Attach(fx.s->id(), "not-the-token");
  ExpectStatus(thief->Info().status(), absl::StatusCode::kUnauthenticated, "x-shardmesh-token");
  ExpectStatus(thief->Close(), absl::StatusCode::kUnauthenticated, "x-shardmesh-token");
  fx.ExpectUnchangedAt(0);
}

TEST(BadInput, OversizedChunk) {
  server::Limits limits;
  limits.max_chunk_bytes = 2048;
  Fixture fx(limits);  // its client sends 1 KiB chunks
  ASSERT_TRUE(fx.s != nullptr);
  fx.ExpectUnchangedAt(0);
  client::Client big(fx.srv->InProcessChannel(), 1 << 16);
  auto s = big.Attach(fx.s->id(), fx.s->token());
  ASSERT_TRUE(s->OpenStream().ok());
  (void)s->SendFrame(1, fx.f.x[1].data(), fx.f.x[1].size(), fx.f.broken[1]);
  Surface got;
  ExpectStatus(s->ReceiveSurface(&got), absl::StatusCode::kResourceExhausted, "exceeds the limit of 2048 bytes");
  (void)s->CloseStream();
  fx.ExpectUnchangedAt(1);
}

TEST(BadInput, MalformedMeshes) {
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  const RestMesh& m = *SmallScene().mesh;
  {
    client::SessionSpec spec = SpecOf(m);
    spec.tets[5][2] = m.num_particles() + 3;
    ExpectStatus(c.CreateSession(spec).status(), absl::StatusCode::kInvalidArgument, "tet 5");
  }
  {
    client::SessionSpec spec = SpecOf(m);
    spec.X[9].y = std::numeric_limits<double>::quiet_NaN();
    ExpectStatus(c.CreateSession(spec).status(), absl::StatusCode::kInvalidArgument, "particle 9");
  }
  {
    client::SessionSpec spec = SpecOf(m);
    spec.bonds[3][1] = -1;
    ExpectStatus(c.CreateSession(spec).status(), absl::StatusCode::kInvalidArgument, "bond 3");
  }
  {
    client::SessionSpec spec = SpecOf(m);
    spec.options.set_break_stretch(-1);
    ExpectStatus(c.CreateSession(spec).status(), absl::StatusCode::kInvalidArgument, "break_stretch");
  }
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), 10.5, std::numeric_limits<double>::infinity()}) {
    client::SessionSpec spec = SpecOf(m);
    spec.options.set_break_stretch(bad);
    ExpectStatus(c.CreateSession(spec).status(), absl::StatusCode::kInvalidArgument, "options.break_stretch");
  }
  EXPECT_EQ(c.ListSessions()->sessions_size(), 0);
}

TEST(BadInput, LimitsGiveResourceExhausted) {
  server::Limits limits;
  limits.max_particles = 100;
  {
    auto srv = InProcessServer(limits);
    client::Client c(srv->InProcessChannel());
    ExpectStatus(c.CreateSession(SpecOf(*SmallScene().mesh)).status(), absl::StatusCode::kResourceExhausted,
                 "exceed the server's limit of 100");
  }
  limits = {};
  limits.max_sessions = 1;
  {
    auto srv = InProcessServer(limits);
    client::Client c(srv->InProcessChannel());
    ASSERT_TRUE(c.CreateSession(SpecOf(*SmallScene().mesh)).ok());
    ExpectStatus(c.CreateSession(SpecOf(*SmallScene().mesh)).status(), absl::StatusCode::kResourceExhausted,
                 "1 sessions, its limit");
  }
  limits = {};
  limits.max_memory_bytes = 1 << 16;
  {
    auto srv = InProcessServer(limits);
    client::Client c(srv->InProcessChannel());
    ExpectStatus(c.CreateSession(SpecOf(*SmallScene().mesh)).status(), absl::StatusCode::kResourceExhausted, "MB");
  }
}

TEST(BadInput, IdleSessionsExpire) {
  server::Limits limits;
  limits.idle_timeout_s = 0.3;
  auto srv = InProcessServer(limits);
  client::Client c(srv->InProcessChannel());
  auto s = c.CreateSession(SpecOf(*SmallScene().mesh));
  ASSERT_TRUE(s.ok());
  for (int i = 0; i < 100 && c.ListSessions()->sessions_size() > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(c.ListSessions()->sessions_size(), 0);
  EXPECT_EQ(c.GetStats()->sessions_expired(), 1);
  ExpectStatus((*s)->Info().status(), absl::StatusCode::kNotFound, "not found");
}

}  // namespace
}  // namespace shardmesh::testing
