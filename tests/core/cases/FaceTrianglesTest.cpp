// Face topologies F0-F3 (spec section 3): counts, and agreement of the two tets of a shared face.
#include "core/cases/CaseTable.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <vector>

namespace shardmesh {
namespace {

// A face point as a global identity: (kind, lower gid, higher gid, owner gid).
using GlobalId = std::array<int64_t, 4>;
using GlobalTri = std::array<GlobalId, 3>;

GlobalId Global(FacePoint p, const int64_t gid[3]) {
  switch (p.kind) {
    case PointKind::Vertex: return {0, gid[p.index], gid[p.index], gid[p.owner]};
    case PointKind::EdgeCut: {
      const int64_t a = gid[p.index], b = gid[(p.index + 1) % 3];
      return {1, std::min(a, b), std::max(a, b), gid[p.owner]};
    }
    default: return {2, 0, 0, gid[p.owner]};
  }
}

/// Rotated so that the smallest identity comes first (same cyclic order).
GlobalTri Canonical(GlobalTri t) {
  const int r = int(std::min_element(t.begin(), t.end()) - t.begin());
  return {t[r], t[(r + 1) % 3], t[(r + 2) % 3]};
}

std::vector<GlobalTri> GlobalTris(int broken, const int64_t gid[3], F3Set set, bool reverse) {
  FaceTri ft[kMaxFaceTris];
  const int n = FaceTriangles(broken, gid, set, ft);
  std::vector<GlobalTri> out;
  for (int t = 0; t < n; ++t) {
    GlobalTri g = {Global(ft[t].v[0], gid), Global(ft[t].v[1], gid), Global(ft[t].v[2], gid)};
    if (reverse) std::swap(g[1], g[2]);
    out.push_back(Canonical(g));
  }
  std::sort(out.begin(), out.end());
  return out;
}

int Bits(int m) { return (m & 1) + (m >> 1 & 1) + (m >> 2 & 1); }

TEST(FaceTriangles, CountsPerTopology) {
  const int64_t gid[3] = {4, 8, 6};
  for (int broken = 0; broken < 8; ++broken) {
    const int want1[4] = {1, 2, 3, 6}, want2[4] = {1, 2, 3, 3};
    EXPECT_EQ(FaceTriangles(broken, gid, F3Set::Six, nullptr), want1[Bits(broken)]) << broken;
    EXPECT_EQ(FaceTriangles(broken, gid, F3Set::Three, nullptr), want2[Bits(broken)]) << broken;
  }
  EXPECT_EQ(FaceTriangles(8, gid, F3Set::Six, nullptr), -1);
  EXPECT_EQ(FaceTriangles(-1, gid, F3Set::Six, nullptr), -1);
}

TEST(FaceTriangles, BothTetsOfASharedFaceAgreeWithOppositeWinding) {
  // One tet sees the face as (c0, c1, c2), the other as (c0, c2, c1): its face-edges are
  // (c0 c2) = our edge 2, (c2 c1) = our edge 1, (c1 c0) = our edge 0. Every rotation of the
  // corner order and every order of the global ids (so both F2 diagonals) is tried.
  std::array<int64_t, 3> ids = {3, 17, 40};
  do {
    for (int rot = 0; rot < 3; ++rot) {
      const int64_t g[3] = {ids[rot], ids[(rot + 1) % 3], ids[(rot + 2) % 3]};
      const int64_t h[3] = {g[0], g[2], g[1]};
      for (int broken = 0; broken < 8; ++broken) {
        const int other = ((broken >> 2) & 1) | (((broken >> 1) & 1) << 1) | ((broken & 1) << 2);
        for (F3Set set : {F3Set::Six, F3Set::Three}) {
          EXPECT_EQ(GlobalTris(broken, g, set, false), GlobalTris(other, h, set, true))
              << "broken " << broken << " ids " << g[0] << " " << g[1] << " " << g[2];
          // And the same face from a rotated start gives the same triangles.
          const int64_t r[3] = {g[1], g[2], g[0]};
          const int rotated = ((broken >> 1) & 3) | ((broken & 1) << 2);
          EXPECT_EQ(GlobalTris(broken, g, set, false), GlobalTris(rotated, r, set, false));
        }
      }
    }
  } while (std::next_permutation(ids.begin(), ids.end()));
}

TEST(FaceTriangles, SecondDiagonalOfF2FollowsTheLowerGlobalId) {
  // Face-edges 0 (c0 c1) and 1 (c1 c2) broken: corner c1 is cut off; the quad
  // c0, C(01)@c0, C(12)@c2, c2 is split along the diagonal touching the lower of c0, c2.
  for (const bool c0_lower : {true, false}) {
    const int64_t gid[3] = {c0_lower ? 1 : 9, 5, c0_lower ? 9 : 1};
    FaceTri ft[kMaxFaceTris];
    ASSERT_EQ(FaceTriangles(0b011, gid, F3Set::Six, ft), 3);
    int touching_c0 = 0, touching_c2 = 0;
    for (int t = 1; t < 3; ++t)
      for (const FacePoint& p : ft[t].v) {
        touching_c0 += p.kind == PointKind::Vertex && p.index == 0;
        touching_c2 += p.kind == PointKind::Vertex && p.index == 2;
      }
    // The corner of the diagonal is in both quad triangles, the other corner in one.
    EXPECT_EQ(touching_c0, c0_lower ? 2 : 1);
    EXPECT_EQ(touching_c2, c0_lower ? 1 : 2);
  }
}

TEST(FaceTriangles, FacePointToLocalUsesTheFacesCornersAndEdges) {
  for (int f = 0; f < 4; ++f)
    for (int i = 0; i < 3; ++i) {
      const LocalPoint v = FacePointToLocal(f, {PointKind::Vertex, uint8_t(i), uint8_t(i)});
      EXPECT_EQ(v, (LocalPoint{PointKind::Vertex, uint8_t(kFaceCorners[f][i]), uint8_t(kFaceCorners[f][i])}));
      const LocalPoint e = FacePointToLocal(f, {PointKind::EdgeCut, uint8_t(i), uint8_t((i + 1) % 3)});
      EXPECT_EQ(e.kind, PointKind::EdgeCut);
      EXPECT_EQ(e.index, FaceEdgeToTetEdge(f, i));
      EXPECT_EQ(e.owner, kFaceCorners[f][(i + 1) % 3]);
      const LocalPoint c = FacePointToLocal(f, {PointKind::FaceCut, 0, uint8_t(i)});
      EXPECT_EQ(c, (LocalPoint{PointKind::FaceCut, uint8_t(f), uint8_t(kFaceCorners[f][i])}));
    }
}

}  // namespace
}  // namespace shardmesh
