// The OpenVDB peer on particle sets with known answers (issue 7).
#include "core/metrics/Closure.h"
#include "core/metrics/Metrics.h"
#include "core/skin/Skin.h"

#include <gtest/gtest.h>

#include <cmath>

namespace shardmesh {
namespace {

// Lattice points of spacing h inside a ball of radius R about c.
void Ball(std::vector<float>& x, double h, double R, double cx) {
  const int n = int(std::ceil(R / h));
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j)
      for (int k = -n; k <= n; ++k)
        if (h * h * (i * i + j * j + k * k) <= R * R) {
          x.push_back(float(cx + i * h));
          x.push_back(float(j * h));
          x.push_back(float(k * h));
        }
}

TEST(Skin, BallOfParticlesGivesAClosedOutwardSurface) {
  std::vector<float> x;
  Ball(x, 0.1, 0.5, 0);
  SkinOptions o;
  o.voxel = 0.05;
  o.radius = 0.1;
  auto s = SkinParticles(x.data(), x.size(), o);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->dropped_particles, 0);
  EXPECT_GT(s->num_triangles(), 100u);
  EXPECT_TRUE(CheckClosure(s->indices).closed());
  // Radius 0.5 ball of spheres of radius 0.1: the volume lies between the balls of 0.5 and 0.6.
  const double V = SignedVolume(s->positions, s->indices);
  EXPECT_GT(V, 4.0 / 3.0 * M_PI * 0.125);
  EXPECT_LT(V, 4.0 / 3.0 * M_PI * 0.216);
}

TEST(Skin, DefaultMinimumRadiusDropsEveryParticle) {
  std::vector<float> x;
  Ball(x, 0.1, 0.3, 0);
  SkinOptions o;
  o.voxel = 0.05;
  o.radius = 0.06;     // 1.2 voxels
  o.rmin_voxels = 1.5;  // OpenVDB's default
  auto s = SkinParticles(x.data(), x.size(), o);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->dropped_particles, int64_t(x.size() / 3));
  EXPECT_EQ(s->num_triangles(), 0u);
}

TEST(Skin, RegionsSeparateTwoBallsAndJoinTouchingOnes) {
  std::vector<float> x;
  Ball(x, 0.1, 0.3, 0);
  const size_t n0 = x.size() / 3;
  Ball(x, 0.1, 0.3, 1.0);
  SkinOptions o;
  o.voxel = 0.05;
  o.radius = 0.1;
  o.label_particles = true;
  auto s = SkinParticles(x.data(), x.size(), o);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->num_regions, 2);
  EXPECT_NE(s->particle_region.front(), s->particle_region.back());
  std::vector<int32_t> piece(x.size() / 3, 1);
  std::fill(piece.begin(), piece.begin() + n0, 0);
  EXPECT_EQ(CracksOpen({{0, 1}}, piece, s->particle_region).open, 1);
  // Centres 0.5 apart (outermost particles about 0.1 apart), spheres of radius 0.1: joined.
  for (size_t i = n0; i < x.size() / 3; ++i) x[3 * i] -= 0.5f;
  s = SkinParticles(x.data(), x.size(), o);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->num_regions, 1);
  EXPECT_EQ(CracksOpen({{0, 1}}, piece, s->particle_region).open, 0);
}

TEST(Skin, ProbesTellInsideFromOutside) {
  // Balls about x = 0 and x = 1 (outermost particles 0.2 from the centre on the axes, spheres
  // of 0.1, so surfaces about 0.3 out): the centres and x = 0.25 are inside; the middle of
  // the gap (0.2 from both surfaces) and a point far away are outside.
  std::vector<float> x;
  Ball(x, 0.1, 0.3, 0);
  Ball(x, 0.1, 0.3, 1.0);
  SkinOptions o;
  o.voxel = 0.05;
  o.radius = 0.1;
  o.probe_points = {0, 0, 0, 1, 0, 0, 0.25f, 0, 0, 0.5f, 0, 0, 5, 5, 5};
  auto s = SkinParticles(x.data(), x.size(), o);
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_EQ(s->probe_inside.size(), 5u);
  EXPECT_EQ(s->probe_inside, (std::vector<uint8_t>{1, 1, 1, 0, 0}));
  o.probe_points = {0, 0};
  EXPECT_FALSE(SkinParticles(x.data(), x.size(), o).ok());
  o.probe_points = {0, 0, NAN};
  auto bad = SkinParticles(x.data(), x.size(), o);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("probe 0"), std::string::npos);
}

TEST(Skin, RejectsBadInput) {
  std::vector<float> x = {0, 0, 0, NAN, 0, 0};
  SkinOptions o;
  o.voxel = 0.1;
  o.radius = 0.1;
  auto s = SkinParticles(x.data(), x.size(), o);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("particle 1"), std::string::npos);
  o.voxel = 0;
  EXPECT_FALSE(SkinParticles(x.data(), 3, o).ok());
}

}  // namespace
}  // namespace shardmesh
