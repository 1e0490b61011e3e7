// The properties of spec section 5 that are about the table (1-4, 7), on all 64 patterns and
// both F3 sets. Global closure on meshes (5) and rigid separation (6) are the extractor's tests.
#include "core/cases/CaseTable.h"

#include "core/cases/TableImpl.h"
#include "CaseTestUtil.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

namespace shardmesh {
namespace {

using test::AllGidOrders;
using test::ClassifyPattern;
using test::ClosureDefect;
using test::Everything;
using test::Id;
using test::Interior;
using test::PiecesOf;
using test::RestPoint;
using test::TetEdge;

constexpr F3Set kSets[2] = {F3Set::Six, F3Set::Three};
const char* SetName(F3Set s) { return s == F3Set::Six ? "set 1" : "set 2"; }

// Interior triangle counts per case, set 1 and set 2 (docs/cases.md).
constexpr int kInteriorCount[2][kNumCases] = {{0, 2, 2, 8, 6, 2, 10, 8, 4, 10, 24},
                                              {0, 2, 2, 8, 3, 2, 10, 5, 4, 4, 4}};
// Edges on vertex identities carrying four triangles (the rest carry two): a hinge's front on
// a tet edge (two face triangles + both copies of the hinge). 2b: the four fins reach 4 half-edges.
constexpr int kHingeFrontEdges[kNumCases] = {0, 1, 0, 4, 0, 0, 1, 1, 0, 0, 0};

std::array<Vec3d, 4> RegularTet() {
  return {Vec3d{1, 1, 1}, Vec3d{-1, 1, -1}, Vec3d{1, -1, -1}, Vec3d{-1, -1, 1}};
}

std::array<Vec3d, 4> RandomTet(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  for (;;) {
    std::array<Vec3d, 4> X;
    for (auto& x : X) x = {u(rng) + 3.0, u(rng) - 2.0, u(rng) + 0.5};
    const double det = Det(X[0], X[1], X[2], X[3]);
    if (std::abs(det) < 0.05) continue;  // well shaped enough for the area bound
    if (det < 0) std::swap(X[2], X[3]);
    return X;
  }
}

double TetVolume(const std::array<Vec3d, 4>& X) { return Det(X[0], X[1], X[2], X[3]) / 6.0; }

/// Enclosed volume of a closed triangle set (divergence theorem), about the tet's centroid.
double Enclosed(const std::vector<LocalTri>& tris, const std::array<Vec3d, 4>& X) {
  const Vec3d o = 0.25 * (X[0] + X[1] + X[2] + X[3]);
  double v = 0;
  for (const LocalTri& t : tris) {
    const Vec3d a = RestPoint(t.v[0], X) - o, b = RestPoint(t.v[1], X) - o,
                c = RestPoint(t.v[2], X) - o;
    v += Dot(a, Cross(b, c)) / 6.0;
  }
  return v;
}

bool SameTri(const LocalTri& a, const LocalTri& b) {  // same cyclic order of identities
  for (int r = 0; r < 3; ++r)
    if (a.v[0] == b.v[r] && a.v[1] == b.v[(r + 1) % 3] && a.v[2] == b.v[(r + 2) % 3]) return true;
  return false;
}

LocalPoint Map(LocalPoint p, const uint8_t perm[4]) {
  if (p.kind == PointKind::Vertex || p.kind == PointKind::FaceCut) p.index = perm[p.index];
  if (p.kind == PointKind::EdgeCut)
    p.index = uint8_t(TetEdge(perm[kTetEdgeVerts[p.index][0]], perm[kTetEdgeVerts[p.index][1]]));
  p.owner = perm[p.owner];
  return p;
}

double Bary(const std::array<int, 3>& id, int v) {
  double b[4];
  LocalPointBary({PointKind(id[0]), uint8_t(id[1]), uint8_t(id[2])}, b);
  return b[v];
}

/// Both points on one tet edge (where a hinge's front runs: P2-P3 in case 1, C01@0-P0 in 2b).
bool OnTetEdge(const std::array<int, 3>& u, const std::array<int, 3>& w) {
  for (int k = 0; k < 6; ++k) {
    const int a = kTetEdgeVerts[k][0], b = kTetEdgeVerts[k][1];
    if (Bary(u, a) + Bary(u, b) == 1.0 && Bary(w, a) + Bary(w, b) == 1.0) return true;
  }
  return false;
}

// --- (1) complete and canonical ---------------------------------------------------------------

TEST(CaseTable, EveryPatternHasItsGraphsCaseAndTheClassSizesOfTheSpec) {
  int size[kNumCases] = {};
  for (int m = 0; m < 64; ++m) {
    const PatternInfo& info = GetPatternInfo(m);
    EXPECT_EQ(info.pattern, m);
    EXPECT_EQ(CaseName(info.case_id), ClassifyPattern(m)) << "pattern " << m;
    ++size[int(info.case_id)];
  }
  const int expected[kNumCases] = {1, 6, 12, 3, 4, 4, 12, 12, 3, 6, 1};
  for (int c = 0; c < kNumCases; ++c) EXPECT_EQ(size[c], expected[c]) << CaseName(CaseId(c));
}

TEST(CaseTable, CaseNamesAndCanonicalPatterns) {
  const char* names[kNumCases] = {"0", "1", "2a", "2b", "3a", "3b", "3c", "4a", "4b", "5", "6"};
  const int canonical[kNumCases] = {0, 0b1, 0b1001, 0b100001, 0b1011, 0b111, 0b101001, 0b1111,
                                    0b11110, 0b111110, 0b111111};
  for (int c = 0; c < kNumCases; ++c) {
    EXPECT_STREQ(CaseName(CaseId(c)), names[c]);
    EXPECT_EQ(CanonicalPattern(CaseId(c)), canonical[c]) << names[c];
    const PatternInfo& info = GetPatternInfo(canonical[c]);
    EXPECT_EQ(int(info.case_id), c);
    for (int v = 0; v < 4; ++v) EXPECT_EQ(info.perm[v], v) << names[c];
    EXPECT_FALSE(info.odd);
  }
}

TEST(CaseTable, PermutationMapsTheCanonicalPatternAndItsTriangles) {
  for (int m = 0; m < 64; ++m) {
    const PatternInfo& info = GetPatternInfo(m);
    const int canon = CanonicalPattern(info.case_id);
    // perm is a permutation; odd is its parity; it maps the canonical pattern onto m.
    std::set<int> image(info.perm, info.perm + 4);
    ASSERT_EQ(image, (std::set<int>{0, 1, 2, 3})) << "pattern " << m;
    int inversions = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) inversions += info.perm[i] > info.perm[j];
    EXPECT_EQ(info.odd, inversions % 2 == 1) << "pattern " << m;
    int mapped = 0;
    for (int k = 0; k < 6; ++k)
      if (canon >> k & 1) mapped |= 1 << TetEdge(info.perm[kTetEdgeVerts[k][0]], info.perm[kTetEdgeVerts[k][1]]);
    EXPECT_EQ(mapped, m);
    for (F3Set set : kSets) {
      const auto mine = Interior(m, set);
      const auto base = Interior(canon, set);
      ASSERT_EQ(int(mine.size()), kInteriorCount[set == F3Set::Six ? 0 : 1][int(info.case_id)])
          << "pattern " << m << " " << SetName(set);
      ASSERT_EQ(mine.size(), base.size());
      std::vector<bool> used(mine.size(), false);
      for (const LocalTri& t : base) {
        LocalTri want{{Map(t.v[0], info.perm), Map(t.v[1], info.perm), Map(t.v[2], info.perm)}, -1};
        if (info.odd) std::swap(want.v[1], want.v[2]);
        bool found = false;
        for (size_t i = 0; i < mine.size() && !found; ++i)
          if (!used[i] && SameTri(mine[i], want)) used[i] = found = true;
        EXPECT_TRUE(found) << "pattern " << m << " " << SetName(set);
      }
    }
  }
}

TEST(CaseTable, PointsAreWellFormed) {
  for (int m = 0; m < 64; ++m) {
    const CaseId c = GetPatternInfo(m).case_id;
    for (F3Set set : kSets) {
      for (const LocalTri& t : Interior(m, set)) {
        EXPECT_EQ(t.face, -1);
        for (const LocalPoint& p : t.v) {
          SCOPED_TRACE("pattern " + std::to_string(m) + " " + SetName(set));
          ASSERT_LT(p.owner, 4);
          switch (p.kind) {
            case PointKind::Vertex: EXPECT_EQ(p.owner, p.index); break;
            case PointKind::EdgeCut:  // only cut-points of broken edges, owned by an end
              ASSERT_LT(p.index, 6);
              EXPECT_TRUE(m >> p.index & 1);
              EXPECT_TRUE(p.owner == kTetEdgeVerts[p.index][0] || p.owner == kTetEdgeVerts[p.index][1]);
              break;
            case PointKind::FaceCut: {  // only on F3 faces of set 1, owned by a corner
              ASSERT_LT(p.index, 4);
              EXPECT_EQ(set, F3Set::Six);
              EXPECT_NE(p.owner, p.index);
              const int* fc = kFaceCorners[p.index];
              for (int i = 0; i < 3; ++i) EXPECT_TRUE(m >> TetEdge(fc[i], fc[(i + 1) % 3]) & 1);
              break;
            }
            case PointKind::TetInterior:  // only the centroid: case 6 set 1, case 3c
              EXPECT_EQ(p.index, 0);
              EXPECT_TRUE((c == CaseId::C6 && set == F3Set::Six) || c == CaseId::C3c);
              break;
          }
        }
      }
    }
  }
}

// --- (2) closed -------------------------------------------------------------------------------

TEST(CaseTable, FacesAndInteriorAreClosedForEveryGlobalIdOrder) {
  for (const auto& gid : AllGidOrders()) {
    for (int m = 0; m < 64; ++m) {
      for (F3Set set : kSets) {
        const auto all = Everything(m, set, gid.data());
        EXPECT_EQ(ClosureDefect(all), "") << "pattern " << m << " " << SetName(set) << " gids "
                                          << gid[0] << " " << gid[1] << " " << gid[2] << " " << gid[3];
        // Each undirected identity edge carries 2 triangles, or 4 on a hinge front.
        std::map<std::pair<std::array<int, 3>, std::array<int, 3>>, int> undirected;
        for (const auto& [e, n] : test::DirectedEdges(all))
          undirected[{std::min(e.first, e.second), std::max(e.first, e.second)}] += n;
        int fronts = 0;
        for (const auto& [e, n] : undirected) {
          EXPECT_TRUE(n == 2 || (n == 4 && OnTetEdge(e.first, e.second)))
              << "pattern " << m << " " << SetName(set) << ": an edge with " << n << " triangles";
          fronts += n == 4;
        }
        EXPECT_EQ(fronts, kHingeFrontEdges[int(GetPatternInfo(m).case_id)]) << "pattern " << m;
      }
    }
  }
}

TEST(CaseTable, AllTrianglesIsFacesThenInteriorWithAscendingIds) {
  const int64_t gid[4] = {0, 1, 2, 3};
  for (int m = 0; m < 64; ++m) {
    for (F3Set set : kSets) {
      LocalTri buf[48];
      const int n = AllTriangles(m, set, buf);
      const auto want = Everything(m, set, gid);
      ASSERT_EQ(n, int(want.size())) << "pattern " << m;
      EXPECT_EQ(AllTriangles(m, set, nullptr), n);
      for (int t = 0; t < n; ++t) {
        EXPECT_EQ(buf[t].face, want[t].face) << "pattern " << m << " triangle " << t;
        EXPECT_TRUE(SameTri(buf[t], want[t])) << "pattern " << m << " triangle " << t;
      }
    }
  }
}

// A crack surface meets the tet's boundary only along the face triangles' edges (crack lines,
// hinge fronts): an interior edge lying in a face plane but in no face triangle would fold the
// sheet onto that face. (The design's first 3c fan from C12 did, on C12-P3 and C12-P0.)
TEST(CaseTable, InteriorEdgesInAFaceAreEdgesOfThatFacesTriangles) {
  for (const auto& gid : AllGidOrders()) {
    for (int m = 0; m < 64; ++m) {
      for (F3Set set : kSets) {
        std::set<std::pair<std::array<int, 3>, std::array<int, 3>>> face_edges;
        for (int f = 0; f < 4; ++f)
          for (const LocalTri& t : test::FaceTris(m, f, gid.data(), set))
            for (int i = 0; i < 3; ++i) {
              const auto a = Id(t.v[i]), b = Id(t.v[(i + 1) % 3]);
              face_edges.insert({std::min(a, b), std::max(a, b)});
            }
        for (const LocalTri& t : Interior(m, set)) {
          for (int i = 0; i < 3; ++i) {
            const auto a = Id(t.v[i]), b = Id(t.v[(i + 1) % 3]);
            for (int f = 0; f < 4; ++f) {
              if (Bary(a, f) != 0.0 || Bary(b, f) != 0.0) continue;  // not both in face f
              EXPECT_TRUE(face_edges.count({std::min(a, b), std::max(a, b)}))
                  << "pattern " << m << " " << SetName(set) << ": interior edge in face " << f;
            }
          }
        }
      }
    }
  }
}

// --- (3) pieces ------------------------------------------------------------------------------

TEST(CaseTable, OwnersLieInOnePieceAndEachPieceIsClosed) {
  const int64_t gid[4] = {5, 3, 9, 1};
  for (int m = 0; m < 64; ++m) {
    int count = 0;
    const auto piece = PiecesOf(m, &count);
    const PatternInfo& info = GetPatternInfo(m);
    EXPECT_EQ(info.num_pieces, count) << "pattern " << m;
    for (int v = 0; v < 4; ++v) EXPECT_EQ(info.piece_of[v], piece[v]) << "pattern " << m;
    for (F3Set set : kSets) {
      std::vector<std::vector<LocalTri>> by_piece(count);
      for (const LocalTri& t : Everything(m, set, gid)) {
        const int p = piece[t.v[0].owner];
        EXPECT_EQ(piece[t.v[1].owner], p) << "pattern " << m << " " << SetName(set);
        EXPECT_EQ(piece[t.v[2].owner], p) << "pattern " << m << " " << SetName(set);
        by_piece[p].push_back(t);
      }
      for (int p = 0; p < count; ++p)
        EXPECT_EQ(ClosureDefect(by_piece[p]), "") << "pattern " << m << " " << SetName(set) << " piece " << p;
    }
  }
}

// --- (4) volume --------------------------------------------------------------------------------

void CheckVolumes(const std::array<Vec3d, 4>& X, const char* what) {
  const double V = TetVolume(X);
  ASSERT_GT(V, 0);
  const int64_t gid[4] = {2, 0, 3, 1};
  for (int m = 0; m < 64; ++m) {
    int count = 0;
    const auto piece = PiecesOf(m, &count);
    for (F3Set set : kSets) {
      std::vector<std::vector<LocalTri>> by_piece(count);
      for (const LocalTri& t : Everything(m, set, gid)) by_piece[piece[t.v[0].owner]].push_back(t);
      double sum = 0;
      for (int p = 0; p < count; ++p) {
        const double v = Enclosed(by_piece[p], X);
        EXPECT_GT(v, 1e-3 * V) << what << " pattern " << m << " " << SetName(set) << " piece " << p;
        sum += v;
      }
      if (set == F3Set::Six) {
        EXPECT_NEAR(sum, V, 1e-12 * V) << what << " pattern " << m;
      } else {
        EXPECT_LE(sum, V * (1 + 1e-12)) << what << " pattern " << m;
      }
    }
  }
}

TEST(CaseTable, PiecesEnclosePositiveVolumeSummingToTheTetsOnARegularTet) {
  CheckVolumes(RegularTet(), "regular");
}

TEST(CaseTable, PiecesEnclosePositiveVolumeSummingToTheTetsOnRandomTets) {
  for (uint32_t seed = 1; seed <= 5; ++seed) CheckVolumes(RandomTet(seed), "random");
}

// Volumes that follow from the geometry alone (fractions of the tet's volume, affine-invariant),
// for the canonical patterns, piece by piece in piece order.
TEST(CaseTable, PieceVolumesOfCanonicalCasesAreTheGeometricFractions) {
  struct Want {
    CaseId c;
    F3Set set;
    std::vector<double> fraction;
  };
  const std::vector<Want> wants = {
      {CaseId::C3b, F3Set::Six, {1.0 / 8, 7.0 / 8}},          // corner tet of the midpoints
      {CaseId::C3a, F3Set::Three, {3.0 / 4}},                 // minus the medial tet C01 C02 C12 P3
      {CaseId::C4a, F3Set::Six, {1.0 / 6, 5.0 / 6}},          // pyramid C03 over (P0 C01 F C02)
      {CaseId::C4a, F3Set::Three, {1.0 / 8, 3.0 / 4}},        // void tet C01 C02 C12 C03 = 1/8
      {CaseId::C4b, F3Set::Six, {1.0 / 2, 1.0 / 2}},          // the mid-plane halves
      {CaseId::C5, F3Set::Six, {11.0 / 18, 7.0 / 36, 7.0 / 36}},  // 2: P2 C02 C12 F123 C23 F023
      {CaseId::C5, F3Set::Three, {1.0 / 2, 1.0 / 8, 1.0 / 8}},
      {CaseId::C6, F3Set::Six, {0.25, 0.25, 0.25, 0.25}},     // barycentric corner cells
      {CaseId::C6, F3Set::Three, {1.0 / 8, 1.0 / 8, 1.0 / 8, 1.0 / 8}},
  };
  const auto X = RandomTet(7);
  const double V = TetVolume(X);
  const int64_t gid[4] = {0, 1, 2, 3};
  for (const Want& w : wants) {
    const int m = CanonicalPattern(w.c);
    int count = 0;
    const auto piece = PiecesOf(m, &count);
    ASSERT_EQ(count, int(w.fraction.size())) << CaseName(w.c);
    std::vector<std::vector<LocalTri>> by_piece(count);
    for (const LocalTri& t : Everything(m, w.set, gid)) by_piece[piece[t.v[0].owner]].push_back(t);
    for (int p = 0; p < count; ++p)
      EXPECT_NEAR(Enclosed(by_piece[p], X), w.fraction[p] * V, 1e-12 * V)
          << "case " << CaseName(w.c) << " " << SetName(w.set) << " piece " << p;
  }
}

// --- (7) counts and areas ------------------------------------------------------------------------

TEST(CaseTable, IsolatedCaseSixWithSetOneGivesTheMaximumOf48Triangles) {
  EXPECT_EQ(AllTriangles(63, F3Set::Six, nullptr), 48);
  EXPECT_EQ(InteriorTriangles(63, F3Set::Six, nullptr), kMaxInteriorTris);
  EXPECT_EQ(AllTriangles(63, F3Set::Three, nullptr), 12 + 4);
  int most = 0;
  for (int m = 0; m < 64; ++m)
    for (F3Set set : kSets) most = std::max(most, AllTriangles(m, set, nullptr));
  EXPECT_EQ(most, 48);
}

TEST(CaseTable, NoTriangleOfAWellShapedTetHasZeroArea) {
  for (const auto& X : {RegularTet(), RandomTet(3), RandomTet(11)}) {
    double longest = 0;
    for (int k = 0; k < 6; ++k)
      longest = std::max(longest, Norm(X[kTetEdgeVerts[k][0]] - X[kTetEdgeVerts[k][1]]));
    for (const auto& gid : AllGidOrders()) {
      for (int m = 0; m < 64; ++m) {
        for (F3Set set : kSets) {
          for (const LocalTri& t : Everything(m, set, gid.data())) {
            const Vec3d a = RestPoint(t.v[0], X), b = RestPoint(t.v[1], X), c = RestPoint(t.v[2], X);
            EXPECT_GT(0.5 * Norm(Cross(b - a, c - a)), 1e-6 * longest * longest)
                << "pattern " << m << " " << SetName(set) << " face " << int(t.face);
          }
        }
      }
    }
  }
}

TEST(CaseTable, OutOfRangeArgumentsAreRefused) {
  LocalTri buf[48];
  EXPECT_EQ(InteriorTriangles(64, F3Set::Six, buf), -1);
  EXPECT_EQ(InteriorTriangles(-1, F3Set::Six, buf), -1);
  EXPECT_EQ(AllTriangles(64, F3Set::Three, buf), -1);
  double b[4];
  InteriorPointBary(0, b);
  for (double x : b) EXPECT_EQ(x, 0.25);
  InteriorPointBary(1, b);
  for (double x : b) EXPECT_EQ(x, 0.0);
}

TEST(CaseTable, LocalPointBaryIsTheDefaultRestPoint) {
  const auto X = RandomTet(5);
  for (int kind = 0; kind < 4; ++kind) {
    const int count = kind == 1 ? 6 : (kind == 3 ? 1 : 4);
    for (int i = 0; i < count; ++i) {
      const LocalPoint p{PointKind(kind), uint8_t(i), 0};
      double b[4];
      LocalPointBary(p, b);
      const Vec3d got = b[0] * X[0] + b[1] * X[1] + b[2] * X[2] + b[3] * X[3];
      const Vec3d want = RestPoint(p, X);
      EXPECT_NEAR(Norm(got - want), 0.0, 1e-15) << "kind " << kind << " index " << i;
    }
  }
}

// --- the packed table ---------------------------------------------------------------------------

TEST(PackedTable, IsTheTableTheHostApiReads) {
  const PackedTable& t = GetPackedTable();
  EXPECT_EQ(t.offset[0][0], 0);
  EXPECT_EQ(t.offset[0][64], 404);  // sum over cases of class size x set-1 count
  EXPECT_EQ(t.offset[1][0], 404);
  EXPECT_EQ(t.offset[1][64] - t.offset[1][0], 300);
  EXPECT_LE(t.offset[1][64], kPackedCapacity);
  for (int m = 0; m < 64; ++m) {
    EXPECT_EQ(t.case_id[m], uint8_t(GetPatternInfo(m).case_id));
    EXPECT_EQ(t.num_pieces[m], GetPatternInfo(m).num_pieces);
    for (F3Set set : kSets) {
      const auto host = Interior(m, set);
      ASSERT_EQ(PackedInteriorCount(t, set, m), int(host.size()));
      for (size_t i = 0; i < host.size(); ++i) {
        const LocalTri p = PackedInteriorTri(t, set, m, int(i));
        for (int k = 0; k < 3; ++k) EXPECT_EQ(p.v[k], host[i].v[k]);
      }
    }
    for (int f = 0; f < 4; ++f) EXPECT_EQ(PackedFaceBroken(t, m, f), FaceBrokenMask(m, f));
  }
  for (int f = 0; f < 4; ++f)
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(t.face_corner[f][i], kFaceCorners[f][i]);
      EXPECT_EQ(t.face_edge[f][i], TetEdge(kFaceCorners[f][i], kFaceCorners[f][(i + 1) % 3]));
      EXPECT_EQ(FaceEdgeToTetEdge(f, i), t.face_edge[f][i]);
    }
  for (int k = 0; k < 6; ++k)
    for (int i = 0; i < 2; ++i) EXPECT_EQ(t.edge_vert[k][i], kTetEdgeVerts[k][i]);
}

TEST(PackedTable, PackedPointsRoundTrip) {
  for (int kind = 0; kind < 4; ++kind)
    for (int index = 0; index < 8; ++index)
      for (int owner = 0; owner < 4; ++owner) {
        const LocalPoint p{PointKind(kind), uint8_t(index), uint8_t(owner)};
        EXPECT_EQ(UnpackPoint(PackPoint(p)), p);
        EXPECT_LT(PackPoint(p), 128);
      }
}

}  // namespace
}  // namespace shardmesh
