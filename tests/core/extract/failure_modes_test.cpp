// Spec section 7, "where methods fail": each case shows the behaviour chosen.
#include "ExtractTestUtil.h"
#include "core/extract/Transform.h"
#include "core/extract/TransformImpl.h"
#include "core/metrics/Closure.h"
#include "core/metrics/Metrics.h"

#include <omp.h>

#include <algorithm>
#include <cstdio>
#include <limits>

namespace shardmesh::testing {
namespace {

Mat3f R(Quatf q) { return QuatToMat(q); }
Vec3f Mul(Quatf q, Vec3f v) { return R(q) * v; }
// Angle of the rotation taking a to b, accurate for small angles (chord, not acos).
double AngleBetween(Quatf a, Quatf b) {
  const double d = double(a.w) * b.w + double(a.x) * b.x + double(a.y) * b.y + double(a.z) * b.z;
  const double sg = d < 0 ? -1 : 1;
  const double cw = a.w - sg * b.w, cx = a.x - sg * b.x, cy = a.y - sg * b.y, cz = a.z - sg * b.z;
  return 4 * std::asin(std::min(1.0, std::sqrt(cw * cw + cx * cx + cy * cy + cz * cz) / 2));
}
Quatf AxisAngle(Vec3d axis, double angle) {
  const double n = Norm(axis), s = std::sin(angle / 2) / n;
  return {float(std::cos(angle / 2)), float(axis.x * s), float(axis.y * s), float(axis.z * s)};
}

// A particle 0 with the given neighbours; returns the fitted rotation.
Quatf Fit(const std::vector<Vec3d>& rest_nbrs, const std::vector<Vec3d>& world_nbrs, Quatf prev) {
  const int n = int(rest_nbrs.size());
  std::vector<float> X(4 * (n + 1), 0.f);  // rest rows (RestRows' layout), particle 0 at 0
  std::vector<float> x(3 * (n + 1), 0.f);
  std::vector<int32_t> off{0, n}, nbr, id;
  std::vector<uint8_t> broken(n, 0);
  off.resize(n + 2, n);
  for (int j = 0; j < n; ++j) {
    for (int k = 0; k < 3; ++k) {
      X[4 * (j + 1) + k] = float(rest_nbrs[j][k]);
      x[3 * (j + 1) + k] = float(world_nbrs[j][k]);
    }
    nbr.push_back(j + 1);
    id.push_back(j);
  }
  return FitParticleRotation(0, off.data(), nbr.data(), id.data(), broken.data(), X.data(), x.data(), prev);
}

TEST(FailureModes, NoNeighbourKeepsLastRotation) {
  const Quatf prev = AxisAngle({1, 2, 3}, 0.7);
  const Quatf q = Fit({}, {}, prev);
  EXPECT_EQ(q.w, prev.w);
  EXPECT_EQ(q.x, prev.x);
  EXPECT_EQ(q.y, prev.y);
  EXPECT_EQ(q.z, prev.z);
}

TEST(FailureModes, OneNeighbourTakesRotationClosestToPrevious) {
  // Previous rotation: 0.5 rad about z. The single bond (along x) now points along R_new x,
  // where R_new = small rotation about y after prev. The minimal-change answer is exactly that.
  const Quatf prev = AxisAngle({0, 0, 1}, 0.5);
  const Quatf step = AxisAngle({0, 1, 0}, 0.3);
  const Quatf truth = QuatMul(step, prev);
  const Vec3f d{1, 0, 0};
  const Vec3f w = Mul(truth, d);
  const Quatf q = Fit({{1, 0, 0}}, {{w.x, w.y, w.z}}, prev);
  const Vec3f got = Mul(q, d);
  EXPECT_NEAR(got.x, w.x, 1e-5);
  EXPECT_NEAR(got.y, w.y, 1e-5);
  EXPECT_NEAR(got.z, w.z, 1e-5);
  // The bond direction constrains two of three degrees of freedom; the change from prev must
  // be no larger than the angle the bond turned (0.3 rad about y, perpendicular to the bond).
  EXPECT_LE(AngleBetween(q, prev), 0.3 + 1e-4);
  // Fed again with the same data: bit-identical (no flicker).
  const Quatf q2 = Fit({{1, 0, 0}}, {{w.x, w.y, w.z}}, q);
  EXPECT_LT(AngleBetween(q, q2), 1e-6);
}

TEST(FailureModes, CollinearNeighboursKeepTwistFromPrevious) {
  const Quatf prev = AxisAngle({1, 0, 0}, 1.1);  // twist about the bond axis
  const Quatf q = Fit({{1, 0, 0}, {-1, 0, 0}}, {{1, 0, 0}, {-1, 0, 0}}, prev);
  // The neighbours say nothing about the twist about x: it stays where it was.
  EXPECT_LT(AngleBetween(q, prev), 1e-5);
}

TEST(FailureModes, ReflectedNeighbourhoodGivesARotationNotAReflection) {
  // World = rest mirrored in the x = 0 plane: the covariance has det < 0.
  std::vector<Vec3d> rest{{1, 0.1, 0}, {0, 1, 0.2}, {0.1, 0, 1}, {-0.5, 0.5, 0.5}};
  std::vector<Vec3d> world;
  for (auto p : rest) world.push_back({-p.x, p.y, p.z});
  const Quatf q = Fit(rest, world, {1, 0, 0, 0});
  const Mat3f M = R(q);
  EXPECT_NEAR(Determinant(M), 1.0, 1e-5);
  for (float v : M.m) EXPECT_TRUE(std::isfinite(v));
}

TEST(FailureModes, WarmStartedFitMatchesHornsClosedForm) {
  // The warm-started Newton fit must land on Horn's global optimum from any start: a start
  // near it (the usual frame), far from it (Newton's Hessian test sends it to Horn) and on
  // neighbourhoods that are stretched, sheared, mirrored (det A < 0) or flat.
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0.0, 1.0);
  int cases = 0;
  for (int k = 0; k < 400; ++k) {
    const Quatf truth = AxisAngle({g(rng), g(rng), g(rng)}, 3.0 * (k % 7) / 6.0);
    const Mat3f Rt = R(truth);
    double S[9];  // A = R_truth S, S random (k % 4 == 3: rank 2, a flat neighbourhood)
    for (double& v : S) v = 0.3 * g(rng);
    for (int d = 0; d < 3; ++d) S[4 * d] += (k % 4 == 3 && d == 2) ? 0.0 : 1.0 + 0.5 * d;
    if (k % 4 == 3)
      for (int c = 0; c < 3; ++c) S[6 + c] = 0;
    if (k % 5 == 4)
      for (int c = 0; c < 3; ++c) S[c] = -S[c];  // mirrored
    Mat3d A;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        A.m[3 * r + c] = Rt.m[3 * r] * S[c] + Rt.m[3 * r + 1] * S[3 + c] + Rt.m[3 * r + 2] * S[6 + c];
    double An[9];
    ASSERT_TRUE(NormalizedCovariance(A, An));
    for (double off : {0.0, 0.01, 0.1, 0.5, 1.5, 3.0}) {
      const Quatf prev = QuatMul(AxisAngle({g(rng), g(rng), g(rng)}, off), truth);
      const Quatf horn = HornRotation(An, prev);
      const Quatf q = ExtractRotation(A, prev);
      EXPECT_LT(AngleBetween(q, horn), 2e-6) << "case " << k << ", start " << off << " rad away";
      ++cases;
    }
  }
  EXPECT_EQ(cases, 2400);
}
TEST(FailureModes, BatchedFitEqualsOneAtATime) {
  // The CPU fits particles in batches (NewtonBatch: the first Newton steps of several fits in
  // vector lanes); each result must be ExtractRotation's bit for bit, on every kind of
  // neighbourhood and start, with lanes left empty (13 fits) and fits without a covariance.
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  int compared = 0, first_converged = 0;
  for (int batch = 0; batch < 60; ++batch) {
    const int n = 13;
    double A[n][9] = {};
    bool valid[n];
    Quatf prev[n], one[n];
    for (int l = 0; l < n; ++l) {
      const int k = batch * n + l;
      const Mat3f Rt = R(AxisAngle({g(rng), g(rng), g(rng)}, 3.0 * (k % 7) / 6.0));
      double S[9];
      for (double& v : S) v = 0.3 * g(rng);
      for (int d = 0; d < 3; ++d) S[4 * d] += (k % 4 == 3 && d == 2) ? 0.0 : 1.0 + 0.5 * d;
      if (k % 4 == 3)
        for (int c = 0; c < 3; ++c) S[6 + c] = 0;  // flat
      if (k % 5 == 4)
        for (int c = 0; c < 3; ++c) S[c] = -S[c];  // mirrored
      Mat3d M;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
          M.m[3 * r + c] = (k % 11 == 10) ? 0.0 : Rt.m[3 * r] * S[c] + Rt.m[3 * r + 1] * S[3 + c] + Rt.m[3 * r + 2] * S[6 + c];
      valid[l] = NormalizedCovariance(M, A[l]);
      prev[l] = AxisAngle({g(rng), g(rng), g(rng)}, (k % 3 == 0) ? 2.5 : 0.02 * (k % 5));
      one[l] = ExtractRotation(M, prev[l]);
      // the CUDA fit's main kernel: the first steps alone, where they converge, give the same,
      // from this start and from the answer itself (a frame that did not move)
      for (const Quatf start : {prev[l], one[l]}) {
        Quatf first{};
        if (!valid[l] || !NewtonFirstSteps(A[l], start, &first)) continue;
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"  // GCC 12, ExtractRotation inlined here
        const Quatf ref = ExtractRotation(M, start);
#pragma GCC diagnostic pop
        EXPECT_EQ(first.w, ref.w) << "first steps, fit " << k;
        EXPECT_EQ(first.x, ref.x) << "first steps, fit " << k;
        EXPECT_EQ(first.y, ref.y) << "first steps, fit " << k;
        EXPECT_EQ(first.z, ref.z) << "first steps, fit " << k;
        ++first_converged;
      }
    }
    Quatf got[n];
    std::copy(prev, prev + n, got);
    NewtonBatch(n, A, valid, got);
    for (int l = 0; l < n; ++l) {
      EXPECT_EQ(got[l].w, one[l].w) << "batch " << batch << " lane " << l;
      EXPECT_EQ(got[l].x, one[l].x) << "batch " << batch << " lane " << l;
      EXPECT_EQ(got[l].y, one[l].y) << "batch " << batch << " lane " << l;
      EXPECT_EQ(got[l].z, one[l].z) << "batch " << batch << " lane " << l;
      ++compared;
    }
  }
  EXPECT_EQ(compared, 780);
  EXPECT_GT(first_converged, 300);  // started at the answer, most converge in the first steps
}

TEST(FailureModes, ListAndPositionReadersGiveTheSameFit) {
  // The CUDA fit reads the bond lists with each bond's flag in the neighbour word (FlaggedLists)
  // and the positions in 16-byte rows (PositionRows); the vertices' anchors too. On a jittered
  // block, rotated and stretched, with a fifth of its bonds broken, every covariance and every
  // vertex position must be the one the plain readers (BondIdLists, Positions3) give, bit for bit.
  auto m = BlockLattice(6, 5, 4, 0.1, 0.25, 3);
  ASSERT_TRUE(m.ok()) << m.status();
  const int32_t N = m->num_particles();
  const Mat3f Rw = R(AxisAngle({1, 2, -1}, 0.6));
  std::vector<float> x(3 * size_t(N));
  for (int32_t i = 0; i < N; ++i) {
    const Vec3f p = Rw * Vec3f{float(m->X[i][0] * 1.1), float(m->X[i][1]), float(m->X[i][2] * 0.9)};
    for (int k = 0; k < 3; ++k) x[3 * i + k] = p[k] + 2.f;
  }
  std::vector<uint8_t> broken(size_t(m->num_bonds()), 0);
  for (const int32_t b : RandomBonds(*m, 0.2, 9)) broken[size_t(b)] = 1;
  std::vector<int32_t> flagged(m->bond_adj.size());
  for (size_t k = 0; k < flagged.size(); ++k)
    flagged[k] = int32_t(uint32_t(m->bond_adj[k]) | (broken[size_t(m->bond_adj_id[k])] ? FlaggedLists::kBroken : 0u));
  const std::vector<float> Xr = RestRows(*m);
  std::vector<float> x4;
  PositionRowsOf(x.data(), N, x4);
  const int32_t* off = m->bond_adj_offsets.data();
  const BondIdLists ids{m->bond_adj.data(), m->bond_adj_id.data(), broken.data()};
  int with_bonds = 0;
  for (int32_t i = 0; i < N; ++i) {
    double a[9], b[9];
    const bool any = ParticleCovarianceOver<Row4>(i, off[i], off[i + 1], ids, Xr.data(), Positions3{x.data()}, a);
    ASSERT_EQ(ParticleCovarianceOver<Row4>(i, off[i], off[i + 1], FlaggedLists{flagged.data()}, Xr.data(),
                                           PositionRows{x4.data()}, b),
              any);
    with_bonds += any;
    for (int k = 0; k < 9; ++k) ASSERT_EQ(a[k], b[k]) << "particle " << i << " entry " << k;
  }
  EXPECT_GT(with_bonds, N / 2);
  // vertices: one per particle, offset by a fixed vector, owned by it, under a random rotation each
  std::mt19937 rng(4);
  std::normal_distribution<double> g(0.0, 1.0);
  const size_t n = size_t(N);
  std::vector<Quatf> rot(n);
  for (Quatf& q : rot) q = AxisAngle({g(rng), g(rng), g(rng)}, 1.0);
  std::vector<int32_t> owner(n);
  std::vector<float> offset(3 * n), rn(3 * n);
  for (int32_t v = 0; v < N; ++v) {
    owner[v] = N - 1 - v;
    for (int k = 0; k < 3; ++k) {
      offset[3 * v + k] = float(0.03 * g(rng));
      rn[3 * v + k] = float(g(rng));
    }
  }
  std::vector<float> p3(3 * n), n3(3 * n), p4(3 * n), n4(3 * n);
  for (int32_t v = 0; v < N; ++v) {
    TransformVertexOf(v, owner.data(), offset.data(), rn.data(), rot.data(), Positions3{x.data()}, p3.data(), n3.data());
    TransformVertexOf(v, owner.data(), offset.data(), rn.data(), rot.data(), PositionRows{x4.data()}, p4.data(), n4.data());
  }
  EXPECT_EQ(p3, p4);
  EXPECT_EQ(n3, n4);
}

TEST(FailureModes, CpuFitEqualsTheSingleFitBitForBit) {
  // Transformer::Fit runs this machine's fastest build of the batch (AVX-512, AVX or SSE2;
  // core/extract/Transform.cpp); every rotation must be FitParticleRotation's (the portable
  // single fit over the full bond lists with their flags, as the CUDA fit reads them) bit for
  // bit, over frames that rotate, stretch and break the block, each fit warm-started from the last.
  auto m = BlockLattice(7, 6, 5, 0.1, 0.25, 5);
  ASSERT_TRUE(m.ok()) << m.status();
  const int32_t N = m->num_particles();
  Transformer xf(*m, TransformMethod::PerParticle);
  std::vector<uint8_t> broken(size_t(m->num_bonds()), 0);
  std::vector<Quatf> prev(size_t(N), Quatf{1, 0, 0, 0});
  const std::vector<float> Xr = RestRows(*m);
  int compared = 0;
  for (int frame = 0; frame < 4; ++frame) {
    std::vector<int32_t> newly;
    for (const int32_t b : RandomBonds(*m, 0.08, 20 + frame))
      if (!broken[size_t(b)]) broken[size_t(b)] = 1, newly.push_back(b);
    const Mat3f Rw = R(AxisAngle({1.0, 2.0 - frame, -1.0}, 0.3 * frame));
    std::vector<float> x(3 * size_t(N));
    for (int32_t i = 0; i < N; ++i) {
      const Vec3f p = Rw * Vec3f{float(m->X[i][0] * (1 + 0.05 * frame)), float(m->X[i][1]), float(m->X[i][2])};
      for (int k = 0; k < 3; ++k) x[3 * i + k] = p[k] + 1.5f;
    }
    xf.Fit(x.data(), broken, nullptr, newly);
    for (int32_t i = 0; i < N; ++i) {
      const Quatf one = FitParticleRotation(i, m->bond_adj_offsets.data(), m->bond_adj.data(), m->bond_adj_id.data(),
                                            broken.data(), Xr.data(), x.data(), prev[size_t(i)]);
      const Quatf got = xf.rotations()[size_t(i)];
      ASSERT_TRUE(got.w == one.w && got.x == one.x && got.y == one.y && got.z == one.z)
          << "frame " << frame << " particle " << i;
      prev[size_t(i)] = one;
      ++compared;
    }
  }
  EXPECT_EQ(compared, 4 * N);
}

TEST(FailureModes, VertexPlacementEqualsThePortableBodyOnAnyThreadCount) {
  // TransformVertices with many vertices a particle stores each vertex's rows as 16-byte
  // writes, each thread over its own block; the positions and normals must be TransformVertex's
  // (the CUDA kernel's body) bit for bit, with 1, 2 and 3 threads.
  constexpr size_t N = 40;
  constexpr int64_t V = 9 * int64_t(N) + 5;
  std::mt19937 rng(8);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<Quatf> rot(N);
  for (Quatf& q : rot) q = AxisAngle({g(rng), g(rng), g(rng)}, 2.0);
  std::vector<float> anchor(3 * N), offset(3 * size_t(V)), rn(3 * size_t(V));
  for (float& a : anchor) a = float(10 * g(rng));
  std::vector<int32_t> owner(static_cast<size_t>(V));
  std::vector<uint8_t> owns(N, 0);
  for (int64_t v = 0; v < V; ++v) {
    owner[size_t(v)] = int32_t((v * 7) % int64_t(N));
    owns[size_t(owner[size_t(v)])] = 1;
    for (int k = 0; k < 3; ++k) offset[size_t(3 * v + k)] = float(0.05 * g(rng)), rn[size_t(3 * v + k)] = float(g(rng));
  }
  std::vector<float> p_ref(3 * size_t(V)), n_ref(3 * size_t(V));
  for (int64_t v = 0; v < V; ++v)
    TransformVertex(int32_t(v), owner.data(), offset.data(), rn.data(), rot.data(), anchor.data(), p_ref.data(), n_ref.data());
  const int threads_before = omp_get_max_threads();
  for (int threads : {1, 2, 3}) {
    omp_set_num_threads(threads);
    std::vector<OwnerFrame> frames;
    std::vector<float> p(3 * size_t(V), -1.f), n(3 * size_t(V), -1.f);
    TransformVertices(V, owner.data(), offset.data(), rn.data(), int32_t(N), owns.data(), rot.data(), anchor.data(), frames,
                      p.data(), n.data());
    EXPECT_EQ(p, p_ref) << threads << " threads";
    EXPECT_EQ(n, n_ref) << threads << " threads";
  }
  omp_set_num_threads(threads_before);
}

TEST(FailureModes, RotationOverNinetyDegreesInOneFrame) {
  auto m = std::make_shared<RestMesh>(BlockLattice(4, 4, 4, 0.25, 0.2, 5).value());
  for (double angle : {2.0, 2.8, 3.1}) {
    auto ex = MakeExtractor(m, TransformMethod::PerParticle);
    auto rest = RestPositions(*m);
    ASSERT_TRUE(ex->Feed(rest.data(), rest.size(), {}).ok());
    auto broken = RandomBonds(*m, 0.3, 9);
    const Rigid r = RigidAbout({0.5, 0.5, 0.5}, {0.3, 1, 0.2}, angle, {0, 0, 0});
    std::vector<float> x(rest.size());
    for (size_t i = 0; i < m->X.size(); ++i) {
      const Vec3d w = r.Apply(m->X[i]);
      for (int k = 0; k < 3; ++k) x[3 * i + k] = float(w[k]);
    }
    ASSERT_TRUE(ex->Feed(x.data(), x.size(), broken).ok());
    std::vector<uint8_t> flags(m->num_bonds(), 0);
    for (int32_t b : broken) flags[b] = 1;
    const auto det = WellDetermined(*m, flags);
    const Surface& s = ex->surface();
    double err = 0;
    for (size_t v = 0; v < s.num_vertices(); ++v)
      if (det[s.owner[v]])
        err = std::max(err, Dist(&s.positions[3 * v], r.Apply({s.rest[3 * v], s.rest[3 * v + 1], s.rest[3 * v + 2]})));
    std::printf("rotation by %.1f rad in one frame, 30%% bonds broken: max error of determined vertices %.3g\n",
                angle, err);
    EXPECT_LT(err, 1e-5);
  }
  // With no breaks every particle is well determined: exact.
  auto ex = MakeExtractor(m, TransformMethod::PerParticle);
  auto rest = RestPositions(*m);
  ASSERT_TRUE(ex->Feed(rest.data(), rest.size(), {}).ok());
  const Rigid r = RigidAbout({0.5, 0.5, 0.5}, {0.3, 1, 0.2}, 3.0, {0, 0, 0});
  std::vector<float> x(rest.size());
  for (size_t i = 0; i < m->X.size(); ++i) {
    const Vec3d w = r.Apply(m->X[i]);
    for (int k = 0; k < 3; ++k) x[3 * i + k] = float(w[k]);
  }
  ASSERT_TRUE(ex->Feed(x.data(), x.size(), {}).ok());
  const Surface& s = ex->surface();
  for (size_t v = 0; v < s.num_vertices(); ++v)
    ASSERT_LT(Dist(&s.positions[3 * v], r.Apply({s.rest[3 * v], s.rest[3 * v + 1], s.rest[3 * v + 2]})), 1e-5);
}

TEST(FailureModes, CoincidentWorldPositionsStayFinite) {
  auto m = std::make_shared<RestMesh>(BlockLattice(2, 2, 2, 0.5, 0.1, 5).value());
  auto ex = MakeExtractor(m, TransformMethod::PerParticle);
  std::vector<float> x(3 * m->X.size(), 0.25f);  // everything collapsed onto one point
  ASSERT_TRUE(ex->Feed(x.data(), x.size(), {}).ok());
  for (float v : ex->surface().positions) ASSERT_TRUE(std::isfinite(v));
  for (float v : ex->surface().normals) ASSERT_TRUE(std::isfinite(v));
}

TEST(FailureModes, FarFromOriginFloat32) {
  auto sc = FragmentedBlock(6, 4, 4, 8);
  ASSERT_TRUE(sc.ok());
  const double offset = 1e5;
  auto ex = MakeExtractor(sc->mesh, TransformMethod::PerParticle);
  std::vector<float> x;
  std::vector<int32_t> broken;
  double err = 0;
  for (int k = 0; k < sc->num_frames; ++k) {
    sc->frame(k, x, broken);
    // The same frame, shifted far from the origin (as a float32 simulation would send it).
    std::vector<double> xd(x.begin(), x.end());
    for (size_t i = 0; i < x.size(); ++i) x[i] = float(xd[i] + offset);
    ASSERT_TRUE(ex->Feed(x.data(), x.size(), broken).ok());
    const Surface& s = ex->surface();
    for (size_t v = 0; v < s.num_vertices(); ++v) {
      const Vec3d p{s.rest[3 * v], s.rest[3 * v + 1], s.rest[3 * v + 2]};
      const Vec3d truth = sc->motion(k, sc->piece[s.owner[v]]).Apply(p) + Vec3d{offset, offset, offset};
      err = std::max(err, Dist(&s.positions[3 * v], truth));
    }
  }
  // float32 spacing at 1e5 is 2^-6 = 0.0078: the input itself is rounded that much. Working
  // relative to the owner keeps the output within a few of those ulps (not 1e5 * eps * R).
  const double ulp = std::ldexp(1.0, -6);
  std::printf("offset 1e5: max vertex error %.4g (float32 ulp there %.4g)\n", err, ulp);
  EXPECT_LT(err, 3 * ulp);
}

TEST(FailureModes, NonFinitePositionsRejectedAndStateIntact) {
  auto m = std::make_shared<RestMesh>(BlockLattice(3, 3, 3, 1.0 / 3, 0.2, 5).value());
  auto ex = MakeExtractor(m, TransformMethod::PerParticle);
  auto x = RestPositions(*m);
  ASSERT_TRUE(ex->Feed(x.data(), x.size(), RandomBonds(*m, 0.2, 1)).ok());
  const Surface before = ex->surface();
  const auto state = ex->SaveState();
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    auto y = x;
    y[3 * 7 + 1] = bad;
    const Status st = ex->Feed(y.data(), y.size(), RandomBonds(*m, 0.5, 2));
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(st.message().find("particle 7"), std::string::npos) << st;
  }
  // wrong count, bond id out of range
  EXPECT_EQ(ex->Feed(x.data(), x.size() - 1, {}).code(), absl::StatusCode::kInvalidArgument);
  const Status st = ex->Feed(x.data(), x.size(), {0, m->num_bonds()});
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find(std::to_string(m->num_bonds())), std::string::npos) << st;
  // Nothing changed.
  EXPECT_EQ(ex->SaveState().bond_broken, state.bond_broken);
  EXPECT_EQ(ex->SaveState().rotations, state.rotations);
  EXPECT_EQ(ex->surface().indices, before.indices);
  EXPECT_EQ(ex->surface().positions, before.positions);
}

TEST(FailureModes, ComponentSplitPopsPerComponentNotPerParticle) {
  // The hinged scene bends; at frame 6 the bridge breaks, splitting one component in two.
  auto sc = HingedScene(4, 10, 0.8);
  ASSERT_TRUE(sc.ok());
  const RestMesh& m = *sc->mesh;
  std::vector<int32_t> bridge;
  for (int32_t b = 0; b < m.num_bonds(); ++b)
    if (sc->piece[m.bonds[b][0]] != sc->piece[m.bonds[b][1]]) bridge.push_back(b);
  double ratio[2] = {0, 0};
  int mi = 0;
  for (TransformMethod method : {TransformMethod::PerParticle, TransformMethod::PerComponent}) {
    auto ex = MakeExtractor(sc->mesh, method);
    std::vector<float> x, prev_x;
    std::vector<int32_t> broken;
    Surface prev;
    for (int k = 0; k < sc->num_frames; ++k) {
      sc->frame(k, x, broken);
      if (k == 6) broken = bridge;
      ASSERT_TRUE(ex->Feed(x.data(), x.size(), broken).ok());
      const Surface& s = ex->surface();
      if (k == 6) {
        double vj = 0, pj = 0;
        for (size_t v = 0; v < prev.num_vertices(); ++v)
          vj = std::max(vj, Dist(&s.positions[3 * v], {prev.positions[3 * v], prev.positions[3 * v + 1], prev.positions[3 * v + 2]}));
        for (size_t i = 0; i < m.X.size(); ++i)
          pj = std::max(pj, Dist(&x[3 * i], {prev_x[3 * i], prev_x[3 * i + 1], prev_x[3 * i + 2]}));
        ratio[mi] = vj / pj;
      }
      prev = s;
      prev_x = x;
    }
    std::printf("component split, %s: largest vertex jump / largest particle jump = %.3f\n",
                TransformMethodName(method), ratio[mi]);
    ++mi;
  }
  EXPECT_LT(ratio[0], 1.5);  // per particle: no popping beyond the particles' own motion
  EXPECT_GT(ratio[1], 2.0);  // per component pops (measured 2.98)
}

// Non-rigid (ductile) motion: the per-particle surface follows the particles, so a body folded
// onto itself intersects itself. The behaviour chosen is to count it (spec section 7), never to
// hide it: 0 for the rigid block, > 0 once half of it is folded through the other half.
TEST(FailureModes, DuctileFoldIsCountedAsSelfIntersection) {
  auto m = std::make_shared<RestMesh>(BlockLattice(4, 4, 4, 0.25, 0.1, 3).value());
  auto ex = MakeExtractor(m, TransformMethod::PerParticle);
  auto x = RestPositions(*m);
  ASSERT_TRUE(ex->Feed(x.data(), x.size(), {}).ok());
  auto rigid = SelfIntersections(ex->surface().positions, ex->surface().indices);
  ASSERT_TRUE(rigid.ok()) << rigid.status();
  EXPECT_EQ(rigid->pairs, 0);
  // Fold: every particle with x < 0.5 is mirrored (with a small shear) to the other side.
  for (size_t i = 0; i < m->X.size(); ++i)
    if (m->X[i].x < 0.5) {
      x[3 * i] = float(1.0 - m->X[i].x);
      x[3 * i + 2] = float(m->X[i].z + 0.1 * (0.5 - m->X[i].x));
    }
  ASSERT_TRUE(ex->Feed(x.data(), x.size(), {}).ok());
  for (float v : ex->surface().positions) ASSERT_TRUE(std::isfinite(v));
  auto folded = SelfIntersections(ex->surface().positions, ex->surface().indices);
  ASSERT_TRUE(folded.ok()) << folded.status();
  std::printf("ductile fold: %lld self-intersecting triangle pairs (rigid: %lld)\n", (long long)folded->pairs,
              (long long)rigid->pairs);
  EXPECT_GT(folded->pairs, 0);
}

TEST(Extractor, SaveRestoreResumesIdentically) {
  auto sc = FragmentedBlock(5, 4, 6, 2);
  ASSERT_TRUE(sc.ok());
  auto a = MakeExtractor(sc->mesh, TransformMethod::PerParticle);
  std::vector<float> x;
  std::vector<int32_t> broken;
  for (int k = 0; k < 3; ++k) {
    sc->frame(k, x, broken);
    ASSERT_TRUE(a->Feed(x.data(), x.size(), broken).ok());
  }
  auto b = MakeExtractor(sc->mesh, TransformMethod::PerParticle);
  ASSERT_TRUE(b->RestoreState(a->SaveState()).ok());
  for (int k = 3; k < sc->num_frames; ++k) {
    sc->frame(k, x, broken);
    ASSERT_TRUE(a->Feed(x.data(), x.size(), broken).ok());
    ASSERT_TRUE(b->Feed(x.data(), x.size(), broken).ok());
    EXPECT_EQ(a->surface().positions, b->surface().positions);
    EXPECT_TRUE(CheckClosure(b->surface().indices).closed());
  }
}

}  // namespace
}  // namespace shardmesh::testing
