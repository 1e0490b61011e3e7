// Every bad input gets the right status and a message naming what was wrong, and the session
// stays as it was: after each rejected frame the same session, on a new stream, produces
// exactly the library's output for the correct frame.
#include "ServiceTestUtil.h"

#include <gmock/gmock.h>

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

/// Sends `messages` as raw bytes on one call to `method` (any kind: the framing is the same),
/// half-closes, and returns the call's status (responses are read and dropped).
grpc::Status RawCall(const std::shared_ptr<grpc::Channel>& ch, const std::string& method,
                     const std::vector<std::string>& messages,
                     const std::vector<std::pair<std::string, std::string>>& metadata = {}) {
  grpc::GenericStub stub(ch);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  for (const auto& [k, v] : metadata) ctx.AddMetadata(k, v);
  auto call = stub.PrepareCall(&ctx, method, &cq);
  void* tag;
  bool ok = false;
  auto wait = [&](intptr_t want) { return cq.Next(&tag, &ok) && intptr_t(tag) == want && ok; };
  call->StartCall(reinterpret_cast<void*>(1));
  if (wait(1)) {
    for (const std::string& m : messages) {
      grpc::Slice slice(m);
      grpc::ByteBuffer buf(&slice, 1);
      call->Write(buf, reinterpret_cast<void*>(2));
      if (!wait(2)) break;
    }
    call->WritesDone(reinterpret_cast<void*>(3));
    (void)wait(3);
  }
  for (;;) {  // drain the responses until the call ends
    grpc::ByteBuffer resp;
    call->Read(&resp, reinterpret_cast<void*>(4));
    if (!wait(4)) break;
  }
  grpc::Status st;
  call->Finish(&st, reinterpret_cast<void*>(5));
  (void)cq.Next(&tag, &ok);
  return st;
}

// Bytes that are not a valid message (a length-delimited field announcing 127 bytes, then 3)
// get INVALID_ARGUMENT naming the call, the message and its type on every method (gRPC itself
// would answer UNIMPLEMENTED for a unary request, and end a stream with OK); the session stays
// as it was.
TEST(BadInput, GarbageBytesAreRefusedNamingTheMessage) {
  Fixture fx;
  fx.Advance(2);
  ASSERT_TRUE(fx.s->CloseStream().ok());
  for (int i = 0; i < 500 && fx.s->Info()->streaming(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  auto ch = fx.srv->InProcessChannel();
  const std::string garbage = std::string("\x0a\x7f", 2) + "abc";
  const std::vector<std::pair<std::string, std::string>> creds = {{"x-shardmesh-session", fx.s->id()},
                                                                  {"x-shardmesh-token", fx.s->token()}};
  auto expect = [](const grpc::Status& st, const std::string& what, const std::string& type) {
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << what << ": " << st.error_message();
    EXPECT_THAT(st.error_message(), ::testing::HasSubstr(what));
    EXPECT_THAT(st.error_message(), ::testing::HasSubstr("5 bytes that are not a valid shardmesh.v1." + type));
  };
  expect(RawCall(ch, "/shardmesh.v1.Shardmesh/GetStats", {garbage}), "GetStats request", "GetStatsRequest");
  expect(RawCall(ch, "/shardmesh.v1.Shardmesh/ListSessions", {garbage}), "ListSessions request",
         "ListSessionsRequest");
  expect(RawCall(ch, "/shardmesh.v1.Shardmesh/GetSession", {garbage}, creds), "GetSession request",
         "GetSessionRequest");
  expect(RawCall(ch, "/shardmesh.v1.Shardmesh/CloseSession", {garbage}, creds), "CloseSession request",
         "CloseSessionRequest");
  expect(RawCall(ch, "/shardmesh.v1.Shardmesh/CreateSession", {garbage}), "create stream message 1",
         "CreateMessage");
  // On the frame stream: the first message, and a garbage one after an empty (valid) one.
  expect(RawCall(ch, "/shardmesh.v1.Shardmesh/Stream", {garbage}, creds), "stream message 1", "FrameIn");
  fx.ExpectUnchangedAt(2);
  for (int i = 0; i < 500 && fx.s->Info()->streaming(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  v1::FrameIn header;
  header.mutable_header()->set_frame(3);
  header.mutable_header()->set_num_positions(int64_t(fx.f.x[3].size() / 3));
  expect(RawCall(ch, "/shardmesh.v1.Shardmesh/Stream", {header.SerializeAsString(), garbage}, creds),
         "stream message 2", "FrameIn");
  fx.ExpectUnchangedAt(3);
  // Valid requests still work.
  auto stats = fx.c->GetStats();
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(stats->sessions(), 1);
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
