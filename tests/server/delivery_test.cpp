// Exactly-once surfaces (docs/protocol.md, "Delivery"): a bad message after a valid frame in
// the same stream never discards that frame's surface; a client that drops with frames in
// flight and reconnects gets every surface once, in order (the resend buffer); a resume
// point outside the buffer is refused naming the frames.
#include "ServiceTestUtil.h"
#include "wire/Wire.h"

#include <gmock/gmock.h>

#include <chrono>
#include <string>
#include <thread>

namespace shardmesh::testing {
namespace {

// A raw Stream on `id`, for messages the client library never sends.
struct RawStream {
  grpc::ClientContext ctx;
  std::unique_ptr<grpc::ClientReaderWriter<v1::FrameIn, v1::FrameOut>> rw;
  Surface last;
  RawStream(client::Client& c, const client::Session& s) {
    ctx.AddMetadata("x-shardmesh-session", s.id());
    ctx.AddMetadata("x-shardmesh-token", s.token());
    rw = c.stub().Stream(&ctx);
  }
  void Header(int64_t frame, int64_t n) {
    v1::FrameIn m;
    m.mutable_header()->set_frame(frame);
    m.mutable_header()->set_num_positions(n);
    rw->Write(m);
  }
  void End() {
    v1::FrameIn m;
    m.mutable_end();
    rw->Write(m);
  }
  void Frame(int64_t frame, const std::vector<float>& x) {
    Header(frame, int64_t(x.size() / 3));
    wire::EmitChunks(v1::ARRAY_POSITIONS, x, 1 << 20, [&](v1::Chunk&& c) {
      v1::FrameIn m;
      *m.mutable_chunk() = std::move(c);
      rw->Write(m);
    });
    End();
  }
  void StrayChunk() {
    v1::FrameIn m;
    m.mutable_chunk()->set_array(v1::ARRAY_POSITIONS);
    m.mutable_chunk()->set_data("abcd");
    rw->Write(m);
  }
  // The surfaces until the stream ends; its status in *end.
  std::vector<Surface> Drain(grpc::Status* end) {
    rw->WritesDone();
    std::vector<Surface> got;
    v1::FrameOut m;
    while (rw->Read(&m)) {
      if (!m.has_header()) continue;
      Surface s;
      int64_t bytes = 0;
      const Status st = client::DecodeSurface(m.header(), [&](v1::FrameOut* o) { return rw->Read(o); }, &last, &s, &bytes);
      EXPECT_TRUE(st.ok()) << st;
      s.frame = m.header().frame();
      got.push_back(std::move(s));
    }
    *end = rw->Finish();
    return got;
  }
};

TEST(Delivery, BadMessageAfterAValidFrameKeepsItsSurface) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  auto s = c.CreateSession(SpecOf(*sc.mesh));
  ASSERT_TRUE(s.ok()) << s.status();
  // frame 0 by the library, then per trial one valid frame and a bad message right behind it
  ASSERT_TRUE((*s)->OpenStream().ok());
  ASSERT_TRUE((*s)->SendFrame(0, f.x[0].data(), f.x[0].size(), f.broken[0]).ok());
  Surface first;
  ASSERT_TRUE((*s)->ReceiveSurface(&first).ok());
  ASSERT_TRUE((*s)->CloseStream().ok());
  const char* kinds[] = {"stray chunk", "second FrameEnd", "repeated frame number", "older frame number"};
  int64_t next = 1;
  for (int trial = 0; trial < 20; ++trial) {
    const int kind = trial % 4;
    // A frame of the static scene: the last frame's positions again (no new breaks).
    const std::vector<float>& x = f.x.back();
    RawStream raw(c, **s);
    raw.Frame(next, x);
    if (kind == 0) raw.StrayChunk();
    if (kind == 1) raw.End();
    if (kind == 2) raw.Header(next, int64_t(x.size() / 3));
    if (kind == 3) raw.Header(next - 1, int64_t(x.size() / 3));
    grpc::Status end;
    const std::vector<Surface> got = raw.Drain(&end);
    EXPECT_FALSE(end.ok()) << kinds[kind];
    auto info = (*s)->Info();
    ASSERT_TRUE(info.ok());
    const int64_t served = info->next_frame() - next;  // 1 when the frame was accepted, else 0
    ASSERT_TRUE(served == 0 || served == 1) << kinds[kind];
    ASSERT_EQ(int64_t(got.size()), served)
        << "trial " << trial << " (" << kinds[kind] << "): the session accepted " << served
        << " frame(s) and the stream delivered " << got.size() << " surface(s)";
    if (served) {
      EXPECT_EQ(got[0].frame, next);
      EXPECT_EQ(got[0].num_vertices(), first.num_vertices()) << "frame 0's topology: these frames list no breaks";
    }
    next = info->next_frame();
    // wait until the server has let the stream go
    for (int k = 0; k < 400 && (*s)->Info()->streaming(); ++k) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

TEST(Delivery, DroppedClientResumesWithEverySurfaceOnce) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  const int64_t n = int64_t(f.x.size());
  for (int trial = 0; trial < 5; ++trial) {
    auto srv = InProcessServer();
    client::Client c(srv->InProcessChannel());
    auto s = c.CreateSession(SpecOf(*sc.mesh));
    ASSERT_TRUE(s.ok()) << s.status();
    std::vector<Surface> got;
    int64_t next = *(*s)->OpenStream();
    // receive the first trial frames, then send a burst and drop with it in flight
    int64_t sent = next;
    for (; sent < n; ++sent) {
      ASSERT_TRUE((*s)->SendFrame(sent, f.x[size_t(sent)].data(), f.x[size_t(sent)].size(), f.broken[size_t(sent)]).ok());
      if (sent < trial) {
        Surface g;
        ASSERT_TRUE((*s)->ReceiveSurface(&g).ok());
        got.push_back(std::move(g));
      }
      if (sent >= trial + 3) break;
    }
    (*s)->CancelStream();
    // reconnect: resumes after the last surface received
    auto again = (*s)->OpenStream();
    ASSERT_TRUE(again.ok()) << again.status();
    next = *again;
    ASSERT_LE(next, sent + 1);
    // the rest from a sender thread while this one receives (as a client must: the server
    // reads frames only while their surfaces are taken)
    Status send_status;
    std::thread sender([&] {
      for (int64_t k = next; k < n && send_status.ok(); ++k)
        send_status = (*s)->SendFrame(k, f.x[size_t(k)].data(), f.x[size_t(k)].size(), f.broken[size_t(k)]);
      if (send_status.ok()) send_status = (*s)->CloseWrites();
    });
    for (;;) {
      Surface g;
      const Status st = (*s)->ReceiveSurface(&g);
      if (!st.ok()) {
        EXPECT_TRUE(absl::IsOutOfRange(st)) << st;  // the normal end
        break;
      }
      got.push_back(std::move(g));
    }
    sender.join();
    EXPECT_TRUE(send_status.ok()) << send_status;
    ASSERT_EQ(int64_t(got.size()), n) << "trial " << trial << ": every surface exactly once";
    for (int64_t k = 0; k < n; ++k) {
      EXPECT_EQ(got[size_t(k)].frame, k) << "trial " << trial;
      ExpectSameSurface(ref[size_t(k)], got[size_t(k)], "trial " + std::to_string(trial) + " frame " + std::to_string(k));
    }
  }
}

TEST(Delivery, ResumeOutsideTheBufferIsRefusedNamingTheFrames) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  server::Limits lim;
  lim.resend_frames = 2;
  auto srv = InProcessServer(lim);
  client::Client c(srv->InProcessChannel());
  auto s = c.CreateSession(SpecOf(*sc.mesh));
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE((*s)->OpenStream().ok());
  for (int64_t k = 0; k < 5; ++k) {
    ASSERT_TRUE((*s)->SendFrame(k, f.x[size_t(k)].data(), f.x[size_t(k)].size(), f.broken[size_t(k)]).ok());
    Surface g;
    ASSERT_TRUE((*s)->ReceiveSurface(&g).ok());
  }
  ASSERT_TRUE((*s)->CloseStream().ok());
  (*s)->set_last_received(0);  // as if frames 1..4 had been lost: only 3 and 4 are kept
  ASSERT_TRUE((*s)->OpenStream().ok());
  Surface g;
  const Status st = (*s)->ReceiveSurface(&g);
  EXPECT_EQ(st.code(), absl::StatusCode::kOutOfRange) << st;
  EXPECT_THAT(std::string(st.message()), ::testing::HasSubstr("frames 1..2 are no longer kept"));
  (*s)->set_last_received(7);
  ASSERT_TRUE((*s)->OpenStream().ok());
  EXPECT_EQ((*s)->ReceiveSurface(&g).code(), absl::StatusCode::kInvalidArgument);
  {  // a resume point that is not a number ends the stream at once, naming the header
    grpc::ClientContext ctx;
    ctx.AddMetadata("x-shardmesh-session", (*s)->id());
    ctx.AddMetadata("x-shardmesh-token", (*s)->token());
    ctx.AddMetadata("x-shardmesh-resume-after", "three");
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    auto rw = c.stub().Stream(&ctx);
    v1::FrameOut m;
    EXPECT_FALSE(rw->Read(&m));
    const grpc::Status st = rw->Finish();
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_THAT(st.error_message(), ::testing::HasSubstr("x-shardmesh-resume-after"));
  }
  (*s)->set_last_received(2);  // 3 and 4 again, then the stream goes on
  ASSERT_TRUE((*s)->OpenStream().ok());
  ASSERT_TRUE((*s)->ReceiveSurface(&g).ok());
  EXPECT_EQ(g.frame, 3);
  ASSERT_TRUE((*s)->ReceiveSurface(&g).ok());
  EXPECT_EQ(g.frame, 4);
  EXPECT_TRUE((*s)->CloseStream().ok());
}

}  // namespace
}  // namespace shardmesh::testing
