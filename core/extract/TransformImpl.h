// shardmesh: kernel bodies of the transform step, shared by the CPU (OpenMP) and CUDA
// backends. Plain functions over raw arrays; see core/common/Device.h.
//
// Per-particle rotation (paper Sect. 3.4; spec section 6): R_i maximises
//   sum_j tr(R^T (x_j - x_i)(X_j - X_i)^T)  over the intact bonds j of i, det R = +1,
// i.e. R_i is the rotational part of the covariance A_i = sum_j (x_j - x_i)(X_j - X_i)^T.
// It is found by Newton steps warm-started from the previous rotation, with Horn's closed
// form as the arbiter (see ExtractRotation). It is never a reflection, and where A is rank
// deficient (one neighbour, collinear neighbours) the rotation about the free axis stays where
// the previous frame had it: of all best fits, the one closest to the previous rotation (the
// role the warm start plays in Mueller, Bender, Chentanez, Macklin, "A robust method to
// extract the rotational part of deformations", MIG 2016), so nothing flickers.
#pragma once

#include "core/common/Device.h"
#include "core/common/Vec.h"

#include <cstdint>
#include <cstring>
#include <type_traits>
#if !defined(__CUDACC__) && defined(__x86_64__)
#include <emmintrin.h>
#endif

namespace shardmesh {

/// Unit quaternion (w, x, y, z). 16-byte aligned, so that a GPU thread reads one in a single
/// vector load (a gathered owner's rotation: one L1 request instead of four).
struct alignas(16) Quatf {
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

/// Rotational part of A = sum_j b_j a_j^T, warm-started from `prev`: Newton's method for
/// the maximum of f(R) = tr(R^T A) over SO(3), in the world frame, R <- exp([w]x) R with
///   w = W^-1 g,  g = sum_c r_c x a_c (the gradient; r_c, a_c the columns of R and A),
///   W = tr(R^T A) I - sym(R A^T)  (minus the Hessian of f).
/// Mueller, Bender, Chentanez, Macklin, "A robust method to extract the rotational part of
/// deformations" (MIG 2016) take the same gradient with W ~ tr(R^T A) I, which only removes
/// about two thirds of the error per step for a well-spread neighbourhood (so from a rotation
/// a few hundredths of a radian old it needs about 15 steps); the true Hessian converges
/// quadratically, in two or three steps from the previous frame's rotation. The step is the
/// unit quaternion (1, w/2)/|.|: a rotation by 2 atan(|w|/2) about w, the same fixed points as
/// the exact angle |w| and no trig.
/// The result is accepted when the error left after a step, about |w|^2 / lambda_min(W) (Newton's
/// quadratic bound; the Hessian changes at a rate of order |A| = 1), is below 1e-8 rad, under the
/// 6e-8 resolution of the float32 result, and W is well positive definite there (smallest
/// eigenvalue > kNewtonMinCurvature, bounded from below by det W / (tr W / 2)^2; every step must
/// pass the same test). W = R P R^T with P = tr(M) I - M, M = R^T A, whose eigenvalues are the pair
/// sums lambda_i + lambda_j of the symmetric M, so W positive definite where g = 0 is the global
/// optimum (no half-turn improves it; f is Horn's Rayleigh quotient on unit quaternions, whose only
/// local maxima are global). Otherwise (far from the optimum, more than about 90 degrees in a
/// frame, or a rank-deficient or nearly rank-deficient A: one neighbour, collinear neighbours) the
/// closed form HornRotation decides, which keeps the free rotation of a rank-deficient A where
/// `prev` had it.
constexpr double kNewtonMinCurvature = 1e-4;  ///< on the normalised A (eigenvalues of W in [0, 2])
constexpr int kNewtonMinSteps = 2;  ///< steps always taken (NewtonBatch runs them in lockstep)
constexpr int kNewtonMaxSteps = 8;

SHARDMESH_HD double Sqrt(double v) { return std::sqrt(v); }

#if !defined(__CUDACC__)
// The CPU's lanes for NewtonBatch: kNewtonLanes doubles in a GCC/Clang vector (two SSE2
// registers in the portable x86-64 build, one in the AVX build of the fit, FitBatchAvx in
// Transform.cpp: independent fits side by side hide the latency of the step's division and
// square root).
constexpr int kNewtonLanes = 4;
typedef double NewtonLanes __attribute__((vector_size(8 * kNewtonLanes)));
typedef int64_t NewtonMask __attribute__((vector_size(8 * kNewtonLanes)));
inline NewtonLanes Sqrt(NewtonLanes v) {
#if defined(__x86_64__)
  // The correctly rounded square root of each lane, as std::sqrt (no errno path: the
  // arguments here are >= 1), two lanes an instruction.
  for (int l = 0; l < kNewtonLanes; l += 2) {
    const __m128d r = _mm_sqrt_pd(_mm_set_pd(v[l + 1], v[l]));
    v[l] = _mm_cvtsd_f64(r);
    v[l + 1] = _mm_cvtsd_f64(_mm_unpackhi_pd(r, r));
  }
#else
  for (int l = 0; l < kNewtonLanes; ++l) v[l] = std::sqrt(v[l]);
#endif
  return v;
}
#endif

/// One Newton step of ExtractRotation on the normalised A (row-major) from the unit quaternion
/// q (w, x, y, z; updated in place, left unit). Returns whether W was well positive definite at
/// the start (if not, q is meaningless and the caller falls back to HornRotation); *converged:
/// the error left after the step is below 1e-8 rad. Free of branches: T is double, or on the
/// CPU a vector of doubles (NewtonBatch: lanes of independent fits; the flags are then masks).
template <class T, class Mask>
SHARDMESH_HD Mask NewtonRotationStep(const T A[9], T q[4], Mask* converged) {
  const T qw = q[0], qx = q[1], qy = q[2], qz = q[3];
  T R[9];
  R[0] = 1.0 - 2.0 * (qy * qy + qz * qz); R[1] = 2.0 * (qx * qy - qw * qz); R[2] = 2.0 * (qx * qz + qw * qy);
  R[3] = 2.0 * (qx * qy + qw * qz); R[4] = 1.0 - 2.0 * (qx * qx + qz * qz); R[5] = 2.0 * (qy * qz - qw * qx);
  R[6] = 2.0 * (qx * qz - qw * qy); R[7] = 2.0 * (qy * qz + qw * qx); R[8] = 1.0 - 2.0 * (qx * qx + qy * qy);
  // g = sum_c r_c x a_c, d = tr(R^T A), B = R A^T = sum_c r_c a_c^T.
  T gx = 0.0 * qw, gy = gx, gz = gx, d = gx;
  T B00 = gx, B11 = gx, B22 = gx, B01 = gx, B02 = gx, B12 = gx;  // symmetric part of B
  for (int c = 0; c < 3; ++c) {
    const T rx = R[c], ry = R[3 + c], rz = R[6 + c];
    const T ax = A[c], ay = A[3 + c], az = A[6 + c];
    gx += ry * az - rz * ay;
    gy += rz * ax - rx * az;
    gz += rx * ay - ry * ax;
    d += rx * ax + ry * ay + rz * az;
    B00 += rx * ax; B11 += ry * ay; B22 += rz * az;
    B01 += 0.5 * (rx * ay + ry * ax);
    B02 += 0.5 * (rx * az + rz * ax);
    B12 += 0.5 * (ry * az + rz * ay);
  }
  // W = d I - sym(B), positive definite iff its leading minors are (Sylvester); solved by
  // its adjugate (one division: the step is latency bound).
  const T a = d - B00, b = d - B11, c = d - B22, e = -B01, f = -B02, h = -B12;
  const T C00 = b * c - h * h, C01 = f * h - e * c, C02 = e * h - b * f;
  const T C11 = a * c - f * f, C12 = e * f - a * h, C22 = a * b - e * e;
  const T det = a * C00 + e * C01 + f * C02;
  const T half_tr = 0.5 * (a + b + c);
  // lambda_min >= det / (lambda_1 lambda_2) >= det / (tr W / 2)^2.
  const Mask ok = (a > 0.0) & (C22 > 0.0) & (det > kNewtonMinCurvature * half_tr * half_tr);
  const T inv = 1.0 / det;
  const T wx = (C00 * gx + C01 * gy + C02 * gz) * inv;
  const T wy = (C01 * gx + C11 * gy + C12 * gz) * inv;
  const T wz = (C02 * gx + C12 * gy + C22 * gz) * inv;
  const T w2 = wx * wx + wy * wy + wz * wz;
  // q <- (1, w/2) q / |(1, w/2)| (|(1, w/2) q| = |(1, w/2)| for a unit q: the scale does not
  // wait for the product).
  const T dx = 0.5 * wx, dy = 0.5 * wy, dz = 0.5 * wz;
  const T s = 1.0 / Sqrt(1.0 + 0.25 * w2);
  q[0] = (qw - dx * qx - dy * qy - dz * qz) * s;
  q[1] = (qx + dx * qw + dy * qz - dz * qy) * s;
  q[2] = (qy - dx * qz + dy * qw + dz * qx) * s;
  q[3] = (qz + dx * qy - dy * qx + dz * qw) * s;
  // Converged: the error left after this step, about |w|^2 / lambda_min, is below 1e-8.
  *converged = w2 * half_tr * half_tr < 1e-8 * det;
  return ok;
}

/// The unit quaternion of q (double) as float, with the canonical sign w >= 0.
SHARDMESH_HD Quatf CanonicalQuat(const double q[4]) {
  const double sg = q[0] < 0 ? -1.0 : 1.0;
  return {float(sg * q[0]), float(sg * q[1]), float(sg * q[2]), float(sg * q[3])};
}

/// ExtractRotation's Newton iteration from step `first` on, at q (after `first` steps from
/// prev); HornRotation where a step is not well posed or kNewtonMaxSteps do not converge.
SHARDMESH_HD Quatf NewtonFrom(const double A[9], double q[4], int first, Quatf prev) {
  for (int it = first; it < kNewtonMaxSteps; ++it) {
    bool converged = false;
    if (!NewtonRotationStep(A, q, &converged)) break;
    if (converged && it + 1 >= kNewtonMinSteps) return CanonicalQuat(q);
  }
  return HornRotation(A, prev);
}

/// The unit quaternion prev in double.
SHARDMESH_HD void StartQuat(Quatf prev, double q[4]) {
  const double n = std::sqrt(double(prev.w) * prev.w + double(prev.x) * prev.x + double(prev.y) * prev.y +
                             double(prev.z) * prev.z);
  q[0] = prev.w / n; q[1] = prev.x / n; q[2] = prev.y / n; q[3] = prev.z / n;
}

/// ExtractRotation's first kNewtonMinSteps steps on the normalised A from prev, alone (the
/// scalar form of NewtonBatch's lockstep steps): true and *out the result where they converge,
/// which is then ExtractRotation's bit for bit; false where the fit needs more steps or Horn's
/// closed form (ExtractRotation from the start gives its result), *out untouched. The CUDA
/// fit runs this in its main kernel and defers the rest to a second, small one.
SHARDMESH_HD bool NewtonFirstSteps(const double A[9], Quatf prev, Quatf* out) {
  double q[4];
  StartQuat(prev, q);
  bool ok = true, converged = false;
  for (int it = 0; it < kNewtonMinSteps; ++it) ok = NewtonRotationStep(A, q, &converged) && ok;
  if (!(ok && converged)) return false;
  *out = CanonicalQuat(q);
  return true;
}

template <class T>
SHARDMESH_HD Quatf ExtractRotation(const Mat3T<T>& A_in, Quatf prev) {
  double A[9];
  if (!NormalizedCovariance(A_in, A)) return prev;
  double q[4];
  StartQuat(prev, q);
  return NewtonFrom(A, q, 0, prev);
}

#if !defined(__CUDACC__)
/// ExtractRotation for n independent fits at once (CPU), kNewtonLanes at a time: the first
/// kNewtonMinSteps steps of the lanes run in lockstep in vector registers, then each fit that
/// needs more steps, or Horn, goes on alone; the result is ExtractRotation's for each, bit for
/// bit. A: n normalised covariances; valid[l] false: fit l had no usable covariance
/// (NormalizedCovariance false) and rot[l] is left as it is; rot holds the previous rotations
/// on entry.
inline void NewtonBatch(int n, const double (*A)[9], const bool* valid, Quatf* rot) {
  for (int l0 = 0; l0 < n; l0 += kNewtonLanes) {
    NewtonLanes a[9], q[4];
    for (int l = 0; l < kNewtonLanes; ++l) {  // lanes past n or without a fit: the identity
      const int i = l0 + l;
      const bool use = i < n && valid[i];
      double ql[4] = {1, 0, 0, 0};
      if (use) StartQuat(rot[i], ql);
      for (int k = 0; k < 4; ++k) q[k][l] = ql[k];
      for (int k = 0; k < 9; ++k) a[k][l] = use ? A[i][k] : double(k % 4 == 0);
    }
    NewtonMask ok = a[0] == a[0], conv = ok;  // all set
    for (int it = 0; it < kNewtonMinSteps; ++it) ok &= NewtonRotationStep(a, q, &conv);
    for (int l = 0; l < kNewtonLanes && l0 + l < n; ++l) {
      const int i = l0 + l;
      if (!valid[i]) continue;
      double ql[4] = {q[0][l], q[1][l], q[2][l], q[3][l]};
      if (!ok[l]) rot[i] = HornRotation(A[i], rot[i]);
      else if (conv[l]) rot[i] = CanonicalQuat(ql);
      else rot[i] = NewtonFrom(A[i], ql, kNewtonMinSteps, rot[i]);
    }
  }
}
#endif

/// Four floats: a row of the fit's rest positions (RestRows) or of a covariance (padded to 4).
/// The portable form; the CPU's batch holds them in a vector register instead (CovarianceRow).
struct Row4 {
  float v[4];
};
SHARDMESH_HD Row4 operator-(Row4 a, Row4 b) { return {{a.v[0] - b.v[0], a.v[1] - b.v[1], a.v[2] - b.v[2], a.v[3] - b.v[3]}}; }
SHARDMESH_HD Row4 operator*(float s, Row4 a) { return {{s * a.v[0], s * a.v[1], s * a.v[2], s * a.v[3]}}; }
SHARDMESH_HD Row4 operator+(Row4 a, Row4 b) { return {{a.v[0] + b.v[0], a.v[1] + b.v[1], a.v[2] + b.v[2], a.v[3] + b.v[3]}}; }
SHARDMESH_HD Row4& operator+=(Row4& a, Row4 b) {
  for (int c = 0; c < 4; ++c) a.v[c] += b.v[c];
  return a;
}
SHARDMESH_HD float RowAt(const Row4& a, int c) { return a.v[c]; }

#if !defined(__CUDACC__)
/// The CPU's Row for ParticleCovarianceOver: 4 floats in one SSE register.
typedef float CovarianceRow __attribute__((vector_size(16)));
inline float RowAt(const CovarianceRow& a, int c) { return a[c]; }
#endif

/// One row from p, which is 16-byte aligned (a row of an N x 4 array). A GPU thread reads a Row4
/// in one vector load; memcpy there would be compiled to byte loads (p's alignment is unknown to
/// it): twelve L1 requests a neighbour instead of one.
template <class Row>
SHARDMESH_HD Row LoadRow(const float* p) {
#if defined(__CUDA_ARCH__)
  if constexpr (std::is_same<Row, Row4>::value) {
    const float4 f = *reinterpret_cast<const float4*>(p);
    return Row4{{f.x, f.y, f.z, f.w}};
  }
#endif
  Row r;
  memcpy(&r, p, sizeof(Row));
  return r;
}

/// How ParticleCovarianceOver reads the world positions: Delta(j, i, d) writes x_j - x_i, one
/// float subtraction a component. Positions3: x as given (N x 3 floats).
/// At(i) is point i as a Row (4th lane 0 for Positions3).
struct Positions3 {
  const float* x;
  template <class Row>
  SHARDMESH_HD void Delta(int32_t j, int32_t i, float d[3]) const {
    for (int c = 0; c < 3; ++c) d[c] = x[3 * j + c] - x[3 * i + c];
  }
  SHARDMESH_HD Row4 At(int32_t i) const { return Row4{{x[3 * i], x[3 * i + 1], x[3 * i + 2], 0.f}}; }
};
/// PositionRows: x copied into 16-byte rows (N x 4 floats, PositionRowsOf), so a neighbour's
/// three components are one load and one subtraction of rows (the same float differences).
struct PositionRows {
  const float* x4;
  template <class Row>
  SHARDMESH_HD void Delta(int32_t j, int32_t i, float d[3]) const {
    const Row r = LoadRow<Row>(x4 + 4 * size_t(j)) - LoadRow<Row>(x4 + 4 * size_t(i));
    for (int c = 0; c < 3; ++c) d[c] = RowAt(r, c);
  }
  SHARDMESH_HD Row4 At(int32_t i) const { return LoadRow<Row4>(x4 + 4 * size_t(i)); }
};

/// How ParticleCovarianceOver reads entry k of a particle's bond list: Nbr(k), the neighbour,
/// and Broken(k), whether that bond is broken.
/// BondIdLists: neighbour ids, bond ids and a flag a bond (`broken` null: the list holds intact
/// bonds only).
struct BondIdLists {
  const int32_t* nbr;
  const int32_t* id;
  const uint8_t* broken;
  SHARDMESH_HD int32_t Nbr(int32_t k) const { return nbr[k]; }
  SHARDMESH_HD bool Broken(int32_t k) const { return broken && broken[id[k]]; }
};
/// FlaggedLists: an entry is the neighbour id with its bond's broken flag in bit 31 (the CUDA
/// backend's copy of the lists, kept by the upload of a frame's breaks): one 4-byte read an
/// entry, where BondIdLists needs three (neighbour, bond id, flag).
struct FlaggedLists {
  static constexpr uint32_t kBroken = 0x80000000u;
  const int32_t* nbr;
  SHARDMESH_HD uint32_t Entry(int32_t k) const {
#if defined(__CUDA_ARCH__)
    return uint32_t(__ldg(nbr + k));  // read-only during the fit
#else
    return uint32_t(nbr[k]);
#endif
  }
  SHARDMESH_HD int32_t Nbr(int32_t k) const { return int32_t(Entry(k) & ~kBroken); }
  SHARDMESH_HD bool Broken(int32_t k) const { return (Entry(k) & kBroken) != 0; }
};

/// Covariance of particle i over its intact bonds, the list entries k in [begin, end) of
/// bond_nbr (neighbour ids, ascending), entry k skipped where bond_broken[bond_id[k]] (both
/// null: every listed bond is intact, a list kept of the intact ones only):
/// A = sum_j (x_j - x_i)(X_j - X_i)^T (row-major), in float: the world positions x (N x 3) are
/// float, and so is the rest Xr (N x 4, RestRows: the rest positions less the rest bounding
/// box's centre, 16-byte rows). Row holds 4 floats (Row4, or a CPU vector register); Pos reads
/// x (Positions3, PositionRows: the same values).
/// Returns false where i has no intact bond. ParticleCovarianceOver reads the lists through a
/// Links reader (BondIdLists, FlaggedLists).
template <class Row, class Pos, class Links>
SHARDMESH_HD bool ParticleCovarianceOver(int32_t i, int32_t begin, int32_t end, const Links& bonds,
                                         const float* Xr, const Pos& x, double A_out[9]) {
  const Row zero = 0.f * LoadRow<Row>(Xr + 4 * size_t(i));
  Row A0 = zero, A1 = zero, A2 = zero;  // the rows of A (4th column unused)
  bool any = false;
  const Row Xi = LoadRow<Row>(Xr + 4 * size_t(i));
#if !defined(__CUDACC__)
#pragma GCC unroll 4
#endif
  for (int32_t k = begin; k < end; ++k) {
    // The neighbour's rows are read before the broken test (every listed neighbour is a
    // particle), so that a GPU thread has several bonds' loads in flight; the sums are the same.
    const int32_t j = bonds.Nbr(k);
    const Row p = LoadRow<Row>(Xr + 4 * size_t(j)) - Xi;
    float d[3];
    x.template Delta<Row>(j, i, d);
    if (bonds.Broken(k)) continue;
    A0 += d[0] * p;
    A1 += d[1] * p;
    A2 += d[2] * p;
    any = true;
  }
  for (int c = 0; c < 3; ++c) {
    A_out[c] = RowAt(A0, c);
    A_out[3 + c] = RowAt(A1, c);
    A_out[6 + c] = RowAt(A2, c);
  }
  return any;
}
template <class Row, class Pos>
SHARDMESH_HD bool ParticleCovarianceOf(int32_t i, int32_t begin, int32_t end, const int32_t* bond_nbr,
                                       const int32_t* bond_id, const uint8_t* bond_broken, const float* Xr,
                                       const Pos& x, double A_out[9]) {
  return ParticleCovarianceOver<Row>(i, begin, end, BondIdLists{bond_nbr, bond_id, bond_broken}, Xr, x, A_out);
}

/// Per-particle fit of particle i over the CSR bond_off/bond_nbr/bond_id with bond_broken per
/// bond (ParticleCovarianceOver, then ExtractRotation warm-started from `prev`). Returns the new
/// rotation; with no intact bond it returns `prev` unchanged (spec section 6). x: the world
/// positions (N x 3); FitParticleRotationOf reads the lists and the positions through readers
/// (BondIdLists or FlaggedLists; Positions3 or PositionRows).
template <class Links, class Pos>
SHARDMESH_HD Quatf FitParticleRotationOf(int32_t i, const int32_t* bond_off, const Links& bonds, const float* Xr,
                                         const Pos& x, Quatf prev) {
  Mat3d M;
  if (!ParticleCovarianceOver<Row4>(i, bond_off[i], bond_off[i + 1], bonds, Xr, x, M.m)) return prev;
  return ExtractRotation(M, prev);
}
SHARDMESH_HD Quatf FitParticleRotation(int32_t i, const int32_t* bond_off, const int32_t* bond_nbr,
                                       const int32_t* bond_id, const uint8_t* bond_broken,
                                       const float* Xr, const float* x, Quatf prev) {
  return FitParticleRotationOf(i, bond_off, BondIdLists{bond_nbr, bond_id, bond_broken}, Xr, Positions3{x}, prev);
}

/// The per-component method (one Kabsch fit per connected component of intact bonds), in
/// three shared steps: each particle adds q p^T to its component's covariance A (row-major),
/// q = x_i - centroid(x), p = X_i - centroid(X); the component's rotation is the rotational
/// part of A, warm-started from `prev` (kept for a single particle); each particle's anchor is
/// where that transform takes its rest position: R (X_i - cX) + cx.
SHARDMESH_HD void AddCovariance(const double q[3], const double p[3], double A[9]) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) A[3 * r + c] += q[r] * p[c];
}
SHARDMESH_HD Quatf ComponentRotation(const double A[9], int64_t count, Quatf prev) {
  if (count < 2) return prev;
  Mat3d M;
  for (int k = 0; k < 9; ++k) M.m[k] = A[k];
  return ExtractRotation(M, prev);
}
SHARDMESH_HD void ComponentAnchor(Quatf r, const double Xi[3], const double cX[3], const double cx[3], float out[3]) {
  const Mat3f Rf = QuatToMat(r);
  Mat3d R;
  for (int k = 0; k < 9; ++k) R.m[k] = Rf.m[k];
  const Vec3d w = R * Vec3d{Xi[0] - cX[0], Xi[1] - cX[1], Xi[2] - cX[2]};
  for (int k = 0; k < 3; ++k) out[k] = float(w[k] + cx[k]);
}

/// World position and normal of vertex v: x = R_owner d_v + w_owner, where d_v is the rest
/// offset p_rest - X_owner (float, V x 3) and w_owner the world position the owner's
/// transform gives the owner's rest position (x_owner for the per-particle method).
/// Working relative to the owner keeps float32 accurate far from the origin.
/// PlaceVertexCols takes the owner's R as its columns c[0..2] (RotationCols) and w as a Row
/// (the products summed in the order of Mat3f * Vec3f: (c0 d.x + c1 d.y) + c2 d.z, lane by
/// lane); TransformVertexOf looks them up per vertex (QuatToMat of the owner's rotation, w read
/// through an Anchor: Positions3 or PositionRows); the CPU makes each owner's columns once a
/// frame instead, in vector registers, where there are many vertices a particle.
/// VertexRows: the same two rows, left in registers (lanes 0-2; the 4th lane is c's and w's
/// 4th, 0 for an OwnerFrame), for a caller that stores them its own way.
template <class Row>
SHARDMESH_HD void VertexRows(int32_t v, const Row c[3], const Row& w, const float* offset, const float* rest_normal,
                             Row& p, Row& rn) {
  p = ((offset[3 * v] * c[0] + offset[3 * v + 1] * c[1]) + offset[3 * v + 2] * c[2]) + w;
  rn = (rest_normal[3 * v] * c[0] + rest_normal[3 * v + 1] * c[1]) + rest_normal[3 * v + 2] * c[2];
}
template <class Row>
SHARDMESH_HD void PlaceVertexCols(int32_t v, const Row c[3], const Row& w, const float* offset,
                                  const float* rest_normal, float* out_pos, float* out_nrm) {
  Row p, rn;
  VertexRows(v, c, w, offset, rest_normal, p, rn);
  for (int k = 0; k < 3; ++k) {
    out_pos[3 * v + k] = RowAt(p, k);
    out_nrm[3 * v + k] = RowAt(rn, k);
  }
}
SHARDMESH_HD void RotationCols(const Mat3f& R, Row4 c[3]) {
  for (int k = 0; k < 3; ++k) c[k] = Row4{{R.m[k], R.m[3 + k], R.m[6 + k], 0.f}};
}
template <class Anchor>
SHARDMESH_HD void TransformVertexOf(int32_t v, const int32_t* owner, const float* offset, const float* rest_normal,
                                    const Quatf* rot, const Anchor& anchor, float* out_pos, float* out_nrm) {
  const int32_t o = owner[v];
  Row4 c[3];
  RotationCols(QuatToMat(rot[o]), c);
  PlaceVertexCols(v, c, anchor.At(o), offset, rest_normal, out_pos, out_nrm);
}
SHARDMESH_HD void TransformVertex(int32_t v, const int32_t* owner, const float* offset,
                                  const float* rest_normal, const Quatf* rot, const float* anchor,
                                  float* out_pos, float* out_nrm) {
  TransformVertexOf(v, owner, offset, rest_normal, rot, Positions3{anchor}, out_pos, out_nrm);
}

}  // namespace shardmesh
