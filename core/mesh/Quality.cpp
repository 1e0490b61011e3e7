// shardmesh: rest-mesh quality figures (see Quality.h).
#include "core/mesh/Quality.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace shardmesh {

std::array<double, 6> DihedralAngles(Vec3d a, Vec3d b, Vec3d c, Vec3d d) {
  const Vec3d p[4] = {a, b, c, d};
  // n[k]: normal of the face opposite vertex k, pointing away from vertex k.
  Vec3d n[4];
  for (int k = 0; k < 4; ++k) {
    const Vec3d u = p[(k + 1) % 4], v = p[(k + 2) % 4], w = p[(k + 3) % 4];
    Vec3d nk = Cross(v - u, w - u);
    if (Dot(nk, p[k] - u) > 0) nk = -1.0 * nk;
    n[k] = nk;
  }
  std::array<double, 6> out;
  for (int e = 0; e < 6; ++e) {
    // The faces through edge (i, j) are those opposite the two other vertices.
    int other[2], m = 0;
    for (int k = 0; k < 4; ++k)
      if (k != kTetEdgeVerts[e][0] && k != kTetEdgeVerts[e][1]) other[m++] = k;
    const Vec3d n0 = n[other[0]], n1 = n[other[1]];
    const double cosang = Dot(n0, n1) / (Norm(n0) * Norm(n1));
    out[size_t(e)] = M_PI - std::acos(std::clamp(cosang, -1.0, 1.0));
  }
  return out;
}

MeshQuality ComputeQuality(const RestMesh& m, double sliver_degrees) {
  MeshQuality q;
  q.particles = m.num_particles();
  q.tets = m.num_tets();
  q.edges = m.num_edges();
  q.faces = m.num_faces();
  q.bonds = m.num_bonds();
  q.sliver_degrees = sliver_degrees;
  for (uint8_t b : m.face_boundary) q.boundary_faces += b;
  for (int64_t i = 0; i < q.particles; ++i)
    if (m.adj_offsets[size_t(i + 1)] == m.adj_offsets[size_t(i)]) ++q.unreferenced_particles;
  if (!m.X.empty()) {
    q.lo = q.hi = m.X[0];
    for (const Vec3d& p : m.X)
      for (int c = 0; c < 3; ++c) {
        q.lo[c] = std::min(q.lo[c], p[c]);
        q.hi[c] = std::max(q.hi[c], p[c]);
      }
  }
  const double inf = std::numeric_limits<double>::infinity();
  double vol = 0, vmin = inf, vmax = -inf, dmin = inf, dmax = -inf;
  int64_t slivers = 0;
  const double sliver_rad = sliver_degrees * M_PI / 180.0;
  const int64_t T = q.tets;
#pragma omp parallel for reduction(+ : vol, slivers) reduction(min : vmin, dmin) reduction(max : vmax, dmax) if (T > 16384)
  for (int64_t t = 0; t < T; ++t) {
    const Tet& k = m.tets[size_t(t)];
    const Vec3d a = m.X[size_t(k[0])], b = m.X[size_t(k[1])], c = m.X[size_t(k[2])], d = m.X[size_t(k[3])];
    const double v = Det(a, b, c, d) / 6.0;
    vol += v;
    vmin = std::min(vmin, v);
    vmax = std::max(vmax, v);
    const auto ang = DihedralAngles(a, b, c, d);
    const double lo = *std::min_element(ang.begin(), ang.end()), hi = *std::max_element(ang.begin(), ang.end());
    dmin = std::min(dmin, lo);
    dmax = std::max(dmax, hi);
    if (lo < sliver_rad) ++slivers;
  }
  q.volume = vol;
  q.min_tet_volume = T ? vmin : 0;
  q.max_tet_volume = T ? vmax : 0;
  q.min_dihedral_deg = T ? dmin * 180.0 / M_PI : 0;
  q.max_dihedral_deg = T ? dmax * 180.0 / M_PI : 0;
  q.slivers = slivers;
  const int64_t E = q.edges;
  double s = 0, emin = inf, emax = 0;
#pragma omp parallel for reduction(+ : s) reduction(min : emin) reduction(max : emax) if (E > 16384)
  for (int64_t e = 0; e < E; ++e) {
    const double l = Norm(m.X[size_t(m.edges[size_t(e)][1])] - m.X[size_t(m.edges[size_t(e)][0])]);
    s += l;
    emin = std::min(emin, l);
    emax = std::max(emax, l);
  }
  q.mean_edge = E ? s / double(E) : 0;
  q.min_edge = E ? emin : 0;
  q.max_edge = emax;
  return q;
}

}  // namespace shardmesh
