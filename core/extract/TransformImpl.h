// shardmesh: kernel bodies of the transform step, shared by the CPU (OpenMP) and CUDA
// backends. Plain functions over raw arrays; see core/common/Device.h.
//
// Per-particle rotation (paper Sect. 3.4; spec section 6): R_i maximises
//   sum_j tr(R^T (x_j - x_i)(X_j - X_i)^T)  over the intact bonds j of i, det R = +1,
// i.e. R_i is the rotational part of the covariance A_i = sum_j (x_j - x_i)(X_j - X_i)^T.
// It is extracted by the warm-started iteration of
//   M. Mueller, J. Bender, N. Chentanez, M. Macklin, "A robust method to extract the
//   rotational part of deformations", MIG 2016,
// starting from the particle's previous rotation. The iteration never produces a
// reflection (it works on unit quaternions), and where A is rank deficient (one neighbour,
// collinear neighbours) it leaves the rotation about the free axis where the previous frame
// had it: the rotation closest to the previous one, so nothing flickers.
#pragma once

#include "core/common/Device.h"
#include "core/common/Vec.h"

#include <cstdint>

namespace shardmesh {

/// Unit quaternion (w, x, y, z).
struct Quatf {
  float w, x, y, z;
};

SHARDMESH_HD Quatf QuatMul(Quatf a, Quatf b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

SHARDMESH_HD Quatf QuatNormalize(Quatf q) {
  const float n = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  if (!(n > 0.f)) return {1.f, 0.f, 0.f, 0.f};
  const float s = 1.f / n;
  return {q.w * s, q.x * s, q.y * s, q.z * s};
}

SHARDMESH_HD Mat3f QuatToMat(Quatf q) {
  const float w = q.w, x = q.x, y = q.y, z = q.z;
  return {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
           2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
           2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
}

/// Rotational part of A (row-major 3x3, float or double), warm-started from q.
/// A is normalised first, so the result does not depend on its scale.
template <class T>
SHARDMESH_HD Quatf ExtractRotation(const Mat3T<T>& A_in, Quatf q, int max_iter = 64) {
  T s = 0;
  for (int k = 0; k < 9; ++k) s += A_in.m[k] * A_in.m[k];
  if (!(s > T(0))) return q;
  const T inv = T(1) / std::sqrt(s);
  double A[9];
  for (int k = 0; k < 9; ++k) A[k] = double(A_in.m[k] * inv);
  double qw = q.w, qx = q.x, qy = q.y, qz = q.z;
  for (int it = 0; it < max_iter; ++it) {
    // R columns from q
    const double R[9] = {1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy),
                         2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx),
                         2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)};
    double ox = 0, oy = 0, oz = 0, d = 0;
    for (int c = 0; c < 3; ++c) {
      const double rx = R[c], ry = R[3 + c], rz = R[6 + c];
      const double ax = A[c], ay = A[3 + c], az = A[6 + c];
      ox += ry * az - rz * ay;
      oy += rz * ax - rx * az;
      oz += rx * ay - ry * ax;
      d += rx * ax + ry * ay + rz * az;
    }
    const double den = (d < 0 ? -d : d) + 1e-9;
    ox /= den; oy /= den; oz /= den;
    const double w = std::sqrt(ox * ox + oy * oy + oz * oz);
    if (w < 1e-9) break;
    const double h = 0.5 * w, sh = std::sin(h) / w;
    const double dw = std::cos(h), dx = ox * sh, dy = oy * sh, dz = oz * sh;
    const double nw = dw * qw - dx * qx - dy * qy - dz * qz;
    const double nx = dw * qx + dx * qw + dy * qz - dz * qy;
    const double ny = dw * qy - dx * qz + dy * qw + dz * qx;
    const double nz = dw * qz + dx * qy - dy * qx + dz * qw;
    const double n = std::sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
    qw = nw / n; qx = nx / n; qy = ny / n; qz = nz / n;
  }
  // Canonical sign (w >= 0) so that equal rotations compare equal.
  if (qw < 0) { qw = -qw; qx = -qx; qy = -qy; qz = -qz; }
  return {float(qw), float(qx), float(qy), float(qz)};
}

/// Per-particle fit of particle i over its intact bonds (CSR bond_off/bond_nbr/bond_id,
/// bond_broken per bond). X rest (double, N x 3), x world (float, N x 3). Returns the new
/// rotation; with no intact bond it returns `prev` unchanged (spec section 6).
SHARDMESH_HD Quatf FitParticleRotation(int32_t i, const int32_t* bond_off, const int32_t* bond_nbr,
                                       const int32_t* bond_id, const uint8_t* bond_broken,
                                       const double* X, const float* x, Quatf prev) {
  double A[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  int n = 0;
  const float xi0 = x[3 * i], xi1 = x[3 * i + 1], xi2 = x[3 * i + 2];
  const double Xi0 = X[3 * i], Xi1 = X[3 * i + 1], Xi2 = X[3 * i + 2];
  for (int32_t k = bond_off[i]; k < bond_off[i + 1]; ++k) {
    if (bond_broken[bond_id[k]]) continue;
    const int32_t j = bond_nbr[k];
    const double q0 = double(x[3 * j] - xi0), q1 = double(x[3 * j + 1] - xi1), q2 = double(x[3 * j + 2] - xi2);
    const double p0 = X[3 * j] - Xi0, p1 = X[3 * j + 1] - Xi1, p2 = X[3 * j + 2] - Xi2;
    A[0] += q0 * p0; A[1] += q0 * p1; A[2] += q0 * p2;
    A[3] += q1 * p0; A[4] += q1 * p1; A[5] += q1 * p2;
    A[6] += q2 * p0; A[7] += q2 * p1; A[8] += q2 * p2;
    ++n;
  }
  if (n == 0) return prev;
  Mat3d M;
  for (int k = 0; k < 9; ++k) M.m[k] = A[k];
  return ExtractRotation(M, prev);
}

/// World position and normal of vertex v: x = R_owner d_v + w_owner, where d_v is the rest
/// offset p_rest - X_owner (float, V x 3) and w_owner the world position the owner's
/// transform gives the owner's rest position (x_owner for the per-particle method).
/// Working relative to the owner keeps float32 accurate far from the origin.
SHARDMESH_HD void TransformVertex(int32_t v, const int32_t* owner, const float* offset,
                                  const float* rest_normal, const Quatf* rot, const float* anchor,
                                  float* out_pos, float* out_nrm) {
  const int32_t o = owner[v];
  const Mat3f R = QuatToMat(rot[o]);
  const Vec3f d{offset[3 * v], offset[3 * v + 1], offset[3 * v + 2]};
  const Vec3f n{rest_normal[3 * v], rest_normal[3 * v + 1], rest_normal[3 * v + 2]};
  const Vec3f p = R * d;
  const Vec3f rn = R * n;
  out_pos[3 * v] = p.x + anchor[3 * o];
  out_pos[3 * v + 1] = p.y + anchor[3 * o + 1];
  out_pos[3 * v + 2] = p.z + anchor[3 * o + 2];
  out_nrm[3 * v] = rn.x;
  out_nrm[3 * v + 1] = rn.y;
  out_nrm[3 * v + 2] = rn.z;
}

}  // namespace shardmesh
