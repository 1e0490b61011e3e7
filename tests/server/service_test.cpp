// Integration tests of the service with the server in-process: replays compared frame by
// frame with the library's direct output, both output forms, concurrent sessions, a client
// dropped mid-stream and resumed, a server restarted with --state-dir.
#include "ServiceTestUtil.h"

#include "wire/Wire.h"

#include <filesystem>
#include <thread>

namespace shardmesh::testing {
namespace {

TEST(ServiceInProcess, IndexedReplayMatchesLibraryFrameByFrame) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  auto s = c.CreateSession(SpecOf(*sc.mesh));
  ASSERT_TRUE(s.ok()) << s.status();
  auto next = (*s)->OpenStream();
  ASSERT_TRUE(next.ok()) << next.status();
  EXPECT_EQ(*next, 0);
  int with_topology = 0;
  for (size_t k = 0; k < f.x.size(); ++k) {
    ASSERT_TRUE((*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    Surface got;
    client::SurfaceMeta meta;
    Status st = (*s)->ReceiveSurface(&got, &meta);
    ASSERT_TRUE(st.ok()) << st;
    EXPECT_EQ(meta.header.frame(), int64_t(k));
    with_topology += meta.header.has_topology();
    EXPECT_EQ(meta.header.has_topology(), k == 0 || ref[k].topology_version != ref[k - 1].topology_version);
    ExpectSameSurface(ref[k], got, "frame " + std::to_string(k));
  }
  // Frames 0 and the break frame carry topology; the others only vertices and normals.
  EXPECT_LT(with_topology, int(f.x.size()));
  EXPECT_GE(with_topology, 2);
  ASSERT_TRUE((*s)->CloseStream().ok());
  auto info = (*s)->Info();
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->next_frame(), int64_t(f.x.size()));
  EXPECT_EQ(info->stats().frames(), int64_t(f.x.size()));
  EXPECT_GT(info->broken_bonds(), 0);
  auto stats = c.GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->frames(), int64_t(f.x.size()));
  EXPECT_EQ(stats->sessions(), 1);
  ASSERT_TRUE((*s)->Close().ok());
  EXPECT_EQ(c.ListSessions()->sessions_size(), 0);
}

TEST(ServiceInProcess, SoupInteriorMatchesToSoup) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  client::SessionSpec spec = SpecOf(*sc.mesh);
  spec.options.set_output(v1::OUTPUT_SOUP);
  spec.options.set_selection(v1::SELECT_INTERIOR);
  auto s = c.CreateSession(spec);
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE((*s)->OpenStream().ok());
  size_t nonempty = 0;
  for (size_t k = 0; k < f.x.size(); ++k) {
    ASSERT_TRUE((*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    Surface got;
    ASSERT_TRUE((*s)->ReceiveSurface(&got).ok());
    const Surface want = ToSoup(ref[k], SurfaceSelect::InteriorOnly);
    ExpectSameSurface(want, got, "frame " + std::to_string(k));
    for (uint8_t i : got.interior) EXPECT_EQ(i, 1);
    nonempty += got.num_triangles() > 0;
  }
  EXPECT_GT(nonempty, 0u);
}

TEST(ServiceInProcess, ConcurrentSessionsKeepTheirOwnOrder) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  const std::vector<Surface> ref_t = Reference(sc, f, TransformMethod::TranslationOnly);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  std::vector<std::thread> threads;
  std::vector<int> ok(4, 0);
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      client::SessionSpec spec = SpecOf(*sc.mesh);
      if (t % 2) spec.options.set_method(v1::TRANSFORM_TRANSLATION);
      auto s = c.CreateSession(spec);
      if (!s.ok()) return;
      if (!(*s)->OpenStream().ok()) return;
      // Pipelined: all frames sent from a second thread while this one receives.
      std::thread sender([&] {
        for (size_t k = 0; k < f.x.size(); ++k)
          if (!(*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok()) return;
        (void)(*s)->CloseWrites();
      });
      int good = 0;
      for (size_t k = 0; k < f.x.size(); ++k) {
        Surface got;
        if (!(*s)->ReceiveSurface(&got).ok()) break;
        const Surface& want = (t % 2) ? ref_t[k] : ref[k];
        good += got.positions == want.positions && got.indices == want.indices && got.frame == int64_t(k);
      }
      sender.join();
      Surface extra;
      const Status end = (*s)->ReceiveSurface(&extra);
      if (absl::IsOutOfRange(end)) ok[size_t(t)] = good;
    });
  for (auto& th : threads) th.join();
  for (int t = 0; t < 4; ++t) EXPECT_EQ(ok[size_t(t)], int(f.x.size())) << "session " << t;
  EXPECT_EQ(c.GetStats()->frames(), int64_t(4 * f.x.size()));
}

TEST(ServiceInProcess, ClientDroppedMidStreamResumesAtNextFrame) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  auto s = c.CreateSession(SpecOf(*sc.mesh));
  ASSERT_TRUE(s.ok());
  ASSERT_TRUE((*s)->OpenStream().ok());
  for (size_t k = 0; k < 3; ++k) {
    ASSERT_TRUE((*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    Surface got;
    ASSERT_TRUE((*s)->ReceiveSurface(&got).ok());
  }
  (*s)->CancelStream();  // as a crashed client: no WritesDone, no Finish of its own
  // A new client object (as a restarted process would have) with only the id and token.
  client::Client c2(srv->InProcessChannel());
  auto again = c2.Attach((*s)->id(), (*s)->token());
  // The server notices the drop asynchronously; the session is free again once it has.
  for (int tries = 0; tries < 500 && again->Info()->streaming(); ++tries)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_FALSE(again->Info()->streaming());
  auto next = again->OpenStream();
  ASSERT_TRUE(next.ok()) << next.status();
  ASSERT_EQ(*next, 3);
  for (size_t k = 3; k < f.x.size(); ++k) {
    ASSERT_TRUE(again->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    Surface got;
    Status st = again->ReceiveSurface(&got);
    ASSERT_TRUE(st.ok()) << st;
    ExpectSameSurface(ref[k], got, "resumed frame " + std::to_string(k));
  }
  ASSERT_TRUE(again->CloseStream().ok());
}

TEST(ServiceInProcess, RestartWithStateDirResumesWithIdenticalOutput) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  const std::string dir = (std::filesystem::temp_directory_path() / ("shardmesh_state_" + std::to_string(::getpid()))).string();
  std::filesystem::remove_all(dir);
  std::string id, token;
  {
    auto srv = InProcessServer({}, dir);
    client::Client c(srv->InProcessChannel());
    auto s = c.CreateSession(SpecOf(*sc.mesh));
    ASSERT_TRUE(s.ok()) << s.status();
    id = (*s)->id();
    token = (*s)->token();
    ASSERT_TRUE((*s)->OpenStream().ok());
    for (size_t k = 0; k < 4; ++k) {
      ASSERT_TRUE((*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
      Surface got;
      ASSERT_TRUE((*s)->ReceiveSurface(&got).ok());
    }
    ASSERT_TRUE((*s)->CloseStream().ok());
    srv->Shutdown();
  }
  auto srv = InProcessServer({}, dir);
  client::Client c(srv->InProcessChannel());
  ASSERT_EQ(c.ListSessions()->sessions_size(), 1);
  auto s = c.Attach(id, token);
  auto next = s->OpenStream();
  ASSERT_TRUE(next.ok()) << next.status();
  ASSERT_EQ(*next, 4);
  for (size_t k = 4; k < f.x.size(); ++k) {
    ASSERT_TRUE(s->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    Surface got;
    Status st = s->ReceiveSurface(&got);
    ASSERT_TRUE(st.ok()) << st;
    ExpectSameSurface(ref[k], got, "frame after restart " + std::to_string(k));
  }
  ASSERT_TRUE(s->Close().ok());
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(dir) / id));
  std::filesystem::remove_all(dir);
}

TEST(ServiceInProcess, MovedOnlyFramesMatchFullFrames) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  const std::vector<Surface> ref = Reference(sc, f);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  auto s = c.CreateSession(SpecOf(*sc.mesh));
  ASSERT_TRUE(s.ok());
  ASSERT_TRUE((*s)->OpenStream().ok());
  for (size_t k = 0; k < f.x.size(); ++k) {
    if (k == 0) {
      ASSERT_TRUE((*s)->SendFrame(0, f.x[0].data(), f.x[0].size(), f.broken[0]).ok());
    } else {
      std::vector<int32_t> ids;
      std::vector<float> moved;
      for (size_t i = 0; i < f.x[k].size() / 3; ++i)
        if (f.x[k][3 * i] != f.x[k - 1][3 * i] || f.x[k][3 * i + 1] != f.x[k - 1][3 * i + 1] ||
            f.x[k][3 * i + 2] != f.x[k - 1][3 * i + 2]) {
          ids.push_back(int32_t(i));
          moved.insert(moved.end(), f.x[k].begin() + std::ptrdiff_t(3 * i), f.x[k].begin() + std::ptrdiff_t(3 * i + 3));
        }
      ASSERT_TRUE((*s)->SendMovedFrame(int64_t(k), ids, moved.data(), f.broken[k]).ok());
    }
    Surface got;
    ASSERT_TRUE((*s)->ReceiveSurface(&got).ok());
    ExpectSameSurface(ref[k], got, "frame " + std::to_string(k));
  }
}

TEST(ServiceInProcess, BreakInferenceFromPositionsOnly) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  client::SessionSpec spec = SpecOf(*sc.mesh);
  spec.options.set_break_stretch(0.05);
  auto s = c.CreateSession(spec);
  ASSERT_TRUE(s.ok());
  ASSERT_TRUE((*s)->OpenStream().ok());
  int64_t last_total = 0;
  for (size_t k = 0; k < f.x.size(); ++k) {
    ASSERT_TRUE((*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), {}).ok());
    Surface got;
    client::SurfaceMeta meta;
    ASSERT_TRUE((*s)->ReceiveSurface(&got, &meta).ok());
    EXPECT_GE(meta.header.broken_total(), last_total);  // sticky
    last_total = meta.header.broken_total();
    if (k < 2) {
      EXPECT_EQ(meta.header.broken_total(), 0) << "before the fragments separate";
    }
  }
  EXPECT_GT(last_total, 0);
}

TEST(Wire, AssemblerChecksOffsetsSizesAndArrays) {
  std::vector<float> dst(4);
  wire::ArrayAssembler a(8);
  a.Expect(v1::ARRAY_POSITIONS, dst.data(), 16);
  v1::Chunk c;
  c.set_array(v1::ARRAY_POSITIONS);
  c.set_data(std::string(12, '\0'));
  EXPECT_EQ(a.Add(c).code(), absl::StatusCode::kResourceExhausted);
  c.set_data(std::string(8, '\0'));
  c.set_offset(4);
  EXPECT_EQ(a.Add(c).code(), absl::StatusCode::kInvalidArgument);
  c.set_offset(0);
  EXPECT_TRUE(a.Add(c).ok());
  EXPECT_EQ(a.Complete().code(), absl::StatusCode::kInvalidArgument);
  c.set_offset(8);
  EXPECT_TRUE(a.Add(c).ok());
  EXPECT_TRUE(a.Complete().ok());
  c.set_offset(16);
  EXPECT_EQ(a.Add(c).code(), absl::StatusCode::kInvalidArgument);  // overflow
  c.set_array(v1::ARRAY_TETS);
  EXPECT_EQ(a.Add(c).code(), absl::StatusCode::kInvalidArgument);  // not announced
}

}  // namespace
}  // namespace shardmesh::testing
