// shardmesh: kernel body of break inference (core/extract/BreakInference.h), shared by the CPU
// driver (OpenMP over particles, BreakInference.cpp) and a CUDA driver. Plain functions over
// raw arrays; see core/common/Device.h.
//
// Per particle i, over its intact bonds (the rest mesh's bond CSR, summed in list order, in
// double):
//   d_k = x_j - x_i (world: the float positions' difference, exact in double)
//   p_k = X_j - X_i (rest), L_k = |p_k|
//   strain   s_k = |d_k| / L_k - 1
//   residual r_k = |d_k - R_i p_k| / L_k, where R_i is the rotation of i's fit: the rotational
//            part (ExtractRotation of TransformImpl.h, from the identity, so the inference is
//            stateless) of F_i = A_i M_i^-1, A_i = sum_k d_k p_k^T, M_i = sum_k p_k p_k^T (the
//            least-squares affine fit of the neighbourhood), or of A_i itself where M_i is
//            nearly singular (RotationOf). The rotational part of A_i alone (the transform
//            step's fit) leans towards where the bonds are: under a uniform shear with
//            |F - R| = 0.8 S, particles on the block's faces and edges saw residuals up to
//            1.17 S; F_i's rotation is the deformation's own, so the residual is at most |F - R|.
// A list entry is flagged (its bond breaks) where |s_k| > S or r_k > S, with r_k judged
// against the final fit of the trimming below. The threshold S keeps one meaning in both
// tests: the far end has moved more than S L_k away from where the near end's rigid motion
// (or, for the strain, the rest length) puts it.
//
// Trimming (a particle with bonds into two pieces has a blended first fit): fit over the fit
// set (first: every intact bond whose strain is within S); while the largest residual r_max
// over the fit set is above S, leave out of the fit set the bonds whose residual exceeds
// max(S, kTrimFraction r_max) and fit again: at most kTrimRounds refits, none that would leave
// fewer than kMinFitBonds bonds or leave nothing out. Every intact bond (also those left out)
// is then judged against the last fit. Where the first fit's residuals are all <= S nothing is
// trimmed and no bond breaks by residual, so a rigid motion, a uniform deformation with
// |F - R| < S or small noise never start a trim. A gentle trim (0.8: a few bonds a round)
// keeps the fit on the particle's own piece more often than a steep one: on FragmentedBlock
// (20^3 cells, 12 pieces) 0.5 with 3 rounds left 1-2.4% of the breaks false, 0.8 with 8
// rounds 0.6-1%, with the same recall (bench/infer_accuracy_bench).
//
// The strain tests are made on squares (no square root): |d|^2 > (1 + S)^2 L^2 and
// |d|^2 < (1 - S)^2 L^2 (only for S < 1); the residual as |d - R p|^2 > S^2 L^2. Bonds of zero
// rest length are never flagged and add nothing to the fit.
#pragma once

#include "core/common/Device.h"
#include "core/common/Vec.h"
#include "core/extract/TransformImpl.h"

#include <cstdint>

namespace shardmesh {

constexpr int kTrimRounds = 8;          ///< refits after the first fit, at most
constexpr double kTrimFraction = 0.8;   ///< leave out residuals above max(S, this x r_max)
constexpr int kMinFitBonds = 3;         ///< a refit keeps at least this many bonds

/// Bits of a list entry's flag (one byte per CSR entry).
constexpr uint8_t kBreakFlag = 1;    ///< output: the bond breaks (seen from this end)
constexpr uint8_t kTrimmedFlag = 2;  ///< internal: left out of the current fit

/// The threshold's squared bounds (see the header comment).
struct BreakBounds {
  double s2;   ///< S^2
  double hi2;  ///< (1 + S)^2
  double lo2;  ///< (1 - S)^2, or -1 where S >= 1 (no compression bound)
};
SHARDMESH_HD BreakBounds MakeBreakBounds(double s) {
  return {s * s, (1 + s) * (1 + s), s < 1 ? (1 - s) * (1 - s) : -1.0};
}

/// d = x_j - x_i (double) and p = X_j - X_i.
SHARDMESH_HD void BondVectors(int32_t i, int32_t j, const Vec3d* X, const float* x, Vec3d& d, Vec3d& p) {
  d = Vec3d{double(x[3 * j]) - double(x[3 * i]), double(x[3 * j + 1]) - double(x[3 * i + 1]),
            double(x[3 * j + 2]) - double(x[3 * i + 2])};
  p = X[j] - X[i];
}

/// The fit's rotation R (double) from A = sum d p^T and M = sum p p^T (row-major, symmetric):
/// the rotational part (ExtractRotation, from the identity) of the affine fit F = A M^-1 where
/// the rest neighbourhood is well spread (4 det M > kMinSpread (tr M)^3, which bounds
/// lambda_min / lambda_max of M from below), else of A itself. A uniform deformation F then
/// gives its own polar rotation whatever the neighbourhood's shape (the rotational part of
/// F M, A's, leans towards where the bonds are), so a bond's residual is at most |F - R|.
/// F is formed as A adj(M) (a positive multiple of A M^-1: the same rotation).
constexpr double kMinSpread = 1e-2;
SHARDMESH_HD void RotationOf(const Mat3d& A, const double M[6], Mat3d& R) {
  // M = [m0 m1 m2; m1 m3 m4; m2 m4 m5]
  const double m0 = M[0], m1 = M[1], m2 = M[2], m3 = M[3], m4 = M[4], m5 = M[5];
  const double c00 = m3 * m5 - m4 * m4, c01 = m2 * m4 - m1 * m5, c02 = m1 * m4 - m2 * m3;
  const double c11 = m0 * m5 - m2 * m2, c12 = m1 * m2 - m0 * m4, c22 = m0 * m3 - m1 * m1;
  const double det = m0 * c00 + m1 * c01 + m2 * c02, tr = m0 + m3 + m5;
  Mat3d F = A;
  if (4 * det > kMinSpread * tr * tr * tr) {
    const double adj[9] = {c00, c01, c02, c01, c11, c12, c02, c12, c22};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        F.m[3 * r + c] = A.m[3 * r] * adj[c] + A.m[3 * r + 1] * adj[3 + c] + A.m[3 * r + 2] * adj[6 + c];
  }
  const Mat3f Rf = QuatToMat(ExtractRotation(F, Quatf{1.f, 0.f, 0.f, 0.f}));
  for (int k = 0; k < 9; ++k) R.m[k] = double(Rf.m[k]);
}

/// Adds d p^T to A and p p^T to M (upper triangle, row by row).
SHARDMESH_HD void AddBond(const Vec3d& d, const Vec3d& p, Mat3d& A, double M[6]) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) A.m[3 * r + c] += d[r] * p[c];
  M[0] += p.x * p.x; M[1] += p.x * p.y; M[2] += p.x * p.z;
  M[3] += p.y * p.y; M[4] += p.y * p.z; M[5] += p.z * p.z;
}

/// The rotation of particle i's fit over the list entries [begin, end) whose bond is intact
/// and whose flag has no kTrimmedFlag: ExtractRotation of A = sum d p^T (double, list order)
/// from the identity. Returns false (R untouched) where no such bond has a nonzero rest
/// length.
SHARDMESH_HD bool BreakFit(int32_t i, int32_t begin, int32_t end, const int32_t* nbr, const int32_t* id,
                           const uint8_t* broken, const uint8_t* flag, const Vec3d* X, const float* x, Mat3d& R) {
  Mat3d A = Mat3d::Zero();
  double M[6] = {0, 0, 0, 0, 0, 0};
  bool any = false;
  for (int32_t k = begin; k < end; ++k) {
    if (broken[id[k]] || (flag[k] & kTrimmedFlag)) continue;
    Vec3d d, p;
    BondVectors(i, nbr[k], X, x, d, p);
    AddBond(d, p, A, M);
    any = any || Dot(p, p) > 0;
  }
  if (!any) return false;
  RotationOf(A, M, R);
  return true;
}

/// |d - R p|^2 / |p|^2 for p != 0 (the squared residual), 0 for p = 0.
SHARDMESH_HD double SquaredResidual(const Mat3d& R, const Vec3d& d, const Vec3d& p) {
  const double p2 = Dot(p, p);
  if (!(p2 > 0)) return 0;
  const Vec3d e = d - R * p;
  return Dot(e, e) / p2;
}

/// Whether the bond's strain is beyond S either way (p != 0).
SHARDMESH_HD bool StrainBreaks(const BreakBounds& b, const Vec3d& d, const Vec3d& p) {
  const double p2 = Dot(p, p), d2 = Dot(d, d);
  return p2 > 0 && (d2 > b.hi2 * p2 || d2 < b.lo2 * p2);
}

/// Break inference of particle i (the header comment): writes flag[k] for its list entries
/// k in [off[i], off[i+1]) (kBreakFlag where the bond breaks as seen from i; 0 otherwise, also
/// for bonds already broken). nbr, id: the bond CSR's neighbours and bond ids (RestMesh
/// bond_adj, bond_adj_id); broken: one byte a bond, nonzero = broken before this frame; X: rest
/// positions (N); x: world positions (N x 3 floats). Returns the number of entries flagged.
/// Bonds beyond S by strain are left out of the first fit (they break anyway).
SHARDMESH_HD int32_t InferParticleBreaks(int32_t i, const int32_t* off, const int32_t* nbr, const int32_t* id,
                                         const uint8_t* broken, const Vec3d* X, const float* x, const BreakBounds& b,
                                         uint8_t* flag) {
  const int32_t begin = off[i], end = off[i + 1];
  // The first fit's covariance, and the strain test.
  Mat3d A = Mat3d::Zero();
  double M[6] = {0, 0, 0, 0, 0, 0};
  int32_t in_fit = 0, flagged = 0;
  for (int32_t k = begin; k < end; ++k) {
    flag[k] = 0;
    if (broken[id[k]]) continue;
    Vec3d d, p;
    BondVectors(i, nbr[k], X, x, d, p);
    if (StrainBreaks(b, d, p)) {
      flag[k] = kBreakFlag | kTrimmedFlag;
      ++flagged;
      continue;
    }
    if (!(Dot(p, p) > 0)) continue;
    AddBond(d, p, A, M);
    ++in_fit;
  }
  if (in_fit == 0) {
    for (int32_t k = begin; k < end; ++k) flag[k] &= kBreakFlag;
    return flagged;
  }
  Mat3d R;
  RotationOf(A, M, R);
  // Trim: refit without the worst bonds while the fit set's largest residual is above S.
  bool trimmed = false;
  for (int round = 0; round <= kTrimRounds; ++round) {
    double worst = 0;
    for (int32_t k = begin; k < end; ++k) {
      if (broken[id[k]] || (flag[k] & kTrimmedFlag)) continue;
      Vec3d d, p;
      BondVectors(i, nbr[k], X, x, d, p);
      const double r2 = SquaredResidual(R, d, p);
      worst = r2 > worst ? r2 : worst;
    }
    if (!(worst > b.s2)) break;
    trimmed = true;
    if (round == kTrimRounds) break;
    const double f2 = kTrimFraction * kTrimFraction * worst;
    const double cut2 = b.s2 > f2 ? b.s2 : f2;
    int32_t keep = 0;
    for (int32_t k = begin; k < end; ++k) {
      if (broken[id[k]] || (flag[k] & kTrimmedFlag)) continue;
      Vec3d d, p;
      BondVectors(i, nbr[k], X, x, d, p);
      keep += SquaredResidual(R, d, p) > cut2 ? 0 : 1;
    }
    if (keep < kMinFitBonds || keep == in_fit) break;
    for (int32_t k = begin; k < end; ++k) {
      if (broken[id[k]] || (flag[k] & kTrimmedFlag)) continue;
      Vec3d d, p;
      BondVectors(i, nbr[k], X, x, d, p);
      if (SquaredResidual(R, d, p) > cut2) flag[k] |= kTrimmedFlag;
    }
    in_fit = keep;
    Mat3d R2;
    if (!BreakFit(i, begin, end, nbr, id, broken, flag, X, x, R2)) break;
    R = R2;
  }
  if (!trimmed) {  // every residual <= S: the strain decides
    for (int32_t k = begin; k < end; ++k) flag[k] &= kBreakFlag;
    return flagged;
  }
  // Judge every intact bond against the last fit, and by its strain.
  flagged = 0;
  for (int32_t k = begin; k < end; ++k) {
    if (broken[id[k]]) continue;
    Vec3d d, p;
    BondVectors(i, nbr[k], X, x, d, p);
    const Vec3d e = d - R * p;
    const bool brk = StrainBreaks(b, d, p) || Dot(e, e) > b.s2 * Dot(p, p);
    flag[k] = brk ? kBreakFlag : 0;
    flagged += brk ? 1 : 0;
  }
  return flagged;
}

}  // namespace shardmesh
