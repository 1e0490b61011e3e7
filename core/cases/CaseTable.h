// shardmesh: the case table of the paper's marching-tets step (Sect. 3.2, 3.3) and
// ../shared/docs/fracture-surface-spec.md sections 2-5.
//
// A tet's *pattern* is the 6-bit mask of its broken edges, bit k = local edge k in the order
// e01, e02, e03, e12, e13, e23 (kTetEdgeVerts). The table holds the 11 canonical cases once;
// the 64 patterns are derived from them by the 24 vertex permutations (odd ones reverse
// winding), at static-initialisation time, in CaseTable.cpp.
//
// Two kinds of triangles:
//  * interior (fracture) triangles of a tet: depend on the pattern only, listed per pattern
//    in local terms, wound counter-clockwise seen from outside their piece for a positively
//    oriented tet;
//  * face triangles: depend on one face's three global vertex ids and broken edges only (the
//    F2 diagonal follows the global ids), so both tets of a shared face agree. Only boundary
//    faces emit them. FaceTriangles() produces them.
//
// Points are *local*: a kind, an index (vertex 0..3, edge 0..5, face 0..3 = face opposite
// that vertex, or tet-interior point k) and an owner (local vertex 0..3). Everything here is
// plain data usable from CUDA (TableImpl.h packs it for the kernels).
#pragma once

#include "core/common/Device.h"

#include <cstdint>

namespace shardmesh {

/// Face topology set for faces with three broken edges (spec section 3).
enum class F3Set : uint8_t {
  Six = 1,    ///< set 1: a "Y" through the face cut-point, 6 triangles, volume preserved
  Three = 2,  ///< set 2: three corner triangles, the middle dropped, no new points
};

enum class PointKind : uint8_t { Vertex = 0, EdgeCut = 1, FaceCut = 2, TetInterior = 3 };

/// A rest point with its owner, in tet-local terms.
struct LocalPoint {
  PointKind kind;
  uint8_t index;  ///< vertex 0..3 | edge 0..5 | face 0..3 (opposite vertex) | interior point k
  uint8_t owner;  ///< local vertex 0..3 whose particle transform moves this point
  friend bool operator==(LocalPoint a, LocalPoint b) {
    return a.kind == b.kind && a.index == b.index && a.owner == b.owner;
  }
};

struct LocalTri {
  LocalPoint v[3];
  int8_t face;  ///< -1 for interior triangles, else the tet face k (opposite vertex k)
};

/// The 11 canonical cases, in the paper's order.
enum class CaseId : uint8_t { C0, C1, C2a, C2b, C3a, C3b, C3c, C4a, C4b, C5, C6 };
inline constexpr int kNumCases = 11;
const char* CaseName(CaseId c);  ///< "0", "1", "2a", ... "6"
/// Where case c's interior surface comes from (paper figure and this design), one line.
const char* CaseOrigin(CaseId c);

/// Maximum counts, used to size buffers.
inline constexpr int kMaxInteriorTris = 24;  ///< case 6, set 1
inline constexpr int kMaxFaceTris = 6;       ///< F3, set 1
inline constexpr int kMaxInteriorPoints = 4; ///< tet-interior point copies per tet (case 6, set 1)

/// One row of the derived table.
struct PatternInfo {
  uint8_t pattern;
  CaseId case_id;
  uint8_t perm[4];   ///< canonical local vertex v maps to perm[v] in this pattern
  bool odd;          ///< perm is an odd permutation (winding reversed)
  uint8_t num_pieces;
  uint8_t piece_of[4];  ///< piece index of each local vertex (components of intact edges)
};

/// The derived row of `pattern`, which must be in [0, 64) (a 6-bit mask; higher bits are
/// dropped).
const PatternInfo& GetPatternInfo(int pattern);

/// The pattern of canonical case `c` as the table stores it (perm = identity):
/// 0: none; 1: e01; 2a: e01 e12; 2b: e01 e23; 3a: e01 e02 e12; 3b: e01 e02 e03;
/// 3c: e01 e12 e23; 4a: e01 e02 e03 e12; 4b: e02 e03 e12 e13; 5: all but e01; 6: all.
int CanonicalPattern(CaseId c);

/// Interior triangles of a pattern for a positively oriented tet.
/// Returns the count; `out` (if not null) receives them. At most kMaxInteriorTris.
/// Returns -1 (and writes nothing) for a pattern outside [0, 64).
int InteriorTriangles(int pattern, F3Set set, LocalTri* out);

/// Barycentric coordinates of tet-interior point k. There is one, the centroid (k = 0), used
/// by case 6 with set 1 (one copy per piece) and by case 3c (one copy per side of its sheet).
/// Any other k gives all zeros (no such point).
void InteriorPointBary(int k, double bary[4]);

/// Barycentric coordinates (weights of local vertices 0..3) of any local point's rest position
/// with the default cut-points: edge cut-points at t = 1/2, face cut-points at the centroid.
/// The owner does not matter (copies share their rest point).
void LocalPointBary(LocalPoint p, double bary[4]);

/// A point of one face, in face-local terms: corner 0..2, face-edge 0..2 (edge i joins corner
/// i and corner (i+1)%3), or the face cut-point; owner is a corner 0..2.
struct FacePoint {
  PointKind kind;  ///< Vertex, EdgeCut or FaceCut
  uint8_t index;   ///< corner or face-edge index (0 for FaceCut)
  uint8_t owner;   ///< corner 0..2
};
struct FaceTri {
  FacePoint v[3];
};

/// Triangles of face (c0, c1, c2), given in counter-clockwise order seen from outside the tet.
/// `broken` bit i = face-edge i (c_i, c_{i+1}). `gid` are the corners' global particle ids,
/// which choose the F2 diagonal (so both tets of a shared face agree). Returns the count
/// (at most kMaxFaceTris); -1 (writing nothing) when `broken` is outside [0, 8).
/// The body is FaceTrianglesImpl (TableImpl.h), which CUDA kernels call directly.
int FaceTriangles(int broken, const int64_t gid[3], F3Set set, FaceTri* out);

/// Local corners of tet face k in counter-clockwise order seen from outside a positively
/// oriented tet, and the local tet edge of each face-edge.
inline constexpr int kFaceCorners[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
int FaceEdgeToTetEdge(int face, int face_edge);

/// The `broken` argument of FaceTriangles for tet face `face` of a tet with `pattern`: bit i =
/// tet edge FaceEdgeToTetEdge(face, i) is broken.
int FaceBrokenMask(int pattern, int face);

/// A point of tet face `face` (face-local, as FaceTriangles gives it) in tet-local terms.
LocalPoint FacePointToLocal(int face, FacePoint p);

/// The triangles of every face of the tet (as if all were boundary) plus its interior
/// triangles, for a tet whose global ids ascend with local index (the `cases --json` view).
int AllTriangles(int pattern, F3Set set, LocalTri* out);  ///< at most 48

}  // namespace shardmesh
