// Break inference (core/extract/BreakInference.h): rigid motions of any size, uniform
// deformations with |F - R| below the threshold and position noise of 0.1 S spacings break
// nothing; tension, compression and sliding across a cut beyond the threshold break every bond
// across it and nothing else; breaks never heal; the result is the same for any thread count;
// bad thresholds are refused, naming the option.
#include "core/extract/BreakInference.h"
#include "core/extract/BreakInferenceImpl.h"
#include "core/scenes/Synthetic.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <limits>
#include <random>

namespace shardmesh::testing {
namespace {

constexpr double kH = 1.0;  // lattice spacing

RestMesh Block(int n, uint32_t seed) {
  auto m = BlockLattice(n, n, n, kH, 0.25, seed);
  EXPECT_TRUE(m.ok()) << m.status();
  return std::move(m).value();
}

/// x = M (X - c) + c + t for every particle (M any 3x3, row-major).
std::vector<float> Affine(const RestMesh& m, const double M[9], const Vec3d& c, const Vec3d& t) {
  std::vector<float> x(3 * m.X.size());
  for (size_t i = 0; i < m.X.size(); ++i) {
    const Vec3d p = m.X[i] - c;
    for (int r = 0; r < 3; ++r) x[3 * i + size_t(r)] = float(M[3 * r] * p.x + M[3 * r + 1] * p.y + M[3 * r + 2] * p.z + c[r] + t[r]);
  }
  return x;
}

Vec3d Centre(const RestMesh& m) {
  Vec3d c{0, 0, 0};
  for (const Vec3d& p : m.X) c = c + p;
  return (1.0 / double(m.X.size())) * c;
}

/// The bonds InferBreaks breaks over the frames (each frame's finds appended, S fixed).
std::vector<int32_t> InferAll(const RestMesh& m, const std::vector<std::vector<float>>& frames, double s,
                         std::vector<uint8_t>* broken_out = nullptr) {
  std::vector<uint8_t> broken(size_t(m.num_bonds()), 0);
  std::vector<int32_t> newly;
  BreakInferenceScratch scratch;
  for (const auto& x : frames) {
    Status st = InferBreaks(m, x.data(), x.size(), s, broken, &newly, &scratch);
    EXPECT_TRUE(st.ok()) << st;
  }
  if (broken_out) *broken_out = broken;
  return newly;
}

void Mul(const double A[9], const double B[9], double C[9]) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
}

TEST(BreakInference, RigidMotionOfAnySizeBreaksNothing) {
  const RestMesh m = Block(9, 3);
  const Vec3d c = Centre(m);
  for (double step : {0.3, 1.7, 3.1}) {  // radians a frame: small, large, nearly a half turn
    std::vector<std::vector<float>> frames;
    for (int f = 0; f < 30; ++f) {  // 9, 51 and 93 radians: several full turns
      const Rigid r = RigidAbout(c, Vec3d{0.3, -0.8, 0.5}, step * f, Vec3d{3.0 * f, -1.5 * f, 0.5 * f});
      frames.push_back(Affine(m, r.R, Vec3d{0, 0, 0}, Vec3d{r.t[0], r.t[1], r.t[2]}));
    }
    for (double s : {0.005, 0.05, 0.5}) EXPECT_TRUE(InferAll(m, frames, s).empty()) << "step " << step << " S " << s;
  }
}

// A uniform deformation F = R U with |F - R| = |U - I| = 0.8 S (spectral norm): a stretch
// along a skew axis, a compression, and a simple shear, each under a large rotation.
TEST(BreakInference, UniformDeformationBelowThresholdBreaksNothing) {
  const RestMesh m = Block(9, 5);
  const Vec3d c = Centre(m);
  const Rigid turn = RigidAbout(c, Vec3d{1, 2, -0.5}, 2.4, Vec3d{5, 0, -2});
  for (double s : {0.01, 0.05, 0.2}) {
    const double e = 0.8 * s;
    // Simple shear I + g e_x e_y^T: singular values s+ = sqrt(1 + g^2/4) + g/2 and 1/s+, so
    // |F - R| = s+ - 1 = e where g = s+ - 1/s+ with s+ = 1 + e.
    const double g = ((1 + e) * (1 + e) - 1) / (1 + e);
    const double shear[9] = {1, g, 0, 0, 1, 0, 0, 0, 1};
    // Stretch by 1 + e along the unit axis a, compression by 1 - e along b (orthogonal to a).
    const Vec3d a{0.6, 0.0, 0.8}, b{0.0, 1.0, 0.0};
    double stretch[9], squash[9];
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) {
        stretch[3 * r + k] = (r == k) + e * a[r] * a[k] - e * b[r] * b[k];
        squash[3 * r + k] = (r == k) - e * a[r] * a[k];
      }
    for (const double* U : {static_cast<const double*>(shear), static_cast<const double*>(stretch),
                            static_cast<const double*>(squash)}) {
      double F[9];
      Mul(turn.R, U, F);
      std::vector<std::vector<float>> frames = {Affine(m, U, c, Vec3d{0, 0, 0}), Affine(m, F, c, Vec3d{5, 0, -2})};
      EXPECT_TRUE(InferAll(m, frames, s).empty()) << "S " << s << " U[1] " << U[1];
    }
    // The same shear at 1.5 S breaks bonds (the test above can fail).
    const double g2 = 2 * 1.5 * s;
    const double big[9] = {1, g2, 0, 0, 1, 0, 0, 0, 1};
    EXPECT_FALSE(InferAll(m, {Affine(m, big, c, Vec3d{0, 0, 0})}, s).empty()) << s;
  }
}

TEST(BreakInference, PositionNoiseOfATenthOfTheThresholdBreaksNothing) {
  const RestMesh m = Block(9, 7);
  const Vec3d c = Centre(m);
  auto noisy = [&](double s, double amplitude, int num_frames) {
    std::mt19937 rng(17);
    std::uniform_real_distribution<double> u(-amplitude * s * kH, amplitude * s * kH);
    std::vector<std::vector<float>> frames;
    for (int f = 0; f < num_frames; ++f) {
      const Rigid r = RigidAbout(c, Vec3d{-0.2, 0.4, 1}, 0.9 * f, Vec3d{0.5 * f, 0, 0});
      std::vector<float> x = Affine(m, r.R, Vec3d{0, 0, 0}, Vec3d{r.t[0], r.t[1], r.t[2]});
      for (float& v : x) v += float(u(rng));
      frames.push_back(std::move(x));
    }
    return frames;
  };
  for (double s : {0.01, 0.05, 0.2}) {
    EXPECT_TRUE(InferAll(m, noisy(s, 0.1, 60), s).empty()) << "S " << s;
    EXPECT_FALSE(InferAll(m, noisy(s, 1.0, 3), s).empty()) << "S " << s;  // noise of S spacings does
  }
}

/// A block cut between lattice planes at x = cut; `right` moves the right half.
struct CutBlock {
  RestMesh m;
  std::vector<uint8_t> right;   // per particle
  std::vector<uint8_t> across;  // per bond
  double longest_across = 0;    // the longest rest length of a bond across the cut
};

CutBlock Cut(int n) {
  CutBlock b{Block(n, 9), {}, {}, 0};
  const double cut = (n / 2 + 0.5) * kH;
  for (const Vec3d& p : b.m.X) b.right.push_back(p.x > cut);
  for (const Edge& e : b.m.bonds) {
    b.across.push_back(b.right[size_t(e[0])] != b.right[size_t(e[1])]);
    if (b.across.back()) b.longest_across = std::max(b.longest_across, Norm(b.m.X[size_t(e[0])] - b.m.X[size_t(e[1])]));
  }
  return b;
}

/// The right half shifted by t.
std::vector<float> Shifted(const CutBlock& b, const Vec3d& t) {
  std::vector<float> x;
  for (size_t i = 0; i < b.m.X.size(); ++i) {
    const Vec3d p = b.right[i] ? b.m.X[i] + t : b.m.X[i];
    x.insert(x.end(), {float(p.x), float(p.y), float(p.z)});
  }
  return x;
}

// Tension, compression and sliding (along y, and along y and z) of one half against the
// other by 1.2 S times the longest bond across the cut: every bond across breaks, no other
// does. The sliding leaves many bonds across within S by strain: only the residual finds
// those.
TEST(BreakInference, TensionCompressionAndSlidingAcrossACutBreakExactlyTheCut) {
  const CutBlock b = Cut(10);
  const int64_t num_across = std::count(b.across.begin(), b.across.end(), 1);
  ASSERT_GT(num_across, 100);
  for (double s : {0.02, 0.1}) {
    const double mv = 1.2 * s * b.longest_across;
    for (const Vec3d& t : {Vec3d{mv, 0, 0}, Vec3d{-mv, 0, 0}, Vec3d{0, mv, 0}, Vec3d{0, mv / std::sqrt(2.0), mv / std::sqrt(2.0)}}) {
      const std::vector<float> x = Shifted(b, t);
      std::vector<uint8_t> broken;
      const std::vector<int32_t> newly = InferAll(b.m, {x}, s, &broken);
      EXPECT_EQ(int64_t(newly.size()), num_across) << "S " << s << " t " << t.x << " " << t.y << " " << t.z;
      int64_t wrong = 0, within_strain = 0;
      for (size_t k = 0; k < broken.size(); ++k) {
        wrong += broken[k] != b.across[k];
        if (!b.across[k]) continue;
        const Edge& e = b.m.bonds[k];
        const Vec3d d{x[3 * e[1]] - double(x[3 * e[0]]), x[3 * e[1] + 1] - double(x[3 * e[0] + 1]),
                      x[3 * e[1] + 2] - double(x[3 * e[0] + 2])};
        within_strain += std::fabs(Norm(d) / Norm(b.m.X[size_t(e[1])] - b.m.X[size_t(e[0])]) - 1) <= s;
      }
      EXPECT_EQ(wrong, 0) << "S " << s << " t " << t.x << " " << t.y << " " << t.z;
      if (t.x == 0) {
        EXPECT_GT(within_strain, num_across / 4) << "sliding: bonds only the residual finds";
      }
    }
  }
}

TEST(BreakInference, BrokenBondsNeverHeal) {
  const CutBlock b = Cut(8);
  const double s = 0.05;
  std::vector<uint8_t> broken(size_t(b.m.num_bonds()), 0);
  std::vector<int32_t> newly;
  const std::vector<float> rest = Shifted(b, Vec3d{0, 0, 0}), apart = Shifted(b, Vec3d{0, 0.5, 0});
  ASSERT_TRUE(InferBreaks(b.m, rest.data(), rest.size(), s, broken, &newly).ok());
  EXPECT_TRUE(newly.empty());
  ASSERT_TRUE(InferBreaks(b.m, apart.data(), apart.size(), s, broken, &newly).ok());
  const std::vector<int32_t> first = newly;
  EXPECT_EQ(int64_t(first.size()), std::count(b.across.begin(), b.across.end(), 1));
  EXPECT_TRUE(std::is_sorted(first.begin(), first.end()));
  for (int f = 0; f < 3; ++f) {  // back at rest, apart again: nothing new, nothing healed
    newly.clear();
    ASSERT_TRUE(InferBreaks(b.m, (f % 2 ? apart : rest).data(), rest.size(), s, broken, &newly).ok());
    EXPECT_TRUE(newly.empty()) << f;
    for (int32_t k : first) EXPECT_EQ(broken[size_t(k)], 1);
  }
  EXPECT_EQ(std::count(broken.begin(), broken.end(), 1), int64_t(first.size()));
}

// Fragments drifting and spinning with noise: the same breaks, in the same order, frame by
// frame, for 1, 2, 3 and 8 threads.
TEST(BreakInference, SameResultForAnyThreadCount) {
  auto scene = FragmentedBlock(14, 9, 8, 21);
  ASSERT_TRUE(scene.ok()) << scene.status();
  const RestMesh& m = *scene->mesh;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.02 / 14, 0.02 / 14);
  std::vector<std::vector<float>> frames;
  for (int f = 0; f < scene->num_frames; ++f) {
    std::vector<float> x;
    std::vector<int32_t> unused;
    scene->frame(f, x, unused);
    for (float& v : x) v += float(u(rng));
    frames.push_back(std::move(x));
  }
  const int before = omp_get_max_threads();
  std::vector<std::vector<int32_t>> results;
  for (int threads : {1, 2, 3, 8}) {
    omp_set_num_threads(threads);
    std::vector<uint8_t> broken(size_t(m.num_bonds()), 0);
    std::vector<int32_t> all;
    for (const auto& x : frames) {
      std::vector<int32_t> newly = {-1};  // appended to, not replaced
      ASSERT_TRUE(InferBreaks(m, x.data(), x.size(), 0.1, broken, &newly).ok());
      ASSERT_EQ(newly.front(), -1);
      all.insert(all.end(), newly.begin(), newly.end());
    }
    results.push_back(all);
  }
  omp_set_num_threads(before);
  EXPECT_GT(results[0].size(), 100u);
  for (size_t k = 1; k < results.size(); ++k) EXPECT_EQ(results[k], results[0]) << k;
}

TEST(BreakInference, BadThresholdsAreRefusedNamingTheOption) {
  const RestMesh m = Block(2, 1);
  const std::vector<float> x = Affine(m, Mat3d::Identity().m, Vec3d{0, 0, 0}, Vec3d{0, 0, 0});
  std::vector<uint8_t> broken(size_t(m.num_bonds()), 0);
  std::vector<int32_t> newly;
  for (double s : {std::numeric_limits<double>::quiet_NaN(), 0.0, -1.0, 10.5, std::numeric_limits<double>::infinity()})
    EXPECT_EQ(InferBreaks(m, x.data(), x.size(), s, broken, &newly).code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_TRUE(InferBreaks(m, x.data(), x.size(), 10.0, broken, &newly).ok());
  for (double s : {std::numeric_limits<double>::quiet_NaN(), -1.0, -1e-9, 10.5}) {
    const Status st = CheckBreakThreshold(s, "--break-stretch");
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_THAT(std::string(st.message()), ::testing::HasSubstr("--break-stretch")) << s;
  }
  for (double s : {0.0, 0.05, 10.0}) EXPECT_TRUE(CheckBreakThreshold(s, "x").ok()) << s;
  std::vector<uint8_t> short_bits(2, 0);
  EXPECT_EQ(InferBreaks(m, x.data(), x.size(), 0.1, short_bits, &newly).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(InferBreaks(m, x.data(), x.size() - 1, 0.1, broken, &newly).code(), absl::StatusCode::kInvalidArgument);
}


// The driver (OpenMP, and the AVX-512 build where the CPU has it) gives the bonds that the
// portable per-particle body, called here one particle at a time, flags.
TEST(BreakInference, DriverEqualsThePortableBody) {
  auto scene = FragmentedBlock(12, 7, 5, 31);
  ASSERT_TRUE(scene.ok()) << scene.status();
  const RestMesh& m = *scene->mesh;
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-0.004, 0.004);
  std::vector<uint8_t> broken(size_t(m.num_bonds()), 0), flags(m.bond_adj.size());
  int64_t total = 0;
  for (int f = 0; f < scene->num_frames; ++f) {
    std::vector<float> x;
    std::vector<int32_t> unused, newly;
    scene->frame(f, x, unused);
    for (float& v : x) v += float(u(rng));
    const BreakBounds b = MakeBreakBounds(0.05);
    std::vector<int32_t> want;
    for (int32_t i = 0; i < m.num_particles(); ++i) {
      InferParticleBreaks(i, m.bond_adj_offsets.data(), m.bond_adj.data(), m.bond_adj_id.data(), broken.data(),
                          m.X.data(), x.data(), b, flags.data());
      for (int32_t k = m.bond_adj_offsets[size_t(i)]; k < m.bond_adj_offsets[size_t(i) + 1]; ++k)
        if (flags[size_t(k)] & kBreakFlag) want.push_back(m.bond_adj_id[size_t(k)]);
    }
    std::sort(want.begin(), want.end());
    want.erase(std::unique(want.begin(), want.end()), want.end());
    ASSERT_TRUE(InferBreaks(m, x.data(), x.size(), 0.05, broken, &newly).ok());
    EXPECT_EQ(newly, want) << "frame " << f;
    total += int64_t(newly.size());
  }
  EXPECT_GT(total, 100);
}

// The rigid-body fast path (BreakCertificate.h) only skips particles the full criterion would
// leave unflagged: frame by frame, with it and without it, the same bonds break, on fragments
// flying apart with spin, under noise swept from far below to above what it certifies, and
// under uniform deformations near the threshold. On rigid pieces it does skip: once the
// pieces have parted, nearly every particle is certified.
TEST(BreakInference, RigidCertificateNeverChangesTheResult) {
  auto scene = FragmentedBlock(14, 8, 10, 17);
  ASSERT_TRUE(scene.ok()) << scene.status();
  const RestMesh& m = *scene->mesh;
  const int64_t n = m.num_particles();
  std::vector<std::vector<float>> frames(size_t(scene->num_frames));
  for (int f = 0; f < scene->num_frames; ++f) {
    std::vector<int32_t> unused;
    scene->frame(f, frames[size_t(f)], unused);
  }
  double spacing = 0;  // the mean bond length
  for (const Edge& e : m.bonds) spacing += std::sqrt(Dot(m.X[size_t(e[1])] - m.X[size_t(e[0])], m.X[size_t(e[1])] - m.X[size_t(e[0])]));
  spacing /= double(m.num_bonds());
  int64_t compared = 0;
  for (double s : {0.02, 0.05, 0.2}) {
    for (double noise : {0.0, 1e-5, 1e-3, 0.01, 0.1, 0.4}) {  // in units of S x spacing
      std::mt19937 rng(uint32_t(1000 * s + 7));
      std::uniform_real_distribution<double> u(-1, 1);
      std::vector<uint8_t> fast_broken(size_t(m.num_bonds()), 0), full_broken = fast_broken;
      BreakInferenceScratch fast, full;
      full.certify = false;
      int64_t certified_late = 0;
      for (int f = 0; f < scene->num_frames; ++f) {
        std::vector<float> x = frames[size_t(f)];
        for (float& v : x) v += float(noise * s * spacing * u(rng));
        std::vector<int32_t> a, b;
        ASSERT_TRUE(InferBreaks(m, x.data(), x.size(), s, fast_broken, &a, &fast).ok());
        ASSERT_TRUE(InferBreaks(m, x.data(), x.size(), s, full_broken, &b, &full).ok());
        ASSERT_EQ(a, b) << "S " << s << " noise " << noise << " frame " << f;
        compared += int64_t(a.size());
        if (f >= 5) certified_late += fast.certificate.last_certified();
      }
      EXPECT_EQ(fast_broken, full_broken);
      // Rigid pieces with little noise: nearly every particle skips the full criterion.
      if (noise <= 1e-3) {
        EXPECT_GT(certified_late, int64_t(0.9 * double(n) * (scene->num_frames - 5))) << s;
      }
    }
  }
  EXPECT_GT(compared, 1000);
}

// A coordinate that is not finite is refused with the scratch warm (the certificate's pass
// over the positions finds it), naming the particle; nothing changes, and the next frame is
// served and certified as before.
TEST(BreakInference, NonFinitePositionsAreRefusedWithTheCertificateWarm) {
  auto scene = FragmentedBlock(10, 4, 6, 5);
  ASSERT_TRUE(scene.ok()) << scene.status();
  const RestMesh& m = *scene->mesh;
  std::vector<uint8_t> broken(size_t(m.num_bonds()), 0);
  BreakInferenceScratch scratch;
  std::vector<int32_t> newly;
  std::vector<float> x;
  std::vector<int32_t> unused;
  for (int f = 0; f < 4; ++f) {
    scene->frame(f, x, unused);
    ASSERT_TRUE(InferBreaks(m, x.data(), x.size(), 0.05, broken, &newly, &scratch).ok());
  }
  const std::vector<uint8_t> before = broken;
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    std::vector<float> y = x;
    y[3 * 77 + 1] = bad;
    const Status st = InferBreaks(m, y.data(), y.size(), 0.05, broken, &newly, &scratch);
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(st.message()), ::testing::HasSubstr("particle 77: coordinate y"));
    EXPECT_EQ(broken, before);
  }
  scene->frame(4, x, unused);
  ASSERT_TRUE(InferBreaks(m, x.data(), x.size(), 0.05, broken, &newly, &scratch).ok());
  EXPECT_GT(scratch.certificate.last_certified(), int64_t(0.9 * double(m.num_particles())));
}

TEST(BreakInference, RigidCertificateUnderUniformDeformation) {
  const RestMesh m = Block(10, 9);
  const Vec3d c = Centre(m);
  for (double s : {0.02, 0.1}) {
    for (double k : {0.01, 0.1, 0.5, 0.8, 0.95, 1.05, 1.5}) {  // |U - I| = k S, stretch and shear
      std::vector<uint8_t> fast_broken(size_t(m.num_bonds()), 0), full_broken = fast_broken;
      BreakInferenceScratch fast, full;
      full.certify = false;
      for (int f = 0; f < 6; ++f) {
        const Rigid r = RigidAbout(c, Vec3d{0.6, 0.0, 0.8}, 1.3 * f, Vec3d{0.5 * f, 0, 0});
        const double e = k * s * f / 5.0;
        const double U[9] = {1 + e, 0.5 * e, 0, 0.5 * e, 1, 0, 0, 0, 1 - 0.5 * e};
        double F[9];
        Mul(r.R, U, F);
        const std::vector<float> x = Affine(m, F, c, Vec3d{r.t[0], r.t[1], r.t[2]});
        std::vector<int32_t> a, b;
        ASSERT_TRUE(InferBreaks(m, x.data(), x.size(), s, fast_broken, &a, &fast).ok());
        ASSERT_TRUE(InferBreaks(m, x.data(), x.size(), s, full_broken, &b, &full).ok());
        ASSERT_EQ(a, b) << "S " << s << " k " << k << " frame " << f;
      }
    }
  }
}

// ResidualBound (the one-pass test that lets most particles skip the rotation) is never below
// the largest residual against the fit's rotation: deformed, turned and noisy neighbourhoods,
// and a cut through some of them.
TEST(BreakInference, ResidualBoundIsAnUpperBound) {
  const RestMesh m = Block(6, 13);
  std::mt19937 rng(29);
  std::uniform_real_distribution<double> u(-1, 1);
  int64_t checked = 0, tight = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const double e = 0.2 * (u(rng) + 1) * 0.5, noise = 0.05 * (u(rng) + 1) * 0.5;
    double U[9];
    for (int k = 0; k < 9; ++k) U[k] = (k % 4 == 0 ? 1.0 : 0.0) + e * u(rng);
    const Rigid r = RigidAbout(Vec3d{0, 0, 0}, Vec3d{u(rng), u(rng), u(rng)}, 3 * u(rng), Vec3d{0, 0, 0});
    double F[9];
    Mul(r.R, U, F);
    std::vector<float> x = Affine(m, F, Centre(m), Vec3d{0, 0, 0});
    const double cut = 3 * (u(rng) + 1);
    for (size_t i = 0; i < m.X.size(); ++i) {
      for (int k = 0; k < 3; ++k) x[3 * i + size_t(k)] += float(noise * u(rng));
      if (m.X[i].x > cut) x[3 * i + 1] += 0.3f;
    }
    for (int32_t i = 0; i < m.num_particles(); ++i) {
      FitSums f;
      for (int32_t k = m.bond_adj_offsets[size_t(i)]; k < m.bond_adj_offsets[size_t(i) + 1]; ++k) {
        Vec3d d, p;
        BondVectors(i, m.bond_adj[size_t(k)], m.X.data(), x.data(), d, p);
        f.Add(d, p, 1 / Dot(p, p), Dot(d, d));
      }
      double Fi[9];
      if (!AffineFit(f, Fi)) continue;
      const double bound = ResidualBound(f, Fi);
      if (bound > 1e100) continue;
      Mat3d R;
      FitRotation(f, R);
      double worst = 0;
      for (int32_t k = m.bond_adj_offsets[size_t(i)]; k < m.bond_adj_offsets[size_t(i) + 1]; ++k) {
        Vec3d d, p;
        BondVectors(i, m.bond_adj[size_t(k)], m.X.data(), x.data(), d, p);
        worst = std::max(worst, std::sqrt(SquaredResidual(R, d, p)));
      }
      EXPECT_LE(worst, bound + 1e-6) << "trial " << trial << " particle " << i;
      ++checked;
      tight += worst > 0.5 * bound;
    }
  }
  EXPECT_GT(checked, 5000);
  EXPECT_GT(tight, 100);  // the bound is not vacuous: within 2x of the residual for some
}

}  // namespace
}  // namespace shardmesh::testing
