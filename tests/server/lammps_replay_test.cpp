// LAMMPS dumps end to end: a block whose two halves separate, written as a dump (ids
// scattered, rows shuffled, columns in odd order), replayed through the service with breaks
// inferred from stretch and a Delaunay rest mesh, gives two closed pieces; `shardmesh replay`
// does the same from the command line; `shardmesh record` then replay gives the same
// surfaces as replaying the dump directly (with and without --bake).
#include "tests/common/TempDir.h"
#include "ReplayTestUtil.h"
#include "ServiceTestUtil.h"
#include "core/common/DisjointSets.h"
#include "core/io/FrameSource.h"
#include "core/io/lammps_dump/LammpsTestUtil.h"
#include "core/metrics/Closure.h"
#include "core/metrics/Evaluate.h"

#include <gmock/gmock.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <tuple>
#include <unistd.h>

namespace shardmesh::testing {
namespace {

namespace fs = std::filesystem;
constexpr double kStretch = 0.05;

struct Block {
  std::vector<int64_t> ids;    // LAMMPS id of generated particle p
  std::vector<int> half;       // 0 = left, 1 = right, per generated particle
  std::vector<DumpFrame> frames;
};

// 8 x 4 x 4 jittered lattice (spacing 1); from frame 2 on the halves x < 4 and x >= 4 move
// apart along x, and the right half also turns about z (rigidly).
Block SeparatingBlock() {
  Block b;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> jit(-0.15, 0.15);
  std::vector<Vec3d> X;
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 4; ++j)
      for (int i = 0; i < 8; ++i) {
        X.push_back(Vec3d{i + jit(rng), j + jit(rng), k + jit(rng)});
        b.half.push_back(i < 4 ? 0 : 1);
      }
  std::vector<int64_t> perm(X.size());
  std::iota(perm.begin(), perm.end(), int64_t(0));
  std::shuffle(perm.begin(), perm.end(), rng);
  for (size_t p = 0; p < X.size(); ++p) b.ids.push_back(7 * perm[p] + 3);  // scattered, not dense
  const double gap[] = {0, 0, 0.15, 0.4, 0.8, 1.3};
  for (int f = 0; f < 6; ++f) {
    DumpFrame fr;
    fr.timestep = 1000 * f;
    const double a = 0.05 * std::max(0, f - 2), c = std::cos(a), s = std::sin(a);
    for (size_t p = 0; p < X.size(); ++p) {
      Vec3d x = X[p];
      if (b.half[p] == 0) {
        x.x -= gap[f];
      } else {
        const double dx = x.x - 5.5, dy = x.y - 1.5;
        x = Vec3d{5.5 + c * dx - s * dy + gap[f], 1.5 + s * dx + c * dy, x.z};
      }
      fr.x.push_back(x);
    }
    b.frames.push_back(fr);
  }
  return b;
}

using shardmesh::testing::TempDir;

std::string WriteBlockDump(const TempDir& t, const Block& b) {
  const std::string p = t / "block.lammpstrj";
  WriteText(p, DumpText(b.frames, b.ids, {"type", "z", "vx", "id", "y", "x"}, 5));
  return p;
}

/// Components of a triangle set over its vertex ids (vertices in no triangle ignored).
std::vector<std::set<int32_t>> TriangleComponents(size_t num_vertices, const std::vector<uint32_t>& idx) {
  DisjointSets d(num_vertices);
  for (size_t t = 0; t + 2 < idx.size(); t += 3) {
    d.Unite(int32_t(idx[t]), int32_t(idx[t + 1]));
    d.Unite(int32_t(idx[t]), int32_t(idx[t + 2]));
  }
  std::map<int32_t, std::set<int32_t>> comps;
  for (uint32_t v : idx) comps[d.Find(int32_t(v))].insert(int32_t(v));
  std::vector<std::set<int32_t>> out;
  for (auto& [root, vs] : comps) out.push_back(vs);
  return out;
}

/// A surface as a sorted list of triangles, each its interior flag and its three vertices
/// (owner, world position) starting from the smallest (orientation kept): equal for two
/// surfaces that differ only in how vertices and triangles are numbered.
using Corner = std::tuple<int32_t, float, float, float>;
using Tri = std::tuple<uint8_t, Corner, Corner, Corner>;
std::vector<Tri> Canonical(const Surface& s) {
  std::vector<Tri> out;
  for (size_t t = 0; t < s.num_triangles(); ++t) {
    std::array<Corner, 3> c;
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = s.indices[3 * t + size_t(k)];
      c[size_t(k)] = {s.owner[v], s.positions[3 * v], s.positions[3 * v + 1], s.positions[3 * v + 2]};
    }
    const size_t m = size_t(std::min_element(c.begin(), c.end()) - c.begin());
    out.emplace_back(s.interior[t], c[m], c[(m + 1) % 3], c[(m + 2) % 3]);
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(LammpsReplay, TwoSeparatingHalvesReplayToTwoClosedPieces) {
  TempDir t("lmp_replay");
  const Block b = SeparatingBlock();
  auto src = OpenFrameSource({WriteBlockDump(t, b)});
  ASSERT_TRUE(src.ok()) << src.status();
  ASSERT_EQ((*src)->num_frames(), 6);
  // Particle i is the i-th smallest id: the half of each particle in that numbering.
  std::vector<std::pair<int64_t, int>> by_id;
  for (size_t p = 0; p < b.ids.size(); ++p) by_id.push_back({b.ids[p], b.half[p]});
  std::sort(by_id.begin(), by_id.end());
  const std::vector<Surface> out = ReplayThroughService(**src, kStretch);
  ASSERT_EQ(out.size(), 6u);
  // Before the halves move: one closed piece, no fracture triangles.
  for (int f = 0; f < 2; ++f) {
    EXPECT_EQ(TriangleComponents(out[size_t(f)].num_vertices(), out[size_t(f)].indices).size(), 1u) << f;
    EXPECT_EQ(std::count(out[size_t(f)].interior.begin(), out[size_t(f)].interior.end(), 1), 0) << f;
    EXPECT_TRUE(CheckClosure(out[size_t(f)].indices).closed()) << f;
  }
  // Apart: two closed pieces, each owned by one half, together owning every particle.
  const Surface& last = out.back();
  const ClosureReport cr = CheckClosure(last.indices);
  EXPECT_TRUE(cr.closed()) << cr.first_problem;
  EXPECT_GT(std::count(last.interior.begin(), last.interior.end(), 1), 0);
  const auto comps = TriangleComponents(last.num_vertices(), last.indices);
  ASSERT_EQ(comps.size(), 2u);
  std::set<int> halves;
  size_t owners_seen = 0;
  for (const auto& comp : comps) {
    std::set<int> h;
    std::set<int32_t> owners;
    for (int32_t v : comp) {
      h.insert(by_id[size_t(last.owner[size_t(v)])].second);
      owners.insert(last.owner[size_t(v)]);
    }
    ASSERT_EQ(h.size(), 1u) << "a piece mixes both halves";
    int64_t crack = 0;  // each piece has its side of the crack
    for (size_t tri = 0; tri < last.num_triangles(); ++tri)
      crack += last.interior[tri] && comp.count(int32_t(last.indices[3 * tri]));
    EXPECT_GT(crack, 0);
    halves.insert(*h.begin());
    owners_seen += owners.size();
    // Each piece alone is closed too.
    std::vector<uint32_t> idx;
    for (size_t tri = 0; tri < last.num_triangles(); ++tri)
      if (comp.count(int32_t(last.indices[3 * tri]))) idx.insert(idx.end(), &last.indices[3 * tri], &last.indices[3 * tri] + 3);
    EXPECT_TRUE(CheckClosure(idx).closed());
  }
  EXPECT_EQ(halves.size(), 2u);
  // (Not every lattice particle owns a vertex: the length-carved Delaunay mesh keeps the flat
  // hull slivers over particles jittered inwards, so those stay inside.)
  EXPECT_GT(owners_seen, b.ids.size() / 2);
}

TEST(LammpsReplay, CommandLineReplaysTheDumpAndAsksForTheThreshold) {
  TempDir t("lmp_cli");
  const Block b = SeparatingBlock();
  const std::string dump = WriteBlockDump(t, b);
  std::string out;
  ASSERT_EQ(RunCli("replay " + dump + " --in-process --out " + t / "noth" + " --format obj -q", &out), 1) << out;
  EXPECT_THAT(out, ::testing::HasSubstr("is a LAMMPS dump without bond breaks: pass --break-stretch S"));
  // A threshold typed but out of range is an error naming the option (-1 too, though the
  // option's "not given" default is -1).
  for (const char* bad : {"-1", "nan", "11", "-0.01"}) {
    ASSERT_EQ(RunCli("replay " + dump + " --in-process --out " + t / "bad_s" + " --format obj -q --break-stretch " + bad, &out),
              105 /* CLI11 ValidationError */)
        << bad << ": " << out;
    EXPECT_THAT(out, ::testing::HasSubstr("--break-stretch: " + std::string(bad) + " must be a number in [0, 10]")) << bad;
  }
  ASSERT_EQ(RunCli("replay " + dump + " --in-process --out " + t / "obj" + " --format obj -q --break-stretch 0.05", &out),
            0)
      << out;
  EXPECT_THAT(out, ::testing::HasSubstr("replayed 6 frames"));
  // The last frame's OBJ: two closed pieces (faces are 1-based "f a//a b//b c//c").
  std::ifstream in(t / "obj/frame_000005.obj");
  ASSERT_TRUE(in) << "no frame_000005.obj";
  std::vector<uint32_t> idx;
  size_t nv = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("v ", 0) == 0) ++nv;
    if (line.rfind("f ", 0) != 0) continue;
    std::istringstream ss(line.substr(2));
    for (int k = 0; k < 3; ++k) {
      std::string tok;
      ss >> tok;
      idx.push_back(uint32_t(std::stoul(tok.substr(0, tok.find('/'))) - 1));
    }
  }
  EXPECT_TRUE(CheckClosure(idx).closed());
  EXPECT_EQ(TriangleComponents(nv, idx).size(), 2u);
  // A bad value in a later snapshot stops the replay with its file and line.
  std::string text = DumpText(b.frames, b.ids, {"id", "x", "y", "z"}, 5);
  const size_t snap3 = text.find("ITEM: TIMESTEP\n3000\n");
  ASSERT_NE(snap3, std::string::npos);
  const size_t row = text.find("ITEM: ATOMS", snap3);
  const size_t row_end = text.find('\n', text.find('\n', row) + 1);  // end of the first row
  const size_t last_space = text.rfind(' ', row_end);
  const int64_t line = 1 + std::count(text.begin(), text.begin() + std::ptrdiff_t(row_end), '\n');
  text.replace(last_space + 1, row_end - last_space - 1, "nan");
  WriteText(t / "bad.dump", text);
  ASSERT_EQ(RunCli("replay " + t / "bad.dump" + " --in-process --out " + t / "bad" + " --format obj -q --break-stretch 0.05", &out),
            1)
      << out;
  EXPECT_THAT(out, ::testing::HasSubstr(t / "bad.dump" + ":" + std::to_string(line) + ": NaN value 'nan' in column z"));
}

// `shardmesh eval` reads the dump too (SceneFromFrames): breaks inferred from stretch, the
// per-particle surface closed in every frame and two pieces once the halves have parted, the
// crack open; without a break stretch it says which option to pass.
TEST(LammpsReplay, EvalReadsTheDumpAndAsksForTheThreshold) {
  TempDir t("eval_dump");
  const Block b = SeparatingBlock();
  const std::string dump = WriteBlockDump(t, b);
  const auto refused = SceneFromFrames({dump});
  ASSERT_FALSE(refused.ok());
  EXPECT_THAT(std::string(refused.status().message()), ::testing::HasSubstr("pass --break-stretch S"));

  auto scene = SceneFromFrames({dump}, kStretch);
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_EQ(scene->num_frames, int(b.frames.size()));
  EXPECT_EQ(scene->mesh->num_particles(), int32_t(b.ids.size()));
  EvalOptions o;
  o.self_intersections = false;
  std::vector<EvalMethod> methods = {*ParseEvalMethod("particle"), *ParseEvalMethod("translation")};
  auto rows = Evaluate(*scene, methods, o);
  ASSERT_TRUE(rows.ok()) << rows.status();
  int last = 0;
  for (const FrameRow& r : *rows) {
    EXPECT_EQ(r.closure, 1.0) << r.method << " frame " << r.frame;
    if (r.method == "particle" && r.frame == int(b.frames.size()) - 1) {
      last = 1;
      EXPECT_EQ(r.pieces, 2);
      EXPECT_GT(r.cracks, 0);
      EXPECT_EQ(r.cracks_open, r.cracks);
    }
  }
  EXPECT_EQ(last, 1);
}

TEST(LammpsReplay, RecordThenReplayGivesTheSameSurfacesAsTheDump) {
  TempDir t("lmp_record");
  const Block b = SeparatingBlock();
  const std::string dump = WriteBlockDump(t, b);
  auto direct_src = OpenFrameSource({dump});
  ASSERT_TRUE(direct_src.ok());
  const std::vector<Surface> direct = ReplayThroughService(**direct_src, kStretch);
  std::string out;
  ASSERT_EQ(RunCli("record " + dump + " -o " + t / "plain.h5", &out), 1) << out;  // no threshold given
  EXPECT_THAT(out, ::testing::HasSubstr("pass --break-stretch S"));
  ASSERT_EQ(RunCli("record " + dump + " -o " + t / "plain.h5 --break-stretch 0.05", &out), 0) << out;
  ASSERT_EQ(RunCli("record " + dump + " -o " + t / "baked.h5 --break-stretch 0.05 --bake", &out), 0) << out;
  EXPECT_THAT(out, ::testing::HasSubstr("rest mesh and"));
  for (const std::string name : {"plain.h5", "baked.h5"}) {
    auto cache = OpenFrameSource({t / name});
    ASSERT_TRUE(cache.ok()) << cache.status();
    ASSERT_STREQ((*cache)->kind(), "cache");
    ASSERT_EQ((*cache)->num_frames(), 6);
    const bool baked = name == "baked.h5";
    EXPECT_EQ((*cache)->lists_breaks(), baked) << name;
    EXPECT_EQ((*cache)->rest().tets.empty(), !baked) << name;
    EXPECT_EQ((*cache)->rest().break_stretch, baked ? 0.0 : kStretch) << name;
    // Replayed as `shardmesh replay` would: the cache's own break_stretch.
    const std::vector<Surface> got = ReplayThroughService(**cache, (*cache)->rest().break_stretch);
    ASSERT_EQ(got.size(), direct.size());
    for (size_t f = 0; f < got.size(); ++f)
      EXPECT_EQ(Canonical(got[f]), Canonical(direct[f])) << name << " frame " << f;
    if (baked) {
      int64_t listed = 0;
      std::vector<float> x;
      std::vector<int32_t> br;
      for (int64_t f = 0; f < 6; ++f) {
        ASSERT_TRUE((*cache)->ReadFrame(f, &x, &br).ok());
        listed += int64_t(br.size());
        if (f < 2) {
          EXPECT_TRUE(br.empty()) << f;
        }
      }
      EXPECT_GT(listed, 0);
    }
  }
  EXPECT_GT(std::count(direct.back().interior.begin(), direct.back().interior.end(), 1), 0);
}

TEST(LammpsReplay, RecordFromParticleFilesKeepsEveryFrame) {
  TempDir t("lmp_particles");
  const Block b = SeparatingBlock();
  fs::create_directories(t / "run");
  for (size_t f = 0; f < b.frames.size(); ++f) {
    std::vector<float> x;
    for (const Vec3d& p : b.frames[f].x) x.insert(x.end(), {float(p.x), float(p.y), float(p.z)});
    char name[64];
    std::snprintf(name, sizeof name, "run/particles_%06zu.bin", f);
    std::ofstream(t / name, std::ios::binary).write(reinterpret_cast<const char*>(x.data()), std::streamsize(4 * x.size()));
  }
  std::string out;
  ASSERT_EQ(RunCli("record " + t / "run" + " -o " + t / "p.h5 --break-stretch 0.05", &out), 0) << out;
  EXPECT_THAT(out, ::testing::HasSubstr("(particle files)"));
  auto r = CacheReader::Open(t / "p.h5");
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ((*r)->num_frames(), 6);
  ASSERT_EQ((*r)->num_particles(), int64_t(b.ids.size()));
  std::vector<float> x;
  std::vector<int32_t> br;
  ASSERT_TRUE((*r)->ReadFrame(4, &x, &br).ok());
  for (size_t p = 0; p < b.ids.size(); ++p) EXPECT_EQ(x[3 * p + 1], float(b.frames[4].x[p].y));
  const std::vector<Surface> got = ReplayThroughService(*OpenFrameSource({t / "p.h5"}).value(), kStretch);
  ASSERT_EQ(got.size(), 6u);
  EXPECT_EQ(TriangleComponents(got.back().num_vertices(), got.back().indices).size(), 2u);
}

}  // namespace
}  // namespace shardmesh::testing
