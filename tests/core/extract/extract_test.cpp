// Topology step and transform step: spec section 5 properties 5 (global closure) and 6 (rigid
// separation), incremental == full, stable vertex ids, the rigid-fragment and hinged scenes.
#include "ExtractTestUtil.h"
#include "core/extract/Topology.h"
#include "core/extract/Transform.h"
#include "core/mesh/Build.h"
#include "core/metrics/Closure.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <numeric>
#include <random>
#include <set>

namespace shardmesh::testing {
namespace {

std::shared_ptr<RestMesh> Block(int n, uint32_t seed) {
  auto m = BlockLattice(n, n, n, 1.0 / n, 0.2, seed);
  EXPECT_TRUE(m.ok()) << m.status();
  return std::make_shared<RestMesh>(std::move(m).value());
}

std::vector<int64_t> KeyTriangles(const Topology& t) {
  std::vector<int64_t> out;
  for (uint32_t v : t.triangles()) out.push_back(t.vertex_key()[v]);
  return out;
}

std::vector<int32_t> EdgesOfBonds(const RestMesh& m, const std::vector<int32_t>& bonds) {
  std::vector<int32_t> e;
  for (int32_t b : bonds)
    if (m.bond_edge[b] >= 0) e.push_back(m.bond_edge[b]);
  return e;
}

class GlobalClosure : public ::testing::TestWithParam<std::tuple<F3Set, double>> {};

TEST_P(GlobalClosure, UnionOfInteriorAndBoundaryIsClosed) {
  const auto [set, p] = GetParam();
  for (uint32_t seed : {1u, 2u, 3u}) {
    auto m = Block(4, seed);
    Topology topo(*m, set, {});
    ASSERT_TRUE(CheckClosure(topo.triangles()).closed()) << "intact block";
    topo.BreakEdges(EdgesOfBonds(*m, RandomBonds(*m, p, seed)));
    const ClosureReport r = CheckClosure(topo.triangles());
    EXPECT_TRUE(r.closed()) << "seed " << seed << ": " << r.first_problem << " (" << r.unmatched << " unmatched of "
                            << r.directed_edges << ")";
    EXPECT_GT(topo.num_triangles(), 0);
  }
}

// The same on Delaunay meshes of random points (slivers and all), carved by an edge bound.
TEST_P(GlobalClosure, DelaunayOfRandomPoints) {
  const auto [set, p] = GetParam();
  for (uint32_t seed : {5u, 6u}) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0, 1);
    std::vector<Vec3d> X(600);
    for (auto& x : X) x = {u(rng), u(rng), u(rng)};
    CarveOptions carve;
    carve.rule = CarveRule::Length;
    carve.max_edge = 0.25;
    auto m = BuildFromParticles(X, carve);
    ASSERT_TRUE(m.ok()) << m.status();
    Topology topo(*m, set, {});
    topo.BreakEdges(EdgesOfBonds(*m, RandomBonds(*m, p, seed)));
    const ClosureReport r = CheckClosure(topo.triangles());
    EXPECT_TRUE(r.closed()) << "seed " << seed << ": " << r.first_problem;
    EXPECT_GT(m->num_tets(), 1000);
  }
}

INSTANTIATE_TEST_SUITE_P(BothSets, GlobalClosure,
                         ::testing::Combine(::testing::Values(F3Set::Six, F3Set::Three),
                                            ::testing::Values(0.02, 0.1, 0.3, 0.6, 1.0)));

TEST(Topology, IncrementalEqualsFullAndIdsAreStable) {
  auto m = Block(5, 7);
  for (F3Set set : {F3Set::Six, F3Set::Three}) {
    Topology inc(*m, set, {});
    std::vector<int32_t> all;
    std::vector<int64_t> prev_keys = inc.vertex_key();
    uint64_t prev_version = inc.version();
    for (int batch = 0; batch < 6; ++batch) {
      auto e = EdgesOfBonds(*m, RandomBonds(*m, 0.05, 100 + batch));
      all.insert(all.end(), e.begin(), e.end());
      const int64_t n = inc.BreakEdges(e);
      EXPECT_GT(n, 0);
      EXPECT_GT(inc.version(), prev_version);
      prev_version = inc.version();
      // Old vertex ids keep their identity; new ones are appended.
      ASSERT_GE(inc.vertex_key().size(), prev_keys.size());
      EXPECT_TRUE(std::equal(prev_keys.begin(), prev_keys.end(), inc.vertex_key().begin()));
      prev_keys = inc.vertex_key();
      // The same breaks at once, and a full re-derivation, give the same triangles.
      Topology once(*m, set, {});
      once.BreakEdges(all);
      EXPECT_EQ(KeyTriangles(inc), KeyTriangles(once)) << "batch " << batch;
      EXPECT_EQ(inc.triangle_interior(), once.triangle_interior());
      // Rest normals kept by running sums agree with a fresh computation, vertex by vertex.
      std::map<int64_t, size_t> once_id;
      for (size_t v = 0; v < once.vertex_key().size(); ++v) once_id[once.vertex_key()[v]] = v;
      double worst = 0;
      for (size_t v = 0; v < inc.vertex_key().size(); ++v) {
        auto it = once_id.find(inc.vertex_key()[v]);
        if (it == once_id.end()) continue;
        for (int k = 0; k < 3; ++k)
          worst = std::max(worst, double(std::abs(inc.vertex_rest_normal()[3 * v + k] -
                                                  once.vertex_rest_normal()[3 * it->second + k])));
      }
      EXPECT_LT(worst, 1e-5) << "batch " << batch;
    }
    const auto before = KeyTriangles(inc);
    inc.RederiveAll();
    EXPECT_EQ(KeyTriangles(inc), before);
    // Breaking an already broken edge changes nothing.
    const uint64_t v = inc.version();
    EXPECT_EQ(inc.BreakEdges({all.front()}), 0);
    EXPECT_EQ(inc.version(), v);
  }
}

TEST(Topology, IntactBlockEmitsOnlyBoundary) {
  auto m = Block(3, 1);
  Topology topo(*m, F3Set::Six, {});
  int64_t boundary_faces = 0;
  for (uint8_t b : m->face_boundary) boundary_faces += b;
  EXPECT_EQ(topo.num_triangles(), boundary_faces);
  EXPECT_EQ(topo.num_active_tets(), 0);
  for (uint8_t f : topo.triangle_interior()) EXPECT_EQ(f, 0);
}

// Property 6: each component of the intact bonds gets its own random rigid motion; vertices
// whose owner keeps >= 2 non-collinear intact bonds land where the component's motion takes
// their rest point.
TEST(Transform, RigidSeparation) {
  for (F3Set set : {F3Set::Six, F3Set::Three}) {
    for (uint32_t seed : {11u, 12u}) {
      auto m = Block(5, seed);
      auto broken = RandomBonds(*m, 0.25, seed);
      std::vector<uint8_t> flags(m->num_bonds(), 0);
      for (int32_t b : broken) flags[b] = 1;
      const auto comp = BondComponents(*m, flags);
      std::mt19937 rng(seed);
      std::uniform_real_distribution<double> u(-1, 1);
      std::map<int32_t, Rigid> motion;
      for (int32_t c : comp)
        if (!motion.count(c))
          motion[c] = RigidAbout({u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng) + 2}, 3 * u(rng),
                                 {u(rng), u(rng), u(rng)});
      std::vector<float> x(3 * m->X.size());
      for (size_t i = 0; i < m->X.size(); ++i) {
        const Vec3d w = motion[comp[i]].Apply(m->X[i]);
        for (int k = 0; k < 3; ++k) x[3 * i + k] = float(w[k]);
      }
      const auto determined = WellDetermined(*m, flags);
      for (TransformMethod method : {TransformMethod::PerParticle, TransformMethod::PerComponent}) {
        auto ex = MakeExtractor(m, method, set);
        const auto rest = RestPositions(*m);
        ASSERT_TRUE(ex->Feed(rest.data(), rest.size(), {}).ok());
        ASSERT_TRUE(ex->Feed(x.data(), x.size(), broken).ok());
        const Surface& s = ex->surface();
        double max_err = 0;
        int64_t checked = 0;
        for (size_t v = 0; v < s.num_vertices(); ++v) {
          const int32_t o = s.owner[v];
          if (!determined[o]) continue;
          const Vec3d p{s.rest[3 * v], s.rest[3 * v + 1], s.rest[3 * v + 2]};
          max_err = std::max(max_err, Dist(&s.positions[3 * v], motion[comp[o]].Apply(p)));
          ++checked;
        }
        EXPECT_GT(checked, 100);
        EXPECT_LT(max_err, 2e-5) << TransformMethodName(method) << " seed " << seed;
      }
    }
  }
}

// The CPU fits only the particles some vertex follows (Transformer::Fit `only`). Against a
// Transformer that fits every particle every frame, on a body turning 0.4 rad a frame: every
// vertex lands in the same place, including those of an interior particle that a crack reaches
// only when all of its bonds break at once (its rotation is then its history: the body's
// rotation of the frame before, which only the catch-up fit knows), and a session restored just
// before that frame does the same.
TEST(Transform, FittingOnlyVertexOwnersKeepsEveryHistory) {
  auto m = Block(5, 21);
  const int32_t N = m->num_particles();
  Vec3d c{0, 0, 0};
  for (const Vec3d& X : m->X) c = c + X;
  c = (1.0 / N) * c;
  int32_t chip = 0;  // the particle nearest the centre: interior, owns no vertex at first
  for (int32_t i = 0; i < N; ++i)
    if (Norm(m->X[i] - c) < Norm(m->X[chip] - c)) chip = i;
  const int kFrames = 5, kChipFrame = 3;
  std::vector<std::vector<float>> xs(kFrames);
  std::vector<std::vector<int32_t>> breaks(kFrames);
  for (int k = 0; k < kFrames; ++k) {
    const Rigid r = RigidAbout(c, {1 / std::sqrt(14.0), 2 / std::sqrt(14.0), 3 / std::sqrt(14.0)}, 0.4 * k,
                               {0.1 * k, 0, 0});
    xs[k].resize(3 * size_t(N));
    for (int32_t i = 0; i < N; ++i) {
      const Vec3d w = r.Apply(m->X[i]);
      for (int a = 0; a < 3; ++a) xs[k][3 * i + a] = float(w[a]);
    }
  }
  for (int32_t b : RandomBonds(*m, 0.05, 5))  // elsewhere, away from the chip's tets
    if (Norm(m->X[m->bonds[b][0]] - m->X[chip]) > 0.45 && Norm(m->X[m->bonds[b][1]] - m->X[chip]) > 0.45)
      breaks[2].push_back(b);
  ASSERT_FALSE(breaks[2].empty());
  for (int32_t k = m->bond_adj_offsets[chip]; k < m->bond_adj_offsets[chip + 1]; ++k)
    breaks[kChipFrame].push_back(m->bond_adj_id[k]);

  auto ex = MakeExtractor(m, TransformMethod::PerParticle);
  Transformer all(*m, TransformMethod::PerParticle);
  std::vector<uint8_t> flags(m->num_bonds(), 0);
  Extractor::State saved;
  for (int k = 0; k < kFrames; ++k) {
    if (k == kChipFrame) saved = ex->SaveState();
    ASSERT_TRUE(ex->Feed(xs[k].data(), xs[k].size(), breaks[k]).ok());
    for (int32_t b : breaks[k]) flags[b] = 1;
    all.Fit(xs[k].data(), flags, nullptr, breaks[k]);
    const Surface& s = ex->surface();
    const bool chip_seen = std::count(s.owner.begin(), s.owner.end(), chip) > 0;
    ASSERT_EQ(chip_seen, k >= kChipFrame) << "frame " << k;
    double err = 0;
    for (size_t v = 0; v < s.num_vertices(); ++v) {
      const int32_t o = s.owner[v];
      const Mat3f R = QuatToMat(all.rotations()[o]);
      const Vec3f d{s.rest[3 * v] - float(m->X[o].x), s.rest[3 * v + 1] - float(m->X[o].y),
                    s.rest[3 * v + 2] - float(m->X[o].z)};
      const Vec3f w = R * d;
      const Vec3d want{w.x + xs[k][3 * o], w.y + xs[k][3 * o + 1], w.z + xs[k][3 * o + 2]};
      err = std::max(err, Dist(&s.positions[3 * v], want));
    }
    EXPECT_LT(err, 1e-5) << "frame " << k;
  }

  // Restored just before the chip's frame: the same surface as the uninterrupted run there.
  ASSERT_EQ(saved.last_positions.size(), 3 * size_t(N));
  auto ex2 = MakeExtractor(m, TransformMethod::PerParticle);
  ASSERT_TRUE(ex2->RestoreState(saved).ok());
  auto ex3 = MakeExtractor(m, TransformMethod::PerParticle);
  ASSERT_TRUE(ex3->RestoreState(saved).ok());
  for (int k = kChipFrame; k < kFrames; ++k) ASSERT_TRUE(ex2->Feed(xs[k].data(), xs[k].size(), breaks[k]).ok());
  ASSERT_EQ(ex2->surface().positions.size(), ex->surface().positions.size());
  double err = 0;
  for (size_t i = 0; i < ex->surface().positions.size(); ++i)
    err = std::max(err, double(std::abs(ex2->surface().positions[i] - ex->surface().positions[i])));
  EXPECT_LT(err, 1e-5);
  // A state whose last positions do not fit is refused, and the session is unchanged.
  Extractor::State bad = saved;
  bad.last_positions.resize(3);
  const Status st = ex3->RestoreState(bad);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(std::string(st.message()).find("last-position"), std::string::npos) << st;
}

// The CPU fit runs over intact-bond lists that each frame's breaks are dropped from (a few
// drops sorted, many counted by particle); every frame it must give, bit for bit, the portable
// body's fit over the full bond CSR with the broken flags.
TEST(Transform, IntactBondListsEqualTheFullCsrEveryFrame) {
  auto m = Block(6, 3);
  const int32_t N = m->num_particles();
  const std::vector<float> Xr = RestRows(*m);
  Transformer xf(*m, TransformMethod::PerParticle);
  std::vector<Quatf> want(size_t(N), Quatf{1, 0, 0, 0});
  std::vector<uint8_t> flags(m->num_bonds(), 0);
  std::mt19937 rng(11);
  std::normal_distribution<float> noise(0.f, 0.02f);
  std::vector<int32_t> order(size_t(m->num_bonds()));
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  const double share[] = {0, 0.002, 0.2, 0.001, 0.3, 0.0};  // few, many, few, many, none
  size_t used = 0;
  for (int k = 0; k < 6; ++k) {
    const size_t n = std::min(order.size() - used, size_t(share[k] * double(order.size())) + (share[k] > 0));
    std::vector<int32_t> breaks(order.begin() + std::ptrdiff_t(used), order.begin() + std::ptrdiff_t(used + n));
    used += n;
    if (k == 1 || k == 3) {
      ASSERT_LT(64 * breaks.size(), size_t(N)) << "frame " << k << " should take the few-drops path";
    }
    if (k == 2 || k == 4) {
      ASSERT_GE(64 * breaks.size(), size_t(N)) << "frame " << k;
    }
    std::vector<float> x(3 * size_t(N));
    for (int32_t i = 0; i < N; ++i)
      for (int a = 0; a < 3; ++a) x[3 * i + a] = float(m->X[i][a]) * (1.f + 0.1f * float(k)) + noise(rng);
    for (int32_t b : breaks) flags[b] = 1;
    xf.Fit(x.data(), flags, nullptr, breaks);
    int64_t differ = 0;
    for (int32_t i = 0; i < N; ++i) {
      want[i] = FitParticleRotation(i, m->bond_adj_offsets.data(), m->bond_adj.data(), m->bond_adj_id.data(),
                                    flags.data(), Xr.data(), x.data(), want[i]);
      const Quatf& got = xf.rotations()[i];
      differ += got.w != want[i].w || got.x != want[i].x || got.y != want[i].y || got.z != want[i].z;
    }
    EXPECT_EQ(differ, 0) << "frame " << k << ": " << differ << " of " << N << " rotations differ";
  }
}

double MaxPieceError(const SyntheticScene& sc, const Surface& s, int k, const std::vector<uint8_t>& use) {
  double e = 0;
  for (size_t v = 0; v < s.num_vertices(); ++v) {
    const int32_t o = s.owner[v];
    if (!use[o]) continue;
    const Vec3d p{s.rest[3 * v], s.rest[3 * v + 1], s.rest[3 * v + 2]};
    e = std::max(e, Dist(&s.positions[3 * v], sc.motion(k, sc.piece[o]).Apply(p)));
  }
  return e;
}

TEST(Scenes, RigidFragmentsExactForParticleAndComponent) {
  auto sc = FragmentedBlock(8, 6, 8, 3);
  ASSERT_TRUE(sc.ok()) << sc.status();
  std::vector<uint8_t> all(sc->mesh->X.size(), 1);
  for (TransformMethod method : {TransformMethod::PerParticle, TransformMethod::PerComponent,
                                 TransformMethod::TranslationOnly}) {
    auto ex = MakeExtractor(sc->mesh, method);
    std::vector<float> x;
    std::vector<int32_t> broken;
    double worst = 0;
    for (int k = 0; k < sc->num_frames; ++k) {
      sc->frame(k, x, broken);
      ASSERT_TRUE(ex->Feed(x.data(), x.size(), broken).ok());
      worst = std::max(worst, MaxPieceError(*sc, ex->surface(), k, all));
      EXPECT_TRUE(CheckClosure(ex->surface().indices).closed());
    }
    std::printf("rigid fragments, %s: max vertex error %.3g (block size 1)\n", TransformMethodName(method), worst);
    if (method == TransformMethod::TranslationOnly)
      EXPECT_GT(worst, 1e-3);  // translation only cannot follow the rotations
    else
      EXPECT_LT(worst, 1e-5);
  }
}

TEST(Scenes, HingedPerParticleFollowsPerComponentCannot) {
  auto sc = HingedScene(4, 10, 0.8);
  ASSERT_TRUE(sc.ok()) << sc.status();
  const RestMesh& m = *sc->mesh;
  // Particles whose bonds all stay inside their own piece (away from the bridge).
  std::vector<uint8_t> inner(m.X.size(), 0);
  for (int32_t i = 0; i < m.num_particles(); ++i) {
    if (sc->piece[i] < 0) continue;
    bool ok = true;
    for (int32_t k = m.bond_adj_offsets[i]; k < m.bond_adj_offsets[i + 1]; ++k)
      ok = ok && sc->piece[m.bond_adj[k]] == sc->piece[i];
    inner[i] = ok;
  }
  double err[2] = {0, 0};
  int mi = 0;
  for (TransformMethod method : {TransformMethod::PerParticle, TransformMethod::PerComponent}) {
    auto ex = MakeExtractor(sc->mesh, method);
    std::vector<float> x;
    std::vector<int32_t> broken;
    for (int k = 0; k < sc->num_frames; ++k) {
      sc->frame(k, x, broken);
      ASSERT_TRUE(ex->Feed(x.data(), x.size(), broken).ok());
      err[mi] = std::max(err[mi], MaxPieceError(*sc, ex->surface(), k, inner));
    }
    std::printf("hinged, %s: max vertex error on the pieces %.4g (piece size 1)\n", TransformMethodName(method), err[mi]);
    ++mi;
  }
  EXPECT_LT(err[0], 1e-5);  // per particle follows each piece exactly
  EXPECT_GT(err[1], 0.05);  // one fit for the whole component cannot
}

}  // namespace
}  // namespace shardmesh::testing
