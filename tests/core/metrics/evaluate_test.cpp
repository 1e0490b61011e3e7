// Methods side by side on a small ground-truth scene (issue 7).
#include "core/metrics/Evaluate.h"

#include <gtest/gtest.h>
#include <malloc.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>

namespace shardmesh {
namespace {

TEST(Evaluate, ParsesMethods) {
  auto m = ParseEvalMethod("vdb:0.5:1.0");
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->kind, EvalMethod::Kind::Skin);
  EXPECT_DOUBLE_EQ(m->voxel_h, 0.5);
  EXPECT_DOUBLE_EQ(m->radius_h, 1.0);
  m = ParseEvalMethod("component+three");
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->transform, TransformMethod::PerComponent);
  EXPECT_EQ(m->f3, F3Set::Three);
  EXPECT_FALSE(ParseEvalMethod("vdb:0.5").ok());
  EXPECT_FALSE(ParseEvalMethod("vdb:x:1").ok());
  EXPECT_FALSE(ParseEvalMethod("bogus").ok());
  EXPECT_EQ(DefaultEvalMethods().size(), 6u);
}

TEST(Evaluate, FragmentsPerParticleIsExactAndOpenTranslationIsNot) {
  auto scene = FragmentedBlock(5, 3, 4, 3);
  ASSERT_TRUE(scene.ok()) << scene.status();
  std::vector<EvalMethod> ms;
  for (const char* s : {"particle", "translation", "truth", "vdb:0.5:1.0"}) ms.push_back(*ParseEvalMethod(s));
  EvalOptions o;
  auto rows = Evaluate(*scene, ms, o);
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->size(), 4u * 4u);
  for (const FrameRow& r : *rows) {
    SCOPED_TRACE(r.method + " frame " + std::to_string(r.frame));
    EXPECT_EQ(r.total_tets, scene->mesh->num_tets());
    if (r.method == "vdb:0.5:1.0") {
      EXPECT_TRUE(std::isnan(r.vertex_rms));
      EXPECT_EQ(r.dropped_particles, 0);
      EXPECT_GT(r.from_truth_mean, 0.0);
      continue;
    }
    EXPECT_DOUBLE_EQ(r.closure, 1.0);
    if (r.method == "particle" || r.method == "truth") {
      EXPECT_LT(r.vertex_rms, 1e-4);
      EXPECT_LT(r.to_truth_max, 1e-3);
    }
    if (r.frame >= 1) {
      EXPECT_EQ(r.pieces, 3);
      EXPECT_EQ(r.cracks_open, r.cracks);
      EXPECT_GT(r.cracks, 0);
    }
    if (r.method == "translation" && r.frame >= 2) {
      EXPECT_GT(r.vertex_rms, 0.01);
    }
  }
  const auto totals = Totals(*rows);
  ASSERT_EQ(totals.size(), 4u);
  EXPECT_EQ(totals[0].frame, -1);
  const std::string line = CsvLine(totals[0]);
  EXPECT_EQ(line.rfind(totals[0].scene + ",particle,-1,", 0), 0u) << line;
  const std::string header = CsvHeader();
  EXPECT_EQ(std::count(line.begin(), line.end(), ','), std::count(header.begin(), header.end(), ','));
}

TEST(Evaluate, WithoutTruthThePerParticleSurfaceIsTheReference) {
  // The fragments as a simulation would give them (no truth): distances are measured to the
  // per-particle surface, cracks where broken edges have opened by half an edge or more.
  auto scene = FragmentedBlock(5, 3, 8, 3);
  ASSERT_TRUE(scene.ok()) << scene.status();
  scene->piece.assign(scene->piece.size(), -1);
  std::vector<EvalMethod> ms;
  for (const char* s : {"particle", "translation", "vdb:0.5:1.0", "vdb:0.25:0.6"}) ms.push_back(*ParseEvalMethod(s));
  EvalOptions o;
  o.self_intersections = false;
  auto rows = Evaluate(*scene, ms, o);
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->size(), 8u * 4u);
  int64_t sites = 0, open_fine = 0, open_coarse = 0;
  for (const FrameRow& r : *rows) {
    SCOPED_TRACE(r.method + " frame " + std::to_string(r.frame));
    EXPECT_EQ(r.reference, "particle");
    EXPECT_TRUE(std::isnan(r.vertex_rms));
    ASSERT_GE(r.cracks, 0);
    EXPECT_LE(r.cracks_open, r.cracks);
    EXPECT_GE(r.cpu_ms, 0.0);
    // the Feed's split and page faults for shardmesh's methods, none for the skins
    const bool skin = r.method.rfind("vdb:", 0) == 0;
    EXPECT_EQ(std::isnan(r.topology_ms), skin);
    EXPECT_EQ(r.page_faults < 0, skin);
    if (!skin) {
      EXPECT_GE(r.topology_ms, 0.0);
      EXPECT_GE(r.rotations_ms, 0.0);
      EXPECT_GE(r.positions_ms, 0.0);
      EXPECT_LE(r.topology_ms + r.rotations_ms + r.positions_ms, r.ms + 1e-3);
    }
    if (r.method == "particle") {
      EXPECT_LT(r.to_truth_max, 1e-5);  // the reference itself (float rounding only)
      EXPECT_LT(r.from_truth_max, 1e-5);
      EXPECT_EQ(r.cracks_open, r.cracks);  // by construction
      sites += r.cracks;
    } else {
      EXPECT_GT(r.from_truth_mean, 0.0);
    }
    if (r.method == "vdb:0.5:1.0") open_coarse += r.cracks_open;
    if (r.method == "vdb:0.25:0.6") open_fine += r.cracks_open;
  }
  // The fragments drift apart: sites appear, the finer skin opens more of them than the
  // coarse one, and neither opens all (the youngest are narrower than its spheres).
  EXPECT_GT(sites, 0);
  EXPECT_LT(open_coarse, open_fine);
  EXPECT_LT(open_fine, sites);
  // Off: no reference, no distances, no cracks.
  o.reference_without_truth = false;
  auto c = Evaluate(*scene, ms, o);
  ASSERT_TRUE(c.ok()) << c.status();
  for (const FrameRow& r : *c) {
    EXPECT_EQ(r.reference, "");
    EXPECT_TRUE(std::isnan(r.to_truth_mean));
    EXPECT_EQ(r.cracks, -1);
  }
}

// Evaluate times its methods with the heap keeping what is freed (KeepFreedMemoryMapped): a
// block under 32 MiB comes from the heap, not from an mmap of its own, and stays there once
// freed (glibc's defaults map such a block on its own and unmap it on free).
TEST(Evaluate, KeepsFreedMemoryMapped) {
  mallopt(M_MMAP_THRESHOLD, 128 * 1024);  // glibc's defaults, whatever ran before in this process
  mallopt(M_TRIM_THRESHOLD, 128 * 1024);
  auto scene = FragmentedBlock(3, 2, 3, 2);
  ASSERT_TRUE(scene.ok()) << scene.status();
  EvalOptions o;
  o.self_intersections = false;
  ASSERT_TRUE(Evaluate(*scene, {*ParseEvalMethod("particle")}, o).ok());

  const size_t n = size_t(24) << 20;
  const struct mallinfo2 before = mallinfo2();
  char* volatile p = static_cast<char*>(std::malloc(n));
  ASSERT_NE(p, nullptr);
  std::memset(p, 1, n);
  const struct mallinfo2 during = mallinfo2();
  EXPECT_EQ(during.hblks, before.hblks) << "a 24 MiB block was mapped on its own";
  EXPECT_EQ(p[n - 1], 1);
  std::free(p);
  const struct mallinfo2 after = mallinfo2();
  EXPECT_GE(after.fordblks, n) << "the freed 24 MiB went back to the kernel";
}

}  // namespace
}  // namespace shardmesh
