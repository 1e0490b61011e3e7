// Metrics on meshes with known answers (issue 7).
#include "core/metrics/Metrics.h"

#include <gtest/gtest.h>

namespace shardmesh {
namespace {

// Unit cube [0,1]^3, 8 vertices, 12 triangles counter-clockwise from outside.
std::vector<float> CubeV(float s = 1, float dx = 0) {
  std::vector<float> v;
  for (int i = 0; i < 8; ++i) {
    v.push_back(s * float(i & 1) + dx);
    v.push_back(s * float((i >> 1) & 1));
    v.push_back(s * float((i >> 2) & 1));
  }
  return v;
}
const std::vector<uint32_t> kCubeF = {0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4,
                                      2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5};

std::vector<uint32_t> Shifted(const std::vector<uint32_t>& f, uint32_t by) {
  auto g = f;
  for (auto& i : g) i += by;
  return g;
}

TEST(Metrics, UnitCubeVolumeIsOne) {
  EXPECT_DOUBLE_EQ(SignedVolume(CubeV(), kCubeF), 1.0);
  auto f = kCubeF;
  for (size_t t = 0; t < f.size(); t += 3) std::swap(f[t + 1], f[t + 2]);
  EXPECT_DOUBLE_EQ(SignedVolume(CubeV(), f), -1.0);
}

TEST(Metrics, PieceVolumesOfTwoCubes) {
  // Two cubes (vertex ids 0-7 and 8-15); the second is scaled by 2 in world space.
  auto rest = CubeV();
  auto r2 = CubeV(1, 3);
  rest.insert(rest.end(), r2.begin(), r2.end());
  auto pos = CubeV();
  auto p2 = CubeV(2, 3);
  pos.insert(pos.end(), p2.begin(), p2.end());
  auto f = kCubeF;
  auto f2 = Shifted(kCubeF, 8);
  f.insert(f.end(), f2.begin(), f2.end());
  auto r = PieceVolumes(pos, rest, f);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->num_pieces(), 2);
  EXPECT_DOUBLE_EQ(r->volume[0], 1.0);
  EXPECT_DOUBLE_EQ(r->volume[1], 8.0);
  EXPECT_DOUBLE_EQ(r->rest_volume[1], 1.0);
  EXPECT_DOUBLE_EQ(r->min_ratio, 1.0);
  EXPECT_DOUBLE_EQ(r->max_ratio, 8.0);
  EXPECT_EQ(r->triangle_piece[0], 0);
  EXPECT_EQ(r->triangle_piece[12], 1);
}

TEST(Metrics, PieceVolumesRejectOutOfRangeIds) {
  auto f = kCubeF;
  f[4] = 8;
  auto r = PieceVolumes(CubeV(), CubeV(), f);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("triangle 1 vertex 1"), std::string::npos) << r.status();
}

TEST(Metrics, TwoCrossingTrianglesAreOneIntersection) {
  // Triangle A in z = 0, triangle B in x = 0.25 piercing it.
  const std::vector<float> v = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0.25f, 0.2f, -1, 0.25f, 0.2f, 1, 0.25f, -1, 0};
  auto r = SelfIntersections(v, {0, 1, 2, 3, 4, 5});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->pairs, 1);
  EXPECT_EQ(r->first_pair[0], 0);
  EXPECT_EQ(r->first_pair[1], 1);
  // Moved away: none.
  auto w = v;
  for (int i = 9; i < 18; i += 3) w[i] = 5;
  EXPECT_EQ(SelfIntersections(w, {0, 1, 2, 3, 4, 5})->pairs, 0);
}

TEST(Metrics, PairsSharingAVertexIdAreNotCounted) {
  EXPECT_EQ(SelfIntersections(CubeV(), kCubeF)->pairs, 0);
  // Overlapping coplanar triangles sharing vertex 0: excluded; the same geometry with a
  // duplicate of vertex 0 under another id: counted.
  // Vertices 4 and 5 repeat 0 and 1 under other ids (a crack's two sides before they part).
  const std::vector<float> v = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 0, 0, 1, 0, 0};
  EXPECT_EQ(SelfIntersections(v, {0, 1, 2, 0, 3, 2})->pairs, 0);
  EXPECT_EQ(SelfIntersections(v, {0, 1, 2, 4, 5, 3})->pairs, 1);
}

TEST(Metrics, DegenerateTrianglesAreSkippedAndCounted) {
  const std::vector<float> v = {0, 0, 0, 1, 0, 0, 2, 0, 0};
  auto r = SelfIntersections(v, {0, 1, 2});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->degenerate, 1);
  EXPECT_EQ(r->pairs, 0);
}

TEST(Metrics, KnownRigidError) {
  // Every vertex of the cube off by (0.3, 0.4, 0) = 0.5, except vertex 5 off by 1.0 (along z).
  auto pos = CubeV();
  std::vector<double> truth(pos.begin(), pos.end());
  for (int v = 0; v < 8; ++v) truth[3 * v] -= 0.3, truth[3 * v + 1] -= 0.4;
  truth[15] = pos[15], truth[16] = pos[16], truth[17] = pos[17] - 1.0;
  auto e = VertexError(pos, truth, {}, 0.5);
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->count, 8);
  EXPECT_NEAR(e->max, 2.0, 1e-6);
  EXPECT_EQ(e->worst_vertex, 5);
  EXPECT_NEAR(e->rms, std::sqrt((7 * 1.0 + 4.0) / 8), 1e-6);
  // Vertex 5 without a truth: every error is exactly 1 unit.
  std::vector<uint8_t> has(8, 1);
  has[5] = 0;
  e = VertexError(pos, truth, has, 0.5);
  EXPECT_EQ(e->count, 7);
  EXPECT_NEAR(e->rms, 1.0, 1e-6);
  EXPECT_FALSE(VertexError(pos, truth, {}, 0).ok());
}

TEST(Metrics, JumpsCompareCommonVertexIds) {
  const std::vector<float> a = {0, 0, 0, 1, 0, 0};
  const std::vector<float> b = {0, 0.5f, 0, 1, 0, 0, 9, 9, 9};  // vertex 2 is new: ignored
  const std::vector<float> pa = {0, 0, 0}, pb = {0.25f, 0, 0};
  const JumpReport j = Jumps(a, b, pa, pb);
  EXPECT_DOUBLE_EQ(j.max_vertex_jump, 0.5);
  EXPECT_EQ(j.worst_vertex, 0);
  EXPECT_DOUBLE_EQ(j.max_particle_jump, 0.25);
  EXPECT_DOUBLE_EQ(j.ratio(), 2.0);
}

TEST(Metrics, FlippedNormalsAgainstFaceNormals) {
  const auto v = CubeV();
  std::vector<float> n(v.size());
  for (size_t i = 0; i < v.size(); ++i) n[i] = v[i] - 0.5f;  // outward
  EXPECT_EQ(*FlippedNormals(v, n, kCubeF), 0);
  for (int k = 0; k < 3; ++k) n[3 * 6 + k] = -n[3 * 6 + k];
  EXPECT_EQ(*FlippedNormals(v, n, kCubeF), 1);
}

TEST(Metrics, EdgeStretchOfAScaledCube) {
  EXPECT_DOUBLE_EQ(*MaxEdgeStretch(CubeV(1.5f), CubeV(), kCubeF), 0.5);
  EXPECT_DOUBLE_EQ(*MaxEdgeStretch(CubeV(1, 7), CubeV(), kCubeF), 0.0);
}

TEST(Metrics, DistanceToAKnownSurface) {
  auto f = DistanceField::Build(CubeV(), kCubeF);
  ASSERT_TRUE(f.ok()) << f.status();
  const DistanceStats d = f->Query({0.5f, 0.5f, 1.5f, 0.5f, 0.5f, 0.75f, 3, 0.5f, 0.5f}, 0.5);
  EXPECT_EQ(d.count, 3);
  EXPECT_NEAR(d.max, 4.0, 1e-6);
  EXPECT_NEAR(d.mean, (1.0 + 0.5 + 4.0) / 3, 1e-6);
  EXPECT_EQ(SurfaceSamples(CubeV(), kCubeF).size(), size_t(3 * (8 + 12)));
  // A vertex no triangle uses is not sampled (it is no part of the surface).
  std::vector<float> far = CubeV();
  far.insert(far.end(), {100.f, 100.f, 100.f});
  EXPECT_EQ(SurfaceSamples(far, kCubeF).size(), size_t(3 * (8 + 12)));
}

TEST(Metrics, CracksOpenOnlyWhereNoRegionHoldsBothPieces) {
  // Pieces 0, 1, 2; cracks 0|1 and 1|2; the surface's region 0 holds pieces 0 and 1.
  const std::vector<int32_t> piece = {0, 0, 1, 1, 2, 2};
  const std::vector<int32_t> region = {0, 0, 0, 1, 2, -1};
  const CrackReport r = CracksOpen({{0, 1}, {1, 2}}, piece, region);
  EXPECT_EQ(r.cracks, 2);
  EXPECT_EQ(r.open, 1);
  EXPECT_EQ(r.first_closed[0], 0);
  EXPECT_EQ(r.first_closed[1], 1);
  EXPECT_EQ(CracksOpen({{0, 1}, {1, 2}}, piece, {0, 0, 1, 1, 2, 2}).open, 2);
}

TEST(Metrics, VertexComponentsByIds) {
  int32_t n = 0;
  auto f = kCubeF;
  auto f2 = Shifted(kCubeF, 9);  // vertex 8 is in no triangle
  f.insert(f.end(), f2.begin(), f2.end());
  const auto c = VertexComponents(17, f, &n);
  EXPECT_EQ(n, 2);
  EXPECT_EQ(c[0], 0);
  EXPECT_EQ(c[8], -1);
  EXPECT_EQ(c[16], 1);
}

}  // namespace
}  // namespace shardmesh
