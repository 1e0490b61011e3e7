// shardmesh: the one body of the topology step's emission (paper Sect. 3.2-3.3), shared by the
// CPU Topology (Topology.cpp, OpenMP loops) and the CUDA topology step (CudaSession.cu).
//
// An *emitter* is a boundary face (emitters 0 .. NBF-1, in ascending face id) or a tet
// (emitters NBF .. NBF+T-1, in ascending tet id); docs/design.md "Triangle order". For one
// emitter these functions count its triangles and write them as vertex keys (TopologyImpl.h),
// reading only raw arrays and the packed case table (core/cases/TableImpl.h), so the same
// code runs in host loops and in kernels. Also here: the owner and rest point of a key.
//
// Shapes (N particles, T tets, E edges, F faces, NBF boundary faces), all flattened row-major:
//   boundary_faces NBF (ascending face ids), face_tets F x 2 (-1 = none), tets T x 4,
//   tet_edges T x 6, tet_faces T x 4, edges E x 2, faces F x 3, edge_broken E (0/1),
//   tet_pattern T (6-bit masks, see TetPatternOf), X N x 3 (double), cut_t E or null (1/2).
#pragma once

#include "core/cases/TableImpl.h"
#include "core/common/Device.h"
#include "core/common/Vec.h"
#include "core/extract/TopologyImpl.h"

#include <cstdint>

namespace shardmesh {

/// Raw views the emission reads. Host pointers on the CPU, device pointers in kernels.
struct EmitMesh {
  KeySpace ks;
  int32_t num_boundary_faces;
  const int32_t* boundary_faces;
  const int32_t* face_tets;
  const int32_t* tets;
  const int32_t* tet_edges;
  const int32_t* tet_faces;
  const int32_t* edges;
  const int32_t* faces;
  const uint8_t* edge_broken;
  const uint8_t* tet_pattern;
  F3Set set;
  const PackedTable* table;
};

/// Pattern of tet t: bit k = local edge k broken.
SHARDMESH_HD uint8_t TetPatternOf(int32_t t, const int32_t* tet_edges, const uint8_t* edge_broken) {
  int p = 0;
  for (int k = 0; k < 6; ++k)
    if (edge_broken[tet_edges[6 * t + k]]) p |= 1 << k;
  return uint8_t(p);
}

/// The only tet of boundary face f and the local face index (face opposite local vertex k).
SHARDMESH_HD void BoundaryFaceTet(const EmitMesh& m, int32_t f, int32_t& tet, int& local) {
  tet = m.face_tets[2 * f] >= 0 ? m.face_tets[2 * f] : m.face_tets[2 * f + 1];
  local = 0;
  for (int k = 0; k < 4; ++k)
    if (m.tet_faces[4 * tet + k] == f) local = k;
}

/// Broken mask of local face `local` of tet t, for FaceTrianglesImpl (bit i = face-edge i).
SHARDMESH_HD int BoundaryFaceBroken(const EmitMesh& m, int32_t t, int local) {
  int broken = 0;
  for (int i = 0; i < 3; ++i)
    if (m.edge_broken[m.tet_edges[6 * t + m.table->face_edge[local][i]]]) broken |= 1 << i;
  return broken;
}

/// Number of triangles of `emitter` (tets read tet_pattern, which must be up to date).
SHARDMESH_HD int EmitterCount(const EmitMesh& m, int32_t emitter) {
  if (emitter < m.num_boundary_faces) {
    int32_t t;
    int local;
    BoundaryFaceTet(m, m.boundary_faces[emitter], t, local);
    const int64_t gid[3] = {0, 1, 2};  // the count does not depend on the F2 diagonal
    return FaceTrianglesImpl(BoundaryFaceBroken(m, t, local), gid, m.set, nullptr);
  }
  return PackedInteriorCount(*m.table, m.set, m.tet_pattern[emitter - m.num_boundary_faces]);
}

/// Vertex keys of triangle `lt` (tet-local points) of tet t.
SHARDMESH_HD void TetTriangleKeys(const EmitMesh& m, int32_t t, const LocalTri& lt, int64_t* keys) {
  for (int c = 0; c < 3; ++c)
    keys[c] = LocalPointKey(m.ks, t, lt.v[c], m.tets, m.tet_edges, m.tet_faces, m.edges, m.faces);
}
/// The triangles of boundary-face emitter `emitter` (face topology points): its tet t, the
/// face's local index in t, and the count (written to ft).
SHARDMESH_HD int BoundaryFaceTriangles(const EmitMesh& m, int32_t emitter, int32_t& t, int& local, FaceTri* ft) {
  BoundaryFaceTet(m, m.boundary_faces[emitter], t, local);
  int64_t gid[3];
  for (int i = 0; i < 3; ++i) gid[i] = m.tets[4 * t + m.table->face_corner[local][i]];
  return FaceTrianglesImpl(BoundaryFaceBroken(m, t, local), gid, m.set, ft);
}
/// Vertex keys of face triangle `ft` of local face `local` of tet t.
SHARDMESH_HD void FaceTriangleKeys(const EmitMesh& m, int32_t t, int local, const FaceTri& ft, int64_t* keys) {
  for (int c = 0; c < 3; ++c)
    keys[c] = LocalPointKey(m.ks, t, PackedFacePointToLocal(*m.table, local, ft.v[c]), m.tets, m.tet_edges,
                            m.tet_faces, m.edges, m.faces);
}

/// Writes triangle k (0 <= k < EmitterCount) of `emitter`: its three vertex keys and its
/// interior flag (0 = boundary-face triangle, 1 = fracture triangle). Triangles of one emitter
/// are independent, so a backend may emit them in parallel (the CUDA one: a lane each).
SHARDMESH_HD void EmitTriangle(const EmitMesh& m, int32_t emitter, int k, int64_t* keys, uint8_t* interior) {
  if (emitter < m.num_boundary_faces) {
    int32_t t;
    int local;
    FaceTri ft[kMaxFaceTris];
    BoundaryFaceTriangles(m, emitter, t, local, ft);
    FaceTriangleKeys(m, t, local, ft[k], keys);
    *interior = 0;
    return;
  }
  const int32_t t = emitter - m.num_boundary_faces;
  TetTriangleKeys(m, t, PackedInteriorTri(*m.table, m.set, m.tet_pattern[t], k), keys);
  *interior = 1;
}

/// Writes all triangles of `emitter` (the same as EmitTriangle for k = 0..count-1, the face
/// topology computed once): keys (count x 3) and interior (count flags). Returns the count
/// (at most kMaxInteriorTris).
SHARDMESH_HD int EmitEmitter(const EmitMesh& m, int32_t emitter, int64_t* keys, uint8_t* interior) {
  if (emitter < m.num_boundary_faces) {
    int32_t t;
    int local;
    FaceTri ft[kMaxFaceTris];
    const int n = BoundaryFaceTriangles(m, emitter, t, local, ft);
    for (int k = 0; k < n; ++k) {
      FaceTriangleKeys(m, t, local, ft[k], keys + 3 * k);
      interior[k] = 0;
    }
    return n;
  }
  const int32_t t = emitter - m.num_boundary_faces;
  const int pattern = m.tet_pattern[t];
  const int n = PackedInteriorCount(*m.table, m.set, pattern);
  for (int k = 0; k < n; ++k) {
    TetTriangleKeys(m, t, PackedInteriorTri(*m.table, m.set, pattern, k), keys + 3 * k);
    interior[k] = 1;
  }
  return n;
}

/// Owner particle of a key.
SHARDMESH_HD int32_t KeyOwnerOf(const KeySpace& ks, int64_t key, const int32_t* tets, const int32_t* edges,
                                const int32_t* faces) {
  const KeyRef r = DecodeKey(ks, key);
  const int32_t* row = KeyRow(r, tets, edges, faces);
  return row ? row[r.slot] : int32_t(r.elem);
}

/// Rest point of a key (double). interior_bary: barycentric weights of the tet-interior point
/// (InteriorPointBary(0, ...), CaseTable.h), passed in so that this body keeps no copy of it.
SHARDMESH_HD Vec3d KeyRestPointOf(const KeySpace& ks, int64_t key, const double* X, const int32_t* tets,
                                  const int32_t* edges, const int32_t* faces, const float* cut_t,
                                  const double interior_bary[4]) {
  auto P = [X](int32_t i) { return Vec3d{X[3 * i], X[3 * i + 1], X[3 * i + 2]}; };
  const KeyRef r = DecodeKey(ks, key);
  const int32_t* row = KeyRow(r, tets, edges, faces);
  switch (r.kind) {
    case PointKind::Vertex: return P(int32_t(r.elem));
    case PointKind::EdgeCut: {
      const double t = cut_t ? double(cut_t[r.elem]) : 0.5;
      const Vec3d a = P(row[0]), b = P(row[1]);
      return a + t * (b - a);
    }
    case PointKind::FaceCut: return (1.0 / 3.0) * (P(row[0]) + P(row[1]) + P(row[2]));
    default: {
      Vec3d p{0, 0, 0};
      for (int k = 0; k < 4; ++k) p = p + interior_bary[k] * P(row[k]);
      return p;
    }
  }
}

}  // namespace shardmesh
