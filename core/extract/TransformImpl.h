// shardmesh: kernel bodies of the transform step, shared by the CPU (OpenMP) and CUDA
// backends. Plain functions over raw arrays; see core/common/Device.h.
//
// Per-particle rotation (paper Sect. 3.4; spec section 6): R_i maximises
//   sum_j tr(R^T (x_j - x_i)(X_j - X_i)^T)  over the intact bonds j of i, det R = +1,
// i.e. R_i is the rotational part of the covariance A_i = sum_j (x_j - x_i)(X_j - X_i)^T.
// It is extracted warm-started from the previous rotation, with Horn's closed form as the
// arbiter (see ExtractRotation). It is
// never a reflection, and where A is rank deficient (one neighbour, collinear neighbours) the
// rotation about the free axis stays where the previous frame had it: of all best fits, the
// one closest to the previous rotation (the role the warm start plays in Mueller, Bender,
// Chentanez, Macklin, "A robust method to extract the rotational part of deformations",
// MIG 2016), so nothing flickers.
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

/// A (row-major 3x3) scaled to unit Frobenius norm, in double; false when A = 0.
template <class T>
SHARDMESH_HD bool NormalizedCovariance(const Mat3T<T>& A_in, double A[9]) {
  double s = 0;
  for (int k = 0; k < 9; ++k) s += double(A_in.m[k]) * double(A_in.m[k]);
  if (!(s > 0.0)) return false;
  const double inv = 1.0 / std::sqrt(s);
  for (int k = 0; k < 9; ++k) A[k] = double(A_in.m[k]) * inv;
  return true;
}

/// Rotational part of A = sum_j b_j a_j^T (row-major 3x3): the rotation R maximising
/// sum_j b_j . R a_j, by the quaternion method of B. K. P. Horn, "Closed-form solution of
/// absolute orientation using unit quaternions", JOSA A 4(4), 1987: the unit eigenvector of
/// the largest eigenvalue of a symmetric 4x4 matrix (Jacobi sweeps, double precision). Never
/// a reflection. Where the largest eigenvalue is repeated (A rank deficient: one neighbour,
/// collinear neighbours) every rotation in that eigenspace fits equally well, and the one
/// closest to `prev` is taken (prev projected onto the eigenspace); A is normalised (NormalizedCovariance).
SHARDMESH_HD Quatf HornRotation(const double A[9], Quatf prev) {
  // S = A^T (S_ab = sum a_a b_b).
  double S[3][3];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) S[r][c] = A[3 * c + r];
  double N[4][4] = {
      {S[0][0] + S[1][1] + S[2][2], S[1][2] - S[2][1], S[2][0] - S[0][2], S[0][1] - S[1][0]},
      {S[1][2] - S[2][1], S[0][0] - S[1][1] - S[2][2], S[0][1] + S[1][0], S[2][0] + S[0][2]},
      {S[2][0] - S[0][2], S[0][1] + S[1][0], -S[0][0] + S[1][1] - S[2][2], S[1][2] + S[2][1]},
      {S[0][1] - S[1][0], S[2][0] + S[0][2], S[1][2] + S[2][1], -S[0][0] - S[1][1] + S[2][2]}};
  double V[4][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}};
  for (int sweep = 0; sweep < 32; ++sweep) {
    double off = 0;
    for (int p = 0; p < 4; ++p)
      for (int q = p + 1; q < 4; ++q) off += N[p][q] * N[p][q];
    if (off < 1e-30) break;
    for (int p = 0; p < 4; ++p)
      for (int q = p + 1; q < 4; ++q) {
        if (N[p][q] == 0.0) continue;
        const double theta = (N[q][q] - N[p][p]) / (2 * N[p][q]);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::fabs(theta) + std::sqrt(theta * theta + 1));
        const double c = 1 / std::sqrt(t * t + 1), sn = t * c;
        for (int k = 0; k < 4; ++k) {  // N <- N J (columns p, q)
          const double a = N[k][p], b = N[k][q];
          N[k][p] = c * a - sn * b;
          N[k][q] = sn * a + c * b;
        }
        for (int k = 0; k < 4; ++k) {  // N <- J^T N (rows p, q)
          const double a = N[p][k], b = N[q][k];
          N[p][k] = c * a - sn * b;
          N[q][k] = sn * a + c * b;
        }
        for (int k = 0; k < 4; ++k) {  // V <- V J
          const double a = V[k][p], b = V[k][q];
          V[k][p] = c * a - sn * b;
          V[k][q] = sn * a + c * b;
        }
      }
  }
  double lmax = N[0][0];
  for (int k = 1; k < 4; ++k) lmax = N[k][k] > lmax ? N[k][k] : lmax;
  // Eigenvalues of N lie in [-1, 1] after the normalisation; a gap below 1e-7 is a tie.
  const double tol = 1e-7;
  const double pv[4] = {prev.w, prev.x, prev.y, prev.z};
  double q[4] = {0, 0, 0, 0};
  int best = 0;
  for (int k = 0; k < 4; ++k) {
    if (N[k][k] > N[best][best]) best = k;
    if (N[k][k] < lmax - tol) continue;
    double d = 0;
    for (int r = 0; r < 4; ++r) d += V[r][k] * pv[r];
    for (int r = 0; r < 4; ++r) q[r] += d * V[r][k];
  }
  double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (n < 1e-6) {  // prev orthogonal to the optimal set: any member fits, take the top one
    for (int r = 0; r < 4; ++r) q[r] = V[r][best];
    n = 1;
  }
  if (q[0] < 0) n = -n;  // canonical sign, w >= 0
  return {float(q[0] / n), float(q[1] / n), float(q[2] / n), float(q[3] / n)};
}

/// Rotational part of A = sum_j b_j a_j^T, warm-started from `prev`: a few iterations of
/// Mueller, Bender, Chentanez, Macklin, "A robust method to extract the rotational part of
/// deformations" (MIG 2016), which converge in one or two steps when the rotation changed
/// little since the last frame; the result is accepted only if it is the global optimum
/// (R^T A symmetric with lambda_2 + lambda_3 >= 0, so no half-turn improves it). Otherwise, and
/// for large changes, the closed form HornRotation decides. Both keep the free rotation of a
/// rank-deficient A where `prev` had it.
template <class T>
SHARDMESH_HD Quatf ExtractRotation(const Mat3T<T>& A_in, Quatf prev) {
  double A[9];
  if (!NormalizedCovariance(A_in, A)) return prev;
  double qw = prev.w, qx = prev.x, qy = prev.y, qz = prev.z;
  {
    const double n = std::sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
    qw /= n; qx /= n; qy /= n; qz /= n;
  }
  bool converged = false;
  double R[9];
  for (int it = 0; it < 6; ++it) {
    R[0] = 1 - 2 * (qy * qy + qz * qz); R[1] = 2 * (qx * qy - qw * qz); R[2] = 2 * (qx * qz + qw * qy);
    R[3] = 2 * (qx * qy + qw * qz); R[4] = 1 - 2 * (qx * qx + qz * qz); R[5] = 2 * (qy * qz - qw * qx);
    R[6] = 2 * (qx * qz - qw * qy); R[7] = 2 * (qy * qz + qw * qx); R[8] = 1 - 2 * (qx * qx + qy * qy);
    double ox = 0, oy = 0, oz = 0, d = 0;
    for (int c = 0; c < 3; ++c) {
      const double rx = R[c], ry = R[3 + c], rz = R[6 + c];
      const double ax = A[c], ay = A[3 + c], az = A[6 + c];
      ox += ry * az - rz * ay;
      oy += rz * ax - rx * az;
      oz += rx * ay - ry * ax;
      d += rx * ax + ry * ay + rz * az;
    }
    if (!(d > 1e-3)) break;  // far from the optimum: leave it to the closed form
    ox /= d; oy /= d; oz /= d;
    const double w = std::sqrt(ox * ox + oy * oy + oz * oz);
    if (w < 1e-9) { converged = true; break; }
    // Step by the unit quaternion (1, omega/2)/|.|: a rotation by 2 atan(|omega|/2) about
    // omega, which has the same fixed points as the exact angle |omega| and needs no trig.
    const double ch = 1.0 / std::sqrt(1.0 + 0.25 * w * w), sh = 0.5 * ch;
    const double dx = ox * sh, dy = oy * sh, dz = oz * sh;
    const double nw = ch * qw - dx * qx - dy * qy - dz * qz;
    const double nx = ch * qx + dx * qw + dy * qz - dz * qy;
    const double ny = ch * qy - dx * qz + dy * qw + dz * qx;
    const double nz = ch * qz + dx * qy - dy * qx + dz * qw;
    const double n = std::sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
    qw = nw / n; qx = nx / n; qy = ny / n; qz = nz / n;
  }
  if (converged) {
    // M = R^T A; optimal iff lambda_2 + lambda_3 = tr M - lambda_max(M) >= 0.
    double M[9];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) M[3 * r + c] = R[r] * A[c] + R[3 + r] * A[3 + c] + R[6 + r] * A[6 + c];
    // lambda_2 + lambda_3 >= 0 for all pairs  <=>  P = tr(M) I - M is positive semi-definite
    // (its eigenvalues are the pair sums): check P's principal minors, no eigenvalues needed.
    const double tr = M[0] + M[4] + M[8];
    const double p01 = 0.5 * (M[1] + M[3]), p02 = 0.5 * (M[2] + M[6]), p12 = 0.5 * (M[5] + M[7]);
    const double a = tr - M[0], b = tr - M[4], c = tr - M[8], eps = -1e-9;
    const double m01 = a * b - p01 * p01, m02 = a * c - p02 * p02, m12 = b * c - p12 * p12;
    // det of P = [[a, -p01, -p02], [-p01, b, -p12], [-p02, -p12, c]]
    const double dP = a * (b * c - p12 * p12) - b * p02 * p02 - c * p01 * p01 - 2 * p01 * p02 * p12;
    if (a >= eps && b >= eps && c >= eps && m01 >= eps && m02 >= eps && m12 >= eps && dP >= eps) {
      if (qw < 0) { qw = -qw; qx = -qx; qy = -qy; qz = -qz; }
      return {float(qw), float(qx), float(qy), float(qz)};
    }
  }
  return HornRotation(A, prev);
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
