// shardmesh: kernel bodies of the topology step (vertex identities), shared by backends.
//
// A vertex identity is (rest point, owner). It is encoded as one 64-bit key in a fixed key
// space, so that identities from different tets and faces compare equal without a hash map:
//   P(i)            i                                   (particle i, owned by i)
//   C(e) @ side     N + 2e + side                       (side 0: owner edges[e][0], 1: [1])
//   F(f) @ k        N + 2E + 3f + k                     (owner faces[f][k])
//   T(t) @ owner    N + 2E + 3F + 4t + local owner      (tet-interior point, case 6 set 1)
// Dense vertex ids are assigned to keys append-only, in ascending key order within a frame,
// so every backend numbers vertices identically.
#pragma once

#include "core/cases/CaseTable.h"
#include "core/common/Device.h"
#include "core/common/Vec.h"

#include <cmath>
#include <cstdint>

namespace shardmesh {

struct KeySpace {
  int64_t N, E, F, T;
  SHARDMESH_HD int64_t size() const { return N + 2 * E + 3 * F + 4 * T; }
  SHARDMESH_HD int64_t particle(int64_t i) const { return i; }
  SHARDMESH_HD int64_t edge_cut(int64_t e, int side) const { return N + 2 * e + side; }
  SHARDMESH_HD int64_t face_cut(int64_t f, int k) const { return N + 2 * E + 3 * f + k; }
  SHARDMESH_HD int64_t interior(int64_t t, int local_owner) const { return N + 2 * E + 3 * F + 4 * t + local_owner; }
};

/// A key decoded: the kind of point, its element (particle i, edge e, face f or tet t) and its
/// slot in that element's row (edges[e][side], faces[f][k], tets[t][local owner]; a particle
/// 0), which is also the owner's place in the row. The one inverse of KeySpace's layout.
struct KeyRef {
  PointKind kind;
  int64_t elem;
  int slot;
};
SHARDMESH_HD KeyRef DecodeKey(const KeySpace& ks, int64_t key) {
  if (key < ks.N) return {PointKind::Vertex, key, 0};
  key -= ks.N;
  if (key < 2 * ks.E) return {PointKind::EdgeCut, key / 2, int(key % 2)};
  key -= 2 * ks.E;
  if (key < 3 * ks.F) return {PointKind::FaceCut, key / 3, int(key % 3)};
  key -= 3 * ks.F;
  return {PointKind::TetInterior, key / 4, int(key % 4)};
}
/// The row of particles a decoded key's point is made from (its element's: edges E x 2,
/// faces F x 3, tets T x 4, flattened) and, in *n where n is given, its length; null for a
/// particle (the point is particle r.elem itself).
SHARDMESH_HD const int32_t* KeyRow(const KeyRef& r, const int32_t* tets, const int32_t* edges, const int32_t* faces,
                                   int* n = nullptr) {
  const int32_t* row = nullptr;
  int len = 1;
  switch (r.kind) {
    case PointKind::EdgeCut: row = edges + 2 * r.elem, len = 2; break;
    case PointKind::FaceCut: row = faces + 3 * r.elem, len = 3; break;
    case PointKind::TetInterior: row = tets + 4 * r.elem, len = 4; break;
    default: break;
  }
  if (n) *n = len;
  return row;
}

/// Key of a tet-local point of tet t. tets: T x 4, tet_edges: T x 6, tet_faces: T x 4,
/// edges: E x 2, faces: F x 3 (flattened).
SHARDMESH_HD int64_t LocalPointKey(const KeySpace& ks, int32_t t, LocalPoint p, const int32_t* tets,
                                   const int32_t* tet_edges, const int32_t* tet_faces,
                                   const int32_t* edges, const int32_t* faces) {
  const int32_t g = tets[4 * t + p.owner];
  switch (p.kind) {
    case PointKind::Vertex:
      return ks.particle(tets[4 * t + p.index]);
    case PointKind::EdgeCut: {
      const int32_t e = tet_edges[6 * t + p.index];
      return ks.edge_cut(e, edges[2 * e + 1] == g ? 1 : 0);
    }
    case PointKind::FaceCut: {
      const int32_t f = tet_faces[4 * t + p.index];
      const int k = faces[3 * f] == g ? 0 : (faces[3 * f + 1] == g ? 1 : 2);
      return ks.face_cut(f, k);
    }
    default:
      return ks.interior(t, p.owner);
  }
}

}  // namespace shardmesh

namespace shardmesh {

// Rest normals. A vertex's rest normal is the normalised sum, over its triangles, of each
// triangle's area-weighted normal n = Cross(pb - pa, pc - pa) (|n| is the doubled area). The
// sums are kept in 64-bit fixed point: every term is scaled by 2^exp (exact: a power of two)
// and rounded to the nearest integer, and integers add exactly. So a vertex's sums do not
// depend on the order of their terms: the same for any thread count, on the CPU and the GPU
// (whose atomics add in any order), after an incremental update or a full recompute, and in a
// restored session. `exp` (RestNormalExponent) maps the longest possible term to about 2^40,
// far from overflow (2^63) for any number of triangles a vertex can have, and about 12 digits
// finer than the float normal.

/// The fixed-point exponent for a mesh whose longest edge is `max_edge`: every rest triangle
/// lies inside a tet, so its |n| is at most max_edge^2, which 2^exp scales to at most 2^40.
SHARDMESH_HD int RestNormalExponent(double max_edge) {
  if (!(max_edge > 0)) return 40;
  return 40 - 2 * int(std::ceil(std::log2(max_edge)));
}

/// Triangle (pa, pb, pc)'s terms of its corners' sums: n (3) and |n|, each times 2^exp,
/// rounded to the nearest integer (ties to even).
SHARDMESH_HD void RestNormalTerm(const Vec3d& pa, const Vec3d& pb, const Vec3d& pc, int exp, int64_t out[4]) {
  const Vec3d n = Cross(pb - pa, pc - pa);
  out[0] = int64_t(llrint(ldexp(n.x, exp)));
  out[1] = int64_t(llrint(ldexp(n.y, exp)));
  out[2] = int64_t(llrint(ldexp(n.z, exp)));
  out[3] = int64_t(llrint(ldexp(Norm(n), exp)));
}

/// A vertex's rest normal from its fixed-point sums: `acc` (3), the doubled areas `area` and
/// the triangle count `count`. Where the sum cancels (the two sides of a crack sheet through
/// the vertex, or no triangle left) the normal is not defined and is zero, on every backend
/// alike, rather than a direction made of rounding noise.
SHARDMESH_HD void FinishRestNormal(const int64_t acc[3], int64_t area, int64_t count, float out[3]) {
  const double a[3] = {double(acc[0]), double(acc[1]), double(acc[2])};
  const double l = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  const bool ok = count > 0 && l > 1e-9 * double(area) && l > 0;
  for (int k = 0; k < 3; ++k) out[k] = ok ? float(a[k] / l) : 0.f;
}

}  // namespace shardmesh
