// Caches: a written cache reads back bit for bit; bad input is refused naming the element;
// stretch inference is sticky.
#include "core/extract/BreakInference.h"
#include "core/io/Cache.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <limits>

namespace shardmesh {
namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / (name + std::to_string(::getpid()) + ".h5")).string();
}

CacheRest TwoTets() {
  CacheRest r;
  r.X = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
  r.tets = {{0, 1, 2, 3}, {1, 2, 3, 4}};
  r.break_stretch = 0.25;
  return r;
}

TEST(Cache, RoundTripFramesAndRaggedBreaks) {
  const std::string path = TempPath("cache_rt");
  {
    auto w = CacheWriter::Create(path, TwoTets());
    ASSERT_TRUE(w.ok()) << w.status();
    for (int f = 0; f < 3; ++f) {
      std::vector<float> x(15);
      for (int i = 0; i < 15; ++i) x[size_t(i)] = float(f * 100 + i) * 0.5f;
      std::vector<int32_t> broken;
      if (f == 1) broken = {4, 2};
      ASSERT_TRUE((*w)->AppendFrame(x.data(), x.size(), broken, 0.1 * f).ok());
    }
    EXPECT_EQ((*w)->num_frames(), 3);
  }
  auto r = CacheReader::Open(path);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ((*r)->num_frames(), 3);
  EXPECT_EQ((*r)->num_particles(), 5);
  EXPECT_EQ((*r)->rest().tets.size(), 2u);
  EXPECT_EQ((*r)->rest().tets[1], (Tet{1, 2, 3, 4}));
  EXPECT_TRUE((*r)->rest().bonds.empty());
  EXPECT_EQ((*r)->rest().break_stretch, 0.25);
  for (int f = 0; f < 3; ++f) {
    std::vector<float> x;
    std::vector<int32_t> b;
    double t = 0;
    ASSERT_TRUE((*r)->ReadFrame(f, &x, &b, &t).ok());
    ASSERT_EQ(x.size(), 15u);
    for (int i = 0; i < 15; ++i) EXPECT_EQ(x[size_t(i)], float(f * 100 + i) * 0.5f);
    EXPECT_EQ(b, f == 1 ? std::vector<int32_t>({4, 2}) : std::vector<int32_t>());
    EXPECT_DOUBLE_EQ(t, 0.1 * f);
  }
  EXPECT_EQ((*r)->ReadFrame(3, nullptr, nullptr).code(), absl::StatusCode::kInvalidArgument);
  auto mesh = BuildRestMesh((*r)->rest());
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->num_tets(), 2);
  std::filesystem::remove(path);
}

TEST(Cache, RefusesBadInputNamingIt) {
  const std::string path = TempPath("cache_bad");
  CacheRest r = TwoTets();
  r.tets[1][3] = 9;
  auto w = CacheWriter::Create(path, r);
  EXPECT_EQ(w.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(w.status().message()).find("tet 1: particle id 9"), std::string::npos) << w.status();
  auto ok = CacheWriter::Create(path, TwoTets());
  ASSERT_TRUE(ok.ok());
  std::vector<float> x(15, 1.f);
  x[7] = std::numeric_limits<float>::infinity();
  Status s = (*ok)->AppendFrame(x.data(), x.size(), {});
  EXPECT_NE(std::string(s.message()).find("particle 2: coordinate y"), std::string::npos) << s;
  EXPECT_EQ((*ok)->AppendFrame(x.data(), 12, {}).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*ok)->num_frames(), 0);
  ok->reset();
  EXPECT_FALSE(CacheReader::Open(path + ".missing").ok());
  std::filesystem::remove(path);
}

TEST(BreakInference, StretchOverThresholdBreaksAndStaysBroken) {
  auto m = FinalizeRestMesh({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {{0, 1, 2, 3}});
  ASSERT_TRUE(m.ok()) << m.status();
  std::vector<uint8_t> broken(size_t(m->num_bonds()), 0);
  // Particle 1 moves to x = 1.2: bond (0,1) stretches by exactly 20 %.
  std::vector<float> x = {0, 0, 0, 1.2f, 0, 0, 0, 1, 0, 0, 0, 1};
  std::vector<int32_t> newly;
  ASSERT_TRUE(InferBreaks(*m, x.data(), x.size(), 0.25, broken, &newly).ok());
  EXPECT_TRUE(newly.empty());
  x[3] = 1.5f;  // 50 % on (0,1); (1,2) and (1,3): sqrt(1.5^2+1)/sqrt(2) - 1 = 0.275
  ASSERT_TRUE(InferBreaks(*m, x.data(), x.size(), 0.25, broken, &newly).ok());
  std::vector<int32_t> want = {m->FindEdge(0, 1), m->FindEdge(1, 2), m->FindEdge(1, 3)};
  std::sort(want.begin(), want.end());
  EXPECT_EQ(newly, want);
  x[3] = 1.0f;  // back at rest: still broken, nothing new
  newly.clear();
  ASSERT_TRUE(InferBreaks(*m, x.data(), x.size(), 0.25, broken, &newly).ok());
  EXPECT_TRUE(newly.empty());
  int count = 0;
  for (uint8_t b : broken) count += b;
  EXPECT_EQ(count, 3);
  x[5] = std::numeric_limits<float>::quiet_NaN();
  Status s = InferBreaks(*m, x.data(), x.size(), 0.25, broken, &newly);
  EXPECT_NE(std::string(s.message()).find("particle 1: coordinate z"), std::string::npos) << s;
  EXPECT_EQ(InferBreaks(*m, x.data(), x.size(), 0, broken, &newly).code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace shardmesh
