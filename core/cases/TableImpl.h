// shardmesh: the case table in the form kernels read it, host and device alike, and the one
// body of the face topologies (paper Sect. 3.2 and 5; ../shared/docs/fracture-surface-spec.md
// section 3).
//
// Plain data and SHARDMESH_HD functions only (no STL, no host-only headers), so nvcc compiles
// this file as it is. GetPackedTable() (CaseTable.cpp) derives the table once from the 11
// canonical cases; the host API of CaseTable.h reads the same bytes, so there is one source of
// truth. A CUDA backend copies the struct as it is, e.g.
//
//   __constant__ PackedTable c_table;                       // sizeof(PackedTable) < 4 KiB
//   cudaMemcpyToSymbol(c_table, &GetPackedTable(), sizeof(PackedTable));
//
// Packed point, one byte: bits 0-1 PointKind, bits 2-4 index, bits 5-6 owner (bit 7 zero).
#pragma once

#include "core/cases/CaseTable.h"
#include "core/common/Device.h"

#include <cstdint>

namespace shardmesh {

/// Room for the interior triangles of all 64 patterns of both sets (404 + 300 are used).
inline constexpr int kPackedCapacity = 768;

/// The derived table. Index `s` is F3SetIndex(set): 0 for F3Set::Six, 1 for F3Set::Three.
struct PackedTable {
  /// Interior triangles of pattern m with set s are tris[offset[s][m]] .. tris[offset[s][m+1]-1],
  /// in the table's order, 3 packed points each, wound as in InteriorTriangles().
  uint16_t offset[2][65];
  uint8_t tris[kPackedCapacity][3];
  uint8_t case_id[64];        ///< CaseId of each pattern
  uint8_t num_pieces[64];     ///< pieces = components of the intact edges
  uint8_t piece_of[64][4];    ///< piece of each local vertex, numbered in order of first vertex
  uint8_t face_corner[4][3];  ///< kFaceCorners: corners of face k, CCW seen from outside
  uint8_t face_edge[4][3];    ///< FaceEdgeToTetEdge(k, i): tet edge of face-edge i of face k
  uint8_t edge_vert[6][2];    ///< kTetEdgeVerts
};

/// The table, built on first use (thread-safe) and never changed afterwards.
const PackedTable& GetPackedTable();

SHARDMESH_HD int F3SetIndex(F3Set s) { return s == F3Set::Six ? 0 : 1; }

SHARDMESH_HD uint8_t PackPoint(LocalPoint p) {
  return uint8_t(unsigned(p.kind) | (unsigned(p.index) << 2) | (unsigned(p.owner) << 5));
}
SHARDMESH_HD LocalPoint UnpackPoint(uint8_t b) {
  return {PointKind(b & 3u), uint8_t((b >> 2) & 7u), uint8_t((b >> 5) & 3u)};
}

/// Number of interior triangles of `pattern` (0..63).
SHARDMESH_HD int PackedInteriorCount(const PackedTable& t, F3Set set, int pattern) {
  const int s = F3SetIndex(set);
  return t.offset[s][pattern + 1] - t.offset[s][pattern];
}

/// Interior triangle i (0 <= i < PackedInteriorCount) of `pattern`.
SHARDMESH_HD LocalTri PackedInteriorTri(const PackedTable& t, F3Set set, int pattern, int i) {
  const uint8_t* b = t.tris[t.offset[F3SetIndex(set)][pattern] + i];
  return {{UnpackPoint(b[0]), UnpackPoint(b[1]), UnpackPoint(b[2])}, -1};
}

/// The `broken` mask of FaceTrianglesImpl for tet face `face` of a tet with `pattern`.
SHARDMESH_HD int PackedFaceBroken(const PackedTable& t, int pattern, int face) {
  int m = 0;
  for (int i = 0; i < 3; ++i) m |= ((pattern >> t.face_edge[face][i]) & 1) << i;
  return m;
}

/// A face-local point of tet face `face` in tet-local terms.
SHARDMESH_HD LocalPoint PackedFacePointToLocal(const PackedTable& t, int face, FacePoint p) {
  const uint8_t owner = t.face_corner[face][p.owner];
  switch (p.kind) {
    case PointKind::Vertex: return {PointKind::Vertex, t.face_corner[face][p.index], owner};
    case PointKind::EdgeCut: return {PointKind::EdgeCut, t.face_edge[face][p.index], owner};
    default: return {PointKind::FaceCut, uint8_t(face), owner};
  }
}

/// The face topologies F0-F3 (CaseTable.h, FaceTriangles): triangles of face (c0, c1, c2), CCW
/// seen from outside, `broken` bit i = face-edge (c_i, c_{i+1}), `gid` the corners' global ids.
/// Writes at most kMaxFaceTris triangles to `out` (if not null) and returns the count.
SHARDMESH_HD int FaceTrianglesImpl(int broken, const int64_t gid[3], F3Set set, FaceTri* out) {
  int n = 0;
  auto emit = [&](FacePoint a, FacePoint b, FacePoint c) {
    if (out) out[n] = FaceTri{{a, b, c}};
    ++n;
  };
  auto corner = [](int i) { return FacePoint{PointKind::Vertex, uint8_t(i), uint8_t(i)}; };
  auto cut = [](int e, int owner) { return FacePoint{PointKind::EdgeCut, uint8_t(e), uint8_t(owner)}; };
  auto mid = [](int owner) { return FacePoint{PointKind::FaceCut, 0, uint8_t(owner)}; };
  const int count = (broken & 1) + ((broken >> 1) & 1) + ((broken >> 2) & 1);
  if (count == 0) {  // F0
    emit(corner(0), corner(1), corner(2));
  } else if (count == 1) {  // F1: ab broken, the crack runs from C(ab) to c
    const int a = (broken & 1) ? 0 : ((broken & 2) ? 1 : 2), b = (a + 1) % 3, c = (a + 2) % 3;
    emit(corner(a), cut(a, a), corner(c));
    emit(cut(a, b), corner(b), corner(c));
  } else if (count == 2) {  // F2: ab and bc broken, b cut off; face-edge ab = a, bc = b
    const int missing = (~broken & 1) ? 0 : ((~broken & 2) ? 1 : 2);
    const int a = (missing + 1) % 3, b = (a + 1) % 3, c = (a + 2) % 3;
    emit(cut(a, b), corner(b), cut(b, b));
    if (gid[a] < gid[c]) {  // the quad's diagonal touches the corner of lower global id
      emit(corner(a), cut(a, a), cut(b, c));
      emit(corner(a), cut(b, c), corner(c));
    } else {
      emit(corner(a), cut(a, a), corner(c));
      emit(cut(a, a), cut(b, c), corner(c));
    }
  } else {  // F3: each corner a keeps (a, C(ab)@a, [F@a,] C(ca)@a); ab = face-edge a, ca = c
    for (int a = 0; a < 3; ++a) {
      const int c = (a + 2) % 3;
      if (set == F3Set::Six) {
        emit(corner(a), cut(a, a), mid(a));
        emit(corner(a), mid(a), cut(c, a));
      } else {
        emit(corner(a), cut(a, a), cut(c, a));
      }
    }
  }
  return n;
}

}  // namespace shardmesh
