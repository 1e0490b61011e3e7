// shardmesh: the case table (CaseTable.h).
//
// Source: "Extracting Surface Geometry from Particle-Based Fracture Simulations" (paper in
// /work/shared/paper): Sect. 3.2 and Fig. 1 (face topologies F0-F3), Sect. 3.3 and Fig. 2 (the
// 11 cases), Sect. 5 and Fig. 7 (the second F3 set). The paper draws the interior surfaces but
// does not list them; the interior design below is this project's, explained in docs/cases.md
// and checked property by property (spec section 5) by tests/core/cases.
//
// What is stored: the 11 canonical cases, once, each interior surface as *sheets*: a geometric
// triangle with the owners of the copy on each side (or one side only, facing a dropped void
// of F3 set 2). Everything else is derived here, once:
//   1. each sheet's copies are oriented by propagation from the face triangles of the canonical
//      pattern (which are wound CCW from outside): across an edge that exactly two triangles
//      share, the second must run the edge the other way;
//   2. the 64 patterns come from the canonical cases by the 24 vertex permutations (first
//      permutation in lexicographic order that reaches a pattern wins; odd ones reverse winding);
//   3. the result is packed into PackedTable (TableImpl.h), which the host API reads too.
#include "core/cases/CaseTable.h"

#include "core/cases/TableImpl.h"
#include "core/mesh/RestMesh.h"  // kTetEdgeVerts

#include <algorithm>
#include <cassert>
#include <map>
#include <utility>
#include <vector>

namespace shardmesh {
namespace {

constexpr int EdgeOf(int a, int b) {
  for (int k = 0; k < 6; ++k) {
    if ((kTetEdgeVerts[k][0] == a && kTetEdgeVerts[k][1] == b) ||
        (kTetEdgeVerts[k][0] == b && kTetEdgeVerts[k][1] == a))
      return k;
  }
  return -1;
}

// --- Notation of the canonical rows ---------------------------------------------------------

/// A rest point without owner.
struct Pt {
  PointKind kind;
  uint8_t index;
};
constexpr Pt P(int i) { return {PointKind::Vertex, uint8_t(i)}; }                // particle
constexpr Pt C(int a, int b) { return {PointKind::EdgeCut, uint8_t(EdgeOf(a, b))}; }  // cut of ab
constexpr Pt F(int a, int b, int c) { return {PointKind::FaceCut, uint8_t(6 - a - b - c)}; }
constexpr Pt kCentroid{PointKind::TetInterior, 0};
constexpr uint8_t B(int a, int b) { return uint8_t(1u << EdgeOf(a, b)); }  // pattern bit of ab

enum : uint8_t { kSet1 = 1, kSet2 = 2, kBoth = 3 };
constexpr int8_t kOneSided = -1;

/// One geometric triangle of a crack surface and the owners of its copy on each side. A sheet
/// written without side B has one copy only (it faces a void dropped by F3 set 2).
struct Sheet {
  uint8_t sets;  ///< kSet1 | kSet2; 0 marks an unused slot
  Pt p[3];
  int8_t a[3];
  int8_t b[3] = {kOneSided, kOneSided, kOneSided};
};

struct CanonicalCase {
  CaseId id;
  const char* name;
  uint8_t pattern;
  const char* origin;
  Sheet sheets[16];
};

// The 11 canonical cases. P(i): particle i; C(a,b): cut-point of edge ab; F(a,b,c): face
// cut-point (centroid); kCentroid: the tet centroid. Owners per point, side A | side B.
// Triangle counts per set (set 1 / set 2) are in the comment of each row.
const CanonicalCase kCases[kNumCases] = {
    {CaseId::C0, "0", 0, "paper Fig. 2a: no interior surface (0 / 0)", {}},
    {CaseId::C1, "1", B(0, 1),
     "paper Fig. 2b; this design: a hinge from C01 to the intact opposite edge 23 (2 / 2)",
     {{kBoth, {C(0, 1), P(2), P(3)}, {0, 2, 3}, {1, 2, 3}}}},
    {CaseId::C2a, "2a", B(0, 1) | B(1, 2),
     "paper Fig. 2c; this design: one fin C01-C12-P3 cutting vertex 1 off face 012 (2 / 2)",
     {{kBoth, {C(0, 1), C(1, 2), P(3)}, {1, 1, 3}, {0, 2, 3}}}},
    {CaseId::C2b, "2b", B(0, 1) | B(2, 3),
     "paper Fig. 2d; this design: four fins around the axis C01-C23, one to each vertex, "
     "between the four sectors that hold the intact edges 02, 21, 13, 30 (8 / 8)",
     {{kBoth, {C(0, 1), C(2, 3), P(2)}, {0, 2, 2}, {1, 2, 2}},
      {kBoth, {C(0, 1), C(2, 3), P(1)}, {1, 2, 1}, {1, 3, 1}},
      {kBoth, {C(0, 1), C(2, 3), P(3)}, {1, 3, 3}, {0, 3, 3}},
      {kBoth, {C(0, 1), C(2, 3), P(0)}, {0, 3, 0}, {0, 2, 0}}}},
    {CaseId::C3a, "3a", B(0, 1) | B(0, 2) | B(1, 2),
     "paper Fig. 2e; this design: set 1 three fins around the axis F012-P3; set 2 the three "
     "corner tets (Pk, two cuts, P3) facing the dropped middle (6 / 3)",
     {{kSet1, {C(0, 1), F(0, 1, 2), P(3)}, {0, 0, 3}, {1, 1, 3}},
      {kSet1, {C(0, 2), F(0, 1, 2), P(3)}, {0, 0, 3}, {2, 2, 3}},
      {kSet1, {C(1, 2), F(0, 1, 2), P(3)}, {1, 1, 3}, {2, 2, 3}},
      {kSet2, {C(0, 1), C(0, 2), P(3)}, {0, 0, 3}},
      {kSet2, {C(0, 1), C(1, 2), P(3)}, {1, 1, 3}},
      {kSet2, {C(0, 2), C(1, 2), P(3)}, {2, 2, 3}}}},
    {CaseId::C3b, "3b", B(0, 1) | B(0, 2) | B(0, 3),
     "paper Fig. 2f: a flat cut C01-C02-C03 separating vertex 0 (2 / 2)",
     {{kBoth, {C(0, 1), C(0, 2), C(0, 3)}, {0, 0, 0}, {1, 2, 3}}}},
    {CaseId::C3c, "3c", B(0, 1) | B(1, 2) | B(2, 3),
     "paper Fig. 2g; this design: the sheet P3-C01-C12-C23-P0 hinged on the intact edge 03, a "
     "fan from the centroid (every fan from a corner folds onto a face) (10 / 10)",
     {{kBoth, {kCentroid, P(3), C(0, 1)}, {1, 3, 1}, {2, 3, 0}},
      {kBoth, {kCentroid, C(0, 1), C(1, 2)}, {1, 1, 1}, {2, 0, 2}},
      {kBoth, {kCentroid, C(1, 2), C(2, 3)}, {1, 1, 3}, {2, 2, 2}},
      {kBoth, {kCentroid, C(2, 3), P(0)}, {1, 3, 0}, {2, 2, 0}},
      {kBoth, {kCentroid, P(0), P(3)}, {1, 0, 3}, {2, 0, 3}}}},
    {CaseId::C4a, "4a", B(0, 1) | B(0, 2) | B(0, 3) | B(1, 2),
     "paper Fig. 2h; this design: vertex 0 walled off, a hinge C12-F012-C03-P3 between the "
     "1-side and the 2-side of piece 123; set 2 drops the tet C01-C02-C12-C03 (8 / 5)",
     {{kSet1, {C(0, 1), F(0, 1, 2), C(0, 3)}, {0, 0, 0}, {1, 1, 3}},
      {kSet1, {F(0, 1, 2), C(0, 2), C(0, 3)}, {0, 0, 0}, {2, 2, 3}},
      {kSet1, {C(1, 2), F(0, 1, 2), C(0, 3)}, {1, 1, 3}, {2, 2, 3}},
      {kSet1, {C(1, 2), C(0, 3), P(3)}, {1, 3, 3}, {2, 3, 3}},
      {kSet2, {C(0, 1), C(0, 2), C(0, 3)}, {0, 0, 0}},
      {kSet2, {C(0, 1), C(1, 2), C(0, 3)}, {1, 1, 3}},
      {kSet2, {C(0, 2), C(1, 2), C(0, 3)}, {2, 2, 3}},
      {kSet2, {C(1, 2), C(0, 3), P(3)}, {1, 3, 3}, {2, 3, 3}}}},
    {CaseId::C4b, "4b", B(0, 2) | B(0, 3) | B(1, 2) | B(1, 3),
     "paper Fig. 2i: the cutting plane, the flat quad C02-C12-C13-C03 split along C02-C13 "
     "(4 / 4)",
     {{kBoth, {C(0, 2), C(1, 2), C(1, 3)}, {0, 1, 1}, {2, 2, 3}},
      {kBoth, {C(0, 2), C(1, 3), C(0, 3)}, {0, 1, 0}, {2, 3, 3}}}},
    {CaseId::C5, "5", 0x3f & ~B(0, 1),
     "paper Fig. 2j; this design: set 1 three walls meeting along F123-F023; set 2 corners 2 "
     "and 3 cut off and the flat quad C02-C12-C13-C03 on piece 01 (10 / 4)",
     {{kSet1, {C(2, 3), F(0, 2, 3), F(1, 2, 3)}, {2, 2, 2}, {3, 3, 3}},
      {kSet1, {C(0, 2), C(1, 2), F(1, 2, 3)}, {0, 1, 1}, {2, 2, 2}},
      {kSet1, {C(0, 2), F(1, 2, 3), F(0, 2, 3)}, {0, 1, 0}, {2, 2, 2}},
      {kSet1, {C(0, 3), C(1, 3), F(1, 2, 3)}, {0, 1, 1}, {3, 3, 3}},
      {kSet1, {C(0, 3), F(1, 2, 3), F(0, 2, 3)}, {0, 1, 0}, {3, 3, 3}},
      {kSet2, {C(0, 2), C(1, 2), C(2, 3)}, {2, 2, 2}},
      {kSet2, {C(0, 3), C(1, 3), C(2, 3)}, {3, 3, 3}},
      {kSet2, {C(0, 2), C(1, 2), C(1, 3)}, {0, 1, 1}},
      {kSet2, {C(0, 2), C(1, 3), C(0, 3)}, {0, 1, 0}}}},
    {CaseId::C6, "6", 0x3f,
     "paper Fig. 2k; this design: set 1 the four corner cells of the barycentric subdivision "
     "(walls C(ab)-F(abc)-centroid-F(abd)), 48 triangles with the faces, the paper's maximum; "
     "set 2 one corner triangle per vertex (24 / 4)",
     {{kSet1, {C(0, 1), F(0, 1, 2), kCentroid}, {0, 0, 0}, {1, 1, 1}},
      {kSet1, {C(0, 1), kCentroid, F(0, 1, 3)}, {0, 0, 0}, {1, 1, 1}},
      {kSet1, {C(0, 2), F(0, 2, 1), kCentroid}, {0, 0, 0}, {2, 2, 2}},
      {kSet1, {C(0, 2), kCentroid, F(0, 2, 3)}, {0, 0, 0}, {2, 2, 2}},
      {kSet1, {C(0, 3), F(0, 3, 1), kCentroid}, {0, 0, 0}, {3, 3, 3}},
      {kSet1, {C(0, 3), kCentroid, F(0, 3, 2)}, {0, 0, 0}, {3, 3, 3}},
      {kSet1, {C(1, 2), F(1, 2, 0), kCentroid}, {1, 1, 1}, {2, 2, 2}},
      {kSet1, {C(1, 2), kCentroid, F(1, 2, 3)}, {1, 1, 1}, {2, 2, 2}},
      {kSet1, {C(1, 3), F(1, 3, 0), kCentroid}, {1, 1, 1}, {3, 3, 3}},
      {kSet1, {C(1, 3), kCentroid, F(1, 3, 2)}, {1, 1, 1}, {3, 3, 3}},
      {kSet1, {C(2, 3), F(2, 3, 0), kCentroid}, {2, 2, 2}, {3, 3, 3}},
      {kSet1, {C(2, 3), kCentroid, F(2, 3, 1)}, {2, 2, 2}, {3, 3, 3}},
      {kSet2, {C(0, 1), C(0, 2), C(0, 3)}, {0, 0, 0}},
      {kSet2, {C(1, 0), C(1, 2), C(1, 3)}, {1, 1, 1}},
      {kSet2, {C(2, 0), C(2, 1), C(2, 3)}, {2, 2, 2}},
      {kSet2, {C(3, 0), C(3, 1), C(3, 2)}, {3, 3, 3}}}},
};

// --- Derivation -------------------------------------------------------------------------------

using Perm = std::array<uint8_t, 4>;

LocalPoint MapPoint(LocalPoint p, const Perm& perm) {
  switch (p.kind) {
    case PointKind::Vertex: p.index = perm[p.index]; break;
    case PointKind::EdgeCut:
      p.index = uint8_t(EdgeOf(perm[kTetEdgeVerts[p.index][0]], perm[kTetEdgeVerts[p.index][1]]));
      break;
    case PointKind::FaceCut: p.index = perm[p.index]; break;  // face k is opposite vertex k
    case PointKind::TetInterior: break;
  }
  p.owner = perm[p.owner];
  return p;
}

int MapPattern(int pattern, const Perm& perm) {
  int m = 0;
  for (int k = 0; k < 6; ++k)
    if (pattern >> k & 1) m |= 1 << EdgeOf(perm[kTetEdgeVerts[k][0]], perm[kTetEdgeVerts[k][1]]);
  return m;
}

bool IsOdd(const Perm& p) {
  int inversions = 0;
  for (int i = 0; i < 4; ++i)
    for (int j = i + 1; j < 4; ++j) inversions += p[i] > p[j];
  return inversions & 1;
}

/// Face triangles of all four faces, global ids ascending with local index (AllTriangles).
/// Reads only the topology part of `pk` (face_corner, face_edge), filled first by Build().
int AllFaceTriangles(const PackedTable& pk, int pattern, F3Set set, LocalTri* out) {
  int n = 0;
  for (int face = 0; face < 4; ++face) {
    const int64_t gid[3] = {kFaceCorners[face][0], kFaceCorners[face][1], kFaceCorners[face][2]};
    FaceTri ft[kMaxFaceTris];
    const int m = FaceTrianglesImpl(PackedFaceBroken(pk, pattern, face), gid, set, ft);
    for (int t = 0; t < m; ++t) {
      out[n] = {{PackedFacePointToLocal(pk, face, ft[t].v[0]),
                 PackedFacePointToLocal(pk, face, ft[t].v[1]),
                 PackedFacePointToLocal(pk, face, ft[t].v[2])},
                int8_t(face)};
      ++n;
    }
  }
  return n;
}

/// The copies of a canonical case's sheets for one set, oriented by propagation from the face
/// triangles (see the top of this file). A copy that cannot be reached keeps the order it was
/// written in; the closure tests then name the pattern.
std::vector<LocalTri> OrientedCanonical(const PackedTable& pk, const CanonicalCase& row,
                                        F3Set set) {
  const uint8_t bit = set == F3Set::Six ? kSet1 : kSet2;
  std::vector<LocalTri> tris;
  for (const Sheet& s : row.sheets) {
    if (!(s.sets & bit)) continue;
    for (const int8_t* side : {s.a, s.b}) {
      if (side[0] == kOneSided) continue;
      LocalTri t{};
      for (int i = 0; i < 3; ++i) t.v[i] = {s.p[i].kind, s.p[i].index, uint8_t(side[i])};
      t.face = -1;
      tris.push_back(t);
    }
  }
  LocalTri faces[4 * kMaxFaceTris];
  const int nf = AllFaceTriangles(pk, row.pattern, set, faces);

  using Edge = std::pair<uint8_t, uint8_t>;
  auto key = [](LocalPoint u, LocalPoint v) {
    const uint8_t a = PackPoint(u), b = PackPoint(v);
    return Edge(std::min(a, b), std::max(a, b));
  };
  std::map<Edge, int> multiplicity;  // triangles on each undirected edge
  std::map<Edge, int> directed;      // oriented triangles running each edge (lo, hi) minus (hi, lo)
  auto add = [&](const LocalTri& t, std::map<Edge, int>& m, bool signed_count) {
    for (int i = 0; i < 3; ++i) {
      const LocalPoint u = t.v[i], w = t.v[(i + 1) % 3];
      m[key(u, w)] += signed_count ? (PackPoint(u) < PackPoint(w) ? 1 : -1) : 1;
    }
  };
  for (int f = 0; f < nf; ++f) add(faces[f], multiplicity, false), add(faces[f], directed, true);
  for (const LocalTri& t : tris) add(t, multiplicity, false);

  std::vector<bool> done(tris.size(), false);
  for (bool progress = true; progress;) {
    progress = false;
    for (size_t k = 0; k < tris.size(); ++k) {
      if (done[k]) continue;
      for (int i = 0; i < 3 && !done[k]; ++i) {
        const LocalPoint u = tris[k].v[i], w = tris[k].v[(i + 1) % 3];
        const Edge e = key(u, w);
        if (multiplicity[e] != 2 || directed[e] == 0) continue;
        const int mine = PackPoint(u) < PackPoint(w) ? 1 : -1;
        if (directed[e] == mine) std::swap(tris[k].v[1], tris[k].v[2]);  // must run it the other way
        add(tris[k], directed, true);
        done[k] = true;
        progress = true;
      }
    }
  }
  return tris;
}

/// Pieces: components of the intact edges, numbered in order of their lowest vertex.
void Pieces(int pattern, uint8_t* num_pieces, uint8_t piece_of[4]) {
  int label[4] = {0, 1, 2, 3};
  for (bool changed = true; changed;) {
    changed = false;
    for (int k = 0; k < 6; ++k) {
      if (pattern >> k & 1) continue;
      int& a = label[kTetEdgeVerts[k][0]];
      int& b = label[kTetEdgeVerts[k][1]];
      if (a != b) a = b = std::min(a, b), changed = true;
    }
  }
  int renumber[4] = {-1, -1, -1, -1};
  int n = 0;
  for (int v = 0; v < 4; ++v) {
    if (renumber[label[v]] < 0) renumber[label[v]] = n++;
    piece_of[v] = uint8_t(renumber[label[v]]);
  }
  *num_pieces = uint8_t(n);
}

struct Table {
  PatternInfo info[64];
  PackedTable packed;
};

Table Build() {
  Table t{};
  PackedTable& pk = t.packed;
  for (int f = 0; f < 4; ++f) {
    for (int i = 0; i < 3; ++i) {
      pk.face_corner[f][i] = uint8_t(kFaceCorners[f][i]);
      pk.face_edge[f][i] = uint8_t(FaceEdgeToTetEdge(f, i));
    }
  }
  for (int k = 0; k < 6; ++k)
    for (int i = 0; i < 2; ++i) pk.edge_vert[k][i] = uint8_t(kTetEdgeVerts[k][i]);

  std::vector<Perm> perms;
  Perm p = {0, 1, 2, 3};
  do perms.push_back(p);
  while (std::next_permutation(p.begin(), p.end()));

  std::vector<LocalTri> tris[2][64];
  bool assigned[64] = {};
  for (const CanonicalCase& row : kCases) {
    const std::vector<LocalTri> canon[2] = {OrientedCanonical(pk, row, F3Set::Six),
                                            OrientedCanonical(pk, row, F3Set::Three)};
    for (const Perm& perm : perms) {
      const int m = MapPattern(row.pattern, perm);
      if (assigned[m]) continue;
      assigned[m] = true;
      PatternInfo& info = t.info[m];
      info.pattern = uint8_t(m);
      info.case_id = row.id;
      std::copy(perm.begin(), perm.end(), info.perm);
      info.odd = IsOdd(perm);
      Pieces(m, &info.num_pieces, info.piece_of);
      for (int s = 0; s < 2; ++s) {
        for (LocalTri tri : canon[s]) {
          for (LocalPoint& v : tri.v) v = MapPoint(v, perm);
          if (info.odd) std::swap(tri.v[1], tri.v[2]);
          tris[s][m].push_back(tri);
        }
      }
    }
  }

  int n = 0;
  for (int s = 0; s < 2; ++s) {
    for (int m = 0; m < 64; ++m) {
      pk.offset[s][m] = uint16_t(n);
      for (const LocalTri& tri : tris[s][m]) {
        assert(n < kPackedCapacity);
        for (int i = 0; i < 3; ++i) pk.tris[n][i] = PackPoint(tri.v[i]);
        ++n;
      }
    }
    pk.offset[s][64] = uint16_t(n);
  }
  for (int m = 0; m < 64; ++m) {
    pk.case_id[m] = uint8_t(t.info[m].case_id);
    pk.num_pieces[m] = t.info[m].num_pieces;
    std::copy(t.info[m].piece_of, t.info[m].piece_of + 4, pk.piece_of[m]);
  }
  return t;
}

const Table& GetTable() {
  static const Table table = Build();
  return table;
}

}  // namespace

const char* CaseName(CaseId c) {
  const int i = int(c);
  return i >= 0 && i < kNumCases ? kCases[i].name : "?";
}

const char* CaseOrigin(CaseId c) {
  const int i = int(c);
  return i >= 0 && i < kNumCases ? kCases[i].origin : "?";
}

const PatternInfo& GetPatternInfo(int pattern) {
  assert(pattern >= 0 && pattern < 64);
  return GetTable().info[pattern & 63];
}

int CanonicalPattern(CaseId c) { return kCases[int(c)].pattern; }

const PackedTable& GetPackedTable() { return GetTable().packed; }

int InteriorTriangles(int pattern, F3Set set, LocalTri* out) {
  if (pattern < 0 || pattern >= 64) return -1;
  const PackedTable& t = GetPackedTable();
  const int n = PackedInteriorCount(t, set, pattern);
  if (out)
    for (int i = 0; i < n; ++i) out[i] = PackedInteriorTri(t, set, pattern, i);
  return n;
}

void InteriorPointBary(int k, double bary[4]) {
  for (int i = 0; i < 4; ++i) bary[i] = k == 0 ? 0.25 : 0.0;
}

void LocalPointBary(LocalPoint p, double bary[4]) {
  for (int i = 0; i < 4; ++i) bary[i] = 0;
  switch (p.kind) {
    case PointKind::Vertex: bary[p.index] = 1; break;
    case PointKind::EdgeCut:
      bary[kTetEdgeVerts[p.index][0]] = bary[kTetEdgeVerts[p.index][1]] = 0.5;
      break;
    case PointKind::FaceCut:
      for (int i = 0; i < 3; ++i) bary[kFaceCorners[p.index][i]] = 1.0 / 3.0;
      break;
    case PointKind::TetInterior: InteriorPointBary(p.index, bary); break;
  }
}

int FaceTriangles(int broken, const int64_t gid[3], F3Set set, FaceTri* out) {
  if (broken < 0 || broken >= 8) return -1;
  return FaceTrianglesImpl(broken, gid, set, out);
}

int FaceEdgeToTetEdge(int face, int face_edge) {
  return EdgeOf(kFaceCorners[face][face_edge], kFaceCorners[face][(face_edge + 1) % 3]);
}

int FaceBrokenMask(int pattern, int face) { return PackedFaceBroken(GetPackedTable(), pattern, face); }

LocalPoint FacePointToLocal(int face, FacePoint p) {
  return PackedFacePointToLocal(GetPackedTable(), face, p);
}

int AllTriangles(int pattern, F3Set set, LocalTri* out) {
  if (pattern < 0 || pattern >= 64) return -1;
  LocalTri faces[4 * kMaxFaceTris];
  const int nf = AllFaceTriangles(GetPackedTable(), pattern, set, faces);
  if (out) std::copy(faces, faces + nf, out);
  const int ni = InteriorTriangles(pattern, set, out ? out + nf : nullptr);
  return nf + ni;
}

}  // namespace shardmesh
