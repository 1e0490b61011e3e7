// Rigid pieces from positions only (issue 23, "Done when"): a jittered block of 16^3 particles
// cut into 8 Voronoi pieces, each on its own rigid path (a drift, and a spin about its own
// axis that speeds up), written as a positions-only LAMMPS dump and replayed through the
// in-process service with breaks inferred (core/extract/BreakInference.h) and a Delaunay rest
// mesh. Neighbouring pieces drift apart, into each other and past each other, so many bonds
// across the cuts are compressed or slide in the first frame that moves: a stretch-only
// inference keeps those, and the fits of their particles blend two pieces' motions. In every
// frame:
//   - per particle, every vertex is within 1e-3 spacings of where its owner's piece's rigid
//     motion takes its rest point;
//   - per component, within 1e-5 spacings;
//   - the surface is closed.
// Vertices whose owner has fewer than two non-collinear intact bonds are left out (spec
// section 5, property 6: their rotation is not determined by the frame); the intact bonds are
// those of the same inference run on the same rest mesh (SceneFromFrames), and the test
// checks that such vertices are rare.
//
// Every bond across a cut must break in the first frame that moves: any bond left between two
// pieces joins them into one component, whose one fit is then off by spacings. So the pieces'
// relative drift in that frame (at least 0.6 spacings) is well above S times the longest bond
// (0.05 x 3), and the spin starts slowly (0.004-0.008 f^2 radians).
#include "ReplayTestUtil.h"
#include "core/extract/ExtractTestUtil.h"
#include "core/io/lammps_dump/LammpsTestUtil.h"
#include "core/metrics/Closure.h"
#include "core/metrics/Evaluate.h"
#include "tests/common/TempDir.h"

#include <gmock/gmock.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <numeric>
#include <random>

namespace shardmesh::testing {
namespace {

constexpr double kStretch = 0.05;
constexpr int kSide = 16;      // particles a side: 4096
constexpr int kPieces = 8;
constexpr int kFrames = 14;

struct Pieces {
  std::vector<Vec3d> X;          // rest positions, generated order
  std::vector<int64_t> ids;      // LAMMPS id of generated particle p
  std::vector<int> piece;        // per generated particle
  std::vector<Vec3d> centre, axis, drift;
  std::vector<double> spin;
  /// Piece q's rigid motion at frame f (f = 0: rest).
  Rigid Motion(int q, int f) const {
    return RigidAbout(centre[size_t(q)], axis[size_t(q)], spin[size_t(q)] * f * f, double(f) * drift[size_t(q)]);
  }
};

Pieces MakePieces() {
  Pieces b;
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> jit(-0.15, 0.15), u(-1, 1);
  const double c = 0.5 * (kSide - 1);
  for (int k = 0; k < kSide; ++k)
    for (int j = 0; j < kSide; ++j)
      for (int i = 0; i < kSide; ++i) b.X.push_back(Vec3d{i - c + jit(rng), j - c + jit(rng), k - c + jit(rng)});
  // One seed in each octant, moved about; drifts of 0.6 spacings a frame in directions that
  // differ by at least 0.6 spacings a frame between any two pieces.
  std::vector<Vec3d> seeds;
  for (int q = 0; q < kPieces; ++q)
    seeds.push_back(Vec3d{(q & 1 ? 4 : -4) + 1.5 * u(rng), (q & 2 ? 4 : -4) + 1.5 * u(rng), (q & 4 ? 4 : -4) + 1.5 * u(rng)});
  while (int(b.drift.size()) < kPieces) {
    Vec3d v{u(rng), u(rng), u(rng)};
    if (!(Norm(v) > 0.2 && Norm(v) <= 1)) continue;
    v = (0.6 / Norm(v)) * v;
    bool apart = true;
    for (const Vec3d& w : b.drift) apart = apart && Norm(v - w) >= 0.6;
    if (apart) b.drift.push_back(v);
  }
  for (int q = 0; q < kPieces; ++q) {
    b.axis.push_back(Vec3d{u(rng), u(rng), u(rng)});
    b.spin.push_back(0.004 + 0.002 * (u(rng) + 1));
  }
  b.centre.assign(kPieces, Vec3d{0, 0, 0});
  std::vector<int> count(kPieces, 0);
  for (const Vec3d& p : b.X) {
    int best = 0;
    for (int q = 1; q < kPieces; ++q)
      if (Norm(p - seeds[size_t(q)]) < Norm(p - seeds[size_t(best)])) best = q;
    b.piece.push_back(best);
    b.centre[size_t(best)] = b.centre[size_t(best)] + p;
    ++count[size_t(best)];
  }
  for (int q = 0; q < kPieces; ++q) b.centre[size_t(q)] = (1.0 / count[size_t(q)]) * b.centre[size_t(q)];
  std::vector<int64_t> perm(b.X.size());
  std::iota(perm.begin(), perm.end(), int64_t(0));
  std::shuffle(perm.begin(), perm.end(), rng);
  for (int64_t p : perm) b.ids.push_back(5 * p + 2);  // scattered, not dense
  return b;
}

std::vector<DumpFrame> DumpFrames(const Pieces& b) {
  std::vector<DumpFrame> frames;
  for (int f = 0; f < kFrames; ++f) {
    DumpFrame fr;
    fr.timestep = 100 * f;
    for (size_t p = 0; p < b.X.size(); ++p) fr.x.push_back(b.Motion(b.piece[p], f).Apply(b.X[p]));
    frames.push_back(std::move(fr));
  }
  return frames;
}

TEST(RigidPiecesReplay, EveryVertexFollowsItsPieceInEveryFrame) {
  TempDir t("rigid_pieces");
  const Pieces b = MakePieces();
  ASSERT_GE(b.X.size(), 4000u);
  const std::vector<DumpFrame> frames = DumpFrames(b);
  const std::string dump = t / "pieces.lammpstrj";
  WriteText(dump, DumpText(frames, b.ids, {"id", "type", "x", "y", "z"}, 3));
  auto src = OpenFrameSource({dump});
  ASSERT_TRUE(src.ok()) << src.status();
  ASSERT_EQ((*src)->num_frames(), kFrames);
  // Service particle i is the i-th smallest id.
  std::vector<std::pair<int64_t, int>> by_id;
  for (size_t p = 0; p < b.ids.size(); ++p) by_id.push_back({b.ids[p], int(p)});
  std::sort(by_id.begin(), by_id.end());
  std::vector<int> piece_of(by_id.size());
  for (size_t i = 0; i < by_id.size(); ++i) piece_of[i] = b.piece[size_t(by_id[i].second)];

  // The same rest mesh and inference, to know each frame's intact bonds; and the test's
  // premise: in the first frame that moves, many bonds across the cuts are within S by
  // strain (compressed, or sliding), which only the residual test finds.
  auto scene = SceneFromFrames({dump}, kStretch);
  ASSERT_TRUE(scene.ok()) << scene.status();
  const RestMesh& mesh = *scene->mesh;
  std::vector<std::vector<uint8_t>> intact_ok;  // per frame: owners with a determined rotation
  {
    std::vector<uint8_t> broken(size_t(mesh.num_bonds()), 0);
    std::vector<float> x;
    std::vector<int32_t> newly;
    for (int f = 0; f < kFrames; ++f) {
      scene->frame(f, x, newly);
      for (int32_t k : newly) broken[size_t(k)] = 1;
      if (f == 1) {
        int64_t across = 0, not_stretched = 0, compressed = 0;
        for (int32_t k = 0; k < mesh.num_bonds(); ++k) {
          const Edge& e = mesh.bonds[size_t(k)];
          if (piece_of[size_t(e[0])] == piece_of[size_t(e[1])]) continue;
          ++across;
          const Vec3d d{x[3 * e[1]] - double(x[3 * e[0]]), x[3 * e[1] + 1] - double(x[3 * e[0] + 1]),
                        x[3 * e[1] + 2] - double(x[3 * e[0] + 2])};
          const double strain = Norm(d) / Norm(mesh.X[size_t(e[1])] - mesh.X[size_t(e[0])]) - 1;
          not_stretched += strain <= kStretch;
          compressed += strain < -kStretch;
        }
        EXPECT_GT(across, 1000);
        EXPECT_GT(not_stretched, across / 5) << "bonds across that a stretch-only inference keeps";
        EXPECT_GT(compressed, across / 20);
      }
      intact_ok.push_back(WellDetermined(mesh, broken));
    }
    // Every bond across a cut is found, and no other (a particle at a piece's corner with few
    // bonds into its own piece could fit its neighbours' motion and break its own bonds; the
    // consensus step of BreakInferenceImpl.h keeps it on its own piece here).
    int64_t missed = 0, extra = 0, across_all = 0;
    for (int32_t k = 0; k < mesh.num_bonds(); ++k) {
      const bool across = piece_of[size_t(mesh.bonds[size_t(k)][0])] != piece_of[size_t(mesh.bonds[size_t(k)][1])];
      across_all += across;
      missed += across && !broken[size_t(k)];
      extra += !across && broken[size_t(k)];
    }
    std::printf("%d bonds, %lld across the cuts: %lld of those missed, %lld bonds within pieces broken\n",
                mesh.num_bonds(), (long long)across_all, (long long)missed, (long long)extra);
    EXPECT_EQ(missed, 0);
    EXPECT_EQ(extra, 0);
  }

  for (const auto method : {v1::TRANSFORM_PER_PARTICLE, v1::TRANSFORM_PER_COMPONENT}) {
    const bool per_particle = method == v1::TRANSFORM_PER_PARTICLE;
    const double bound = per_particle ? 1e-3 : 1e-5;
    const std::vector<Surface> out = ReplayThroughService(**src, kStretch, method, /*send_rest=*/true);
    ASSERT_EQ(out.size(), size_t(kFrames));
    for (int f = 0; f < kFrames; ++f) {
      const Surface& s = out[size_t(f)];
      ASSERT_EQ(s.rest.size(), 3 * s.num_vertices());
      const ClosureReport cr = CheckClosure(s.indices);
      EXPECT_TRUE(cr.closed()) << "frame " << f << ": " << cr.first_problem;
      double worst = 0;
      int64_t left_out = 0, worst_v = -1;
      for (size_t v = 0; v < s.num_vertices(); ++v) {
        const int32_t o = s.owner[v];
        if (!intact_ok[size_t(f)][size_t(o)]) {
          ++left_out;
          continue;
        }
        const Vec3d r{s.rest[3 * v], s.rest[3 * v + 1], s.rest[3 * v + 2]};
        const double err = Dist(&s.positions[3 * v], b.Motion(piece_of[size_t(o)], f).Apply(r));
        if (err > worst) worst = err, worst_v = int64_t(v);
      }
      std::printf("%s frame %d: worst %.3g spacings, %lld of %zu vertices left out\n", per_particle ? "particle" : "component", f, worst, (long long)left_out, s.num_vertices());
      EXPECT_LT(worst, bound) << (per_particle ? "per particle" : "per component") << ", frame " << f
                              << ", vertex " << worst_v;
      // (With every bond across a cut broken and no other, no vertex here is left out.)
      EXPECT_LT(left_out, int64_t(s.num_vertices() / 100)) << "frame " << f;
    }
    // The pieces have parted: the surface has fracture triangles.
    const Surface& last = out.back();
    EXPECT_GT(std::count(last.interior.begin(), last.interior.end(), 1), 0);
  }
}

}  // namespace
}  // namespace shardmesh::testing
