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
//            stateless) of F_i = A_i M_i^-1, A_i = sum_k w_k d_k p_k^T, M_i = sum_k w_k p_k p_k^T,
//            w_k = 1 / L_k^2 (the least-squares affine fit of the neighbourhood, of the
//            offsets relative to L), or of A_i itself where M_i is nearly singular
//            (FitRotation). The rotational part of sum d p^T alone (the transform step's fit)
//            leans towards where the bonds are: under a uniform shear with |F - R| = 0.8 S,
//            particles on a block's faces and edges saw residuals up to 1.17 S; F_i's rotation
//            is the deformation's own, so the residual is at most |F - R|.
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
// (20^3 cells, 12 pieces, two seeds, S from 0.02 to 0.2) 0.5 with 3 rounds left 0.8-1.4% of
// the breaks found false, 0.8 with 8 rounds 0.4-0.7%, with the same recall. Where the trimmed
// fit still keeps fewer than half of the bonds within S (a piece's corner, most of whose bonds
// lead into other pieces), ConsensusFit tries the rotations of bond pairs and keeps the one
// that keeps the most bonds: 0.05-0.27% false on the same scenes.
//
// Most particles need no rotation: ResidualBound bounds every residual of the first fit from
// its sums alone (sqrt(E) + |F^T F - I|, E the weighted affine residuals), and where that is
// <= S nothing is trimmed and no residual is above S, so the particle is done in one pass over
// its bonds (in a rigid piece the bound is about 1e-7).
//
// The strain tests are made on squares (no square root): |d|^2 > (1 + S)^2 L^2 and
// |d|^2 < (1 - S)^2 L^2 (only for S < 1); the residual as |d - R p|^2 > S^2 L^2. Bonds of zero
// rest length are never flagged and add nothing to the fit.
#pragma once

#include "core/common/Device.h"
#include "core/common/Vec.h"
#include "core/extract/TransformImpl.h"

#include <cstdint>

#if defined(__CUDACC__)
#define SHARDMESH_COLD __host__ __device__ inline
#else
#define SHARDMESH_COLD __attribute__((noinline, cold)) inline
#endif

namespace shardmesh {

constexpr int kTrimRounds = 8;          ///< refits after the first fit, at most
constexpr double kTrimFraction = 0.8;   ///< leave out residuals above max(S, this x r_max)
constexpr int kMinFitBonds = 3;         ///< a refit keeps at least this many bonds

/// Bits of a list entry's flag (one byte per CSR entry).
constexpr uint8_t kBreakFlag = 1;    ///< output: the bond breaks (seen from this end)
constexpr uint8_t kTrimmedFlag = 2;  ///< internal: left out of the current fit

/// The threshold's squared bounds (see the header comment).
struct BreakBounds {
  double s;    ///< S
  double s2;   ///< S^2
  double hi2;  ///< (1 + S)^2
  double lo2;  ///< (1 - S)^2, or -1 where S >= 1 (no compression bound)
};
SHARDMESH_HD BreakBounds MakeBreakBounds(double s) {
  return {s, s * s, (1 + s) * (1 + s), s < 1 ? (1 - s) * (1 - s) : -1.0};
}

/// d = x_j - x_i (double) and p = X_j - X_i.
SHARDMESH_HD void BondVectors(int32_t i, int32_t j, const Vec3d* X, const float* x, Vec3d& d, Vec3d& p) {
  d = Vec3d{double(x[3 * j]) - double(x[3 * i]), double(x[3 * j + 1]) - double(x[3 * i + 1]),
            double(x[3 * j + 2]) - double(x[3 * i + 2])};
  p = X[j] - X[i];
}

/// A particle's fit sums, each bond weighted by w = 1 / L^2 (so that the fit is the
/// least-squares fit of the residuals relative to L, the quantity the threshold bounds):
/// A = sum w d p^T (row-major), M = sum w p p^T (upper triangle m0 m1 m2 / m3 m4 / m5), D = sum
/// w |d|^2.
struct FitSums {
  double A[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  double M[6] = {0, 0, 0, 0, 0, 0};
  double D = 0;
  SHARDMESH_HD void Add(const Vec3d& d, const Vec3d& p, double w, double d2) {
    const double wx = w * p.x, wy = w * p.y, wz = w * p.z;
    A[0] += d.x * wx; A[1] += d.x * wy; A[2] += d.x * wz;
    A[3] += d.y * wx; A[4] += d.y * wy; A[5] += d.y * wz;
    A[6] += d.z * wx; A[7] += d.z * wy; A[8] += d.z * wz;
    M[0] += p.x * wx; M[1] += p.x * wy; M[2] += p.x * wz;
    M[3] += p.y * wy; M[4] += p.y * wz; M[5] += p.z * wz;
    D += w * d2;
  }
};

/// The affine fit F = A M^-1 of the sums (row-major), where the rest neighbourhood is well
/// spread: 4 det M > kMinSpread (tr M)^3, which bounds lambda_min / lambda_max of M from below.
/// Returns false (F untouched) otherwise (flat or linear neighbourhoods).
constexpr double kMinSpread = 1e-2;
SHARDMESH_HD bool AffineFit(const FitSums& f, double F[9]) {
  const double m0 = f.M[0], m1 = f.M[1], m2 = f.M[2], m3 = f.M[3], m4 = f.M[4], m5 = f.M[5];
  const double c00 = m3 * m5 - m4 * m4, c01 = m2 * m4 - m1 * m5, c02 = m1 * m4 - m2 * m3;
  const double c11 = m0 * m5 - m2 * m2, c12 = m1 * m2 - m0 * m4, c22 = m0 * m3 - m1 * m1;
  const double det = m0 * c00 + m1 * c01 + m2 * c02, tr = m0 + m3 + m5;
  if (!(4 * det > kMinSpread * tr * tr * tr)) return false;
  const double inv = 1 / det;
  const double i00 = c00 * inv, i01 = c01 * inv, i02 = c02 * inv, i11 = c11 * inv, i12 = c12 * inv, i22 = c22 * inv;
  const double* A = f.A;
  for (int r = 0; r < 3; ++r) {
    const double a0 = A[3 * r], a1 = A[3 * r + 1], a2 = A[3 * r + 2];
    F[3 * r] = a0 * i00 + a1 * i01 + a2 * i02;
    F[3 * r + 1] = a0 * i01 + a1 * i11 + a2 * i12;
    F[3 * r + 2] = a0 * i02 + a1 * i12 + a2 * i22;
  }
  return true;
}

/// A bound, without the rotation, on every residual |d - R p| / L of the fit's bonds, R the
/// rotation of F = A M^-1 (det F > 0): |d - R p| <= |d - F p| + |F - R| L, where the sum of the
/// squared relative affine residuals is E = D - 2 <F, A> + <F M, F> = D - <F, A> (Frobenius
/// products of the weighted sums; F M = A) and |F - R| = max |sigma - 1| <= |F^T F - I|_F.
/// Returns a huge value where det F <= 0.
SHARDMESH_HD double ResidualBound(const FitSums& f, const double F[9]) {
  const double f0 = F[0], f1 = F[1], f2 = F[2], f3 = F[3], f4 = F[4], f5 = F[5], f6 = F[6], f7 = F[7], f8 = F[8];
  const double detF = f0 * (f4 * f8 - f5 * f7) - f1 * (f3 * f8 - f5 * f6) + f2 * (f3 * f7 - f4 * f6);
  if (!(detF > 0)) return 1e300;
  const double* A = f.A;
  const double fa = (f0 * A[0] + f1 * A[1] + f2 * A[2]) + (f3 * A[3] + f4 * A[4] + f5 * A[5]) +
                    (f6 * A[6] + f7 * A[7] + f8 * A[8]);
  // F^T F - I, symmetric: the diagonal less 1, and the three off-diagonal entries twice.
  const double g00 = f0 * f0 + f3 * f3 + f6 * f6 - 1, g11 = f1 * f1 + f4 * f4 + f7 * f7 - 1;
  const double g22 = f2 * f2 + f5 * f5 + f8 * f8 - 1;
  const double g01 = f0 * f1 + f3 * f4 + f6 * f7, g02 = f0 * f2 + f3 * f5 + f6 * f8, g12 = f1 * f2 + f4 * f5 + f7 * f8;
  const double g = g00 * g00 + g11 * g11 + g22 * g22 + 2 * (g01 * g01 + g02 * g02 + g12 * g12);
  const double E = f.D - fa;
  return Sqrt(E > 0 ? E : 0.0) + Sqrt(g);
}

/// The fit's rotation R (double, row-major): the rotational part (ExtractRotation, from the
/// identity) of the affine fit F where there is one (AffineFit), else of the weighted A. A
/// uniform deformation then gives its own polar rotation whatever the neighbourhood's shape
/// (the rotational part of A leans towards where the bonds are), so a bond's residual is at
/// most |F - R|.
SHARDMESH_HD void FitRotation(const FitSums& f, Mat3d& R) {
  Mat3d F;
  if (!AffineFit(f, F.m))
    for (int k = 0; k < 9; ++k) F.m[k] = f.A[k];
  const Mat3f Rf = QuatToMat(ExtractRotation(F, Quatf{1.f, 0.f, 0.f, 0.f}));
  for (int k = 0; k < 9; ++k) R.m[k] = double(Rf.m[k]);
}

/// The rotation of particle i's fit over the list entries [begin, end) whose bond is intact
/// and whose flag has no kTrimmedFlag (FitSums in list order, FitRotation). Returns false (R
/// untouched) where no such bond has a nonzero rest length.
SHARDMESH_HD bool BreakFit(int32_t i, int32_t begin, int32_t end, const int32_t* nbr, const int32_t* id,
                           const uint8_t* broken, const uint8_t* flag, const Vec3d* X, const float* x, Mat3d& R) {
  FitSums f;
  bool any = false;
  for (int32_t k = begin; k < end; ++k) {
    if (broken[id[k]] || (flag[k] & kTrimmedFlag)) continue;
    Vec3d d, p;
    BondVectors(i, nbr[k], X, x, d, p);
    const double p2 = Dot(p, p);
    if (!(p2 > 0)) continue;
    f.Add(d, p, 1 / p2, Dot(d, d));
    any = true;
  }
  if (!any) return false;
  FitRotation(f, R);
  return true;
}

/// |d - R p|^2 / |p|^2 for p != 0 (the squared residual), 0 for p = 0.
SHARDMESH_HD double SquaredResidual(const Mat3d& R, const Vec3d& d, const Vec3d& p) {
  const double p2 = Dot(p, p);
  if (!(p2 > 0)) return 0;
  const Vec3d e = d - R * p;
  return Dot(e, e) / p2;
}

/// Whether the bond's strain is beyond S either way (p != 0), from |d|^2 and |p|^2.
SHARDMESH_HD bool StrainBreaks(const BreakBounds& b, double d2, double p2) {
  return p2 > 0 && (d2 > b.hi2 * p2 || d2 < b.lo2 * p2);
}

/// The number of the entries [begin, end) with an intact bond within S by strain (no
/// kBreakFlag) whose residual against R is at most S.
SHARDMESH_HD int32_t Inliers(int32_t i, int32_t begin, int32_t end, const int32_t* nbr, const int32_t* id,
                             const uint8_t* broken, const uint8_t* flag, const Vec3d* X, const float* x,
                             const BreakBounds& b, const Mat3d& R) {
  int32_t n = 0;
  for (int32_t k = begin; k < end; ++k) {
    if (broken[id[k]] || (flag[k] & kBreakFlag)) continue;
    Vec3d d, p;
    BondVectors(i, nbr[k], X, x, d, p);
    const Vec3d e = d - R * p;
    n += Dot(e, e) <= b.s2 * Dot(p, p) ? 1 : 0;
  }
  return n;
}

/// The rotation taking the rest pair (pu, pv) to the world pair (du, dv) by their triads
/// (TRIAD: e1 = u / |u|, e2 = u x v / |u x v|, e3 = e1 x e2 in each space; R = [f][e]^T): exact
/// where the two pairs differ by a rotation. False where either pair is nearly collinear.
SHARDMESH_HD bool TriadRotation(const Vec3d& pu, const Vec3d& pv, const Vec3d& du, const Vec3d& dv, Mat3d& R) {
  const Vec3d cp = Cross(pu, pv), cd = Cross(du, dv);
  const double np = Dot(cp, cp), nd = Dot(cd, cd);
  if (!(np > 0.01 * Dot(pu, pu) * Dot(pv, pv)) || !(nd > 0.01 * Dot(du, du) * Dot(dv, dv))) return false;
  const Vec3d e1 = (1 / Sqrt(Dot(pu, pu))) * pu, e2 = (1 / Sqrt(np)) * cp, e3 = Cross(e1, e2);
  const Vec3d f1 = (1 / Sqrt(Dot(du, du))) * du, f2 = (1 / Sqrt(nd)) * cd, f3 = Cross(f1, f2);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R.m[3 * r + c] = f1[r] * e1[c] + f2[r] * e2[c] + f3[r] * e3[c];
  return true;
}

/// After a trim, where the fit keeps fewer than half of the bonds within S (a particle at a
/// piece's corner, most of whose bonds lead into other pieces, may have trimmed towards their
/// motion and away from its own): the rotation that keeps the most bonds within S, among R and
/// the rotations of the pairs of the first kConsensusBonds eligible bonds (TriadRotation, pairs
/// in list order, the first best kept), refitted (FitRotation) over the bonds it keeps. R is
/// replaced only by one that keeps strictly more. A particle's own piece moves its bonds
/// rigidly about it (residual 0), while a bond into another piece is off by that piece's
/// relative motion at the particle, so where that motion is above S L the own piece's bonds
/// are the largest set a rotation keeps.
constexpr int kConsensusBonds = 16;
SHARDMESH_HD void ConsensusFit(int32_t i, int32_t begin, int32_t end, const int32_t* nbr, const int32_t* id,
                               const uint8_t* broken, const uint8_t* flag, const Vec3d* X, const float* x,
                               const BreakBounds& b, Mat3d& R) {
  int32_t eligible = 0, total = 0;
  int32_t pick[kConsensusBonds];
  for (int32_t k = begin; k < end; ++k) {
    if (broken[id[k]] || (flag[k] & kBreakFlag)) continue;
    ++total;
    if (eligible < kConsensusBonds) pick[eligible++] = k;
  }
  int32_t best = Inliers(i, begin, end, nbr, id, broken, flag, X, x, b, R);
  if (2 * best >= total) return;
  for (int32_t u = 0; u < eligible; ++u)
    for (int32_t v = u + 1; v < eligible; ++v) {
      Vec3d du, pu, dv, pv;
      BondVectors(i, nbr[pick[u]], X, x, du, pu);
      BondVectors(i, nbr[pick[v]], X, x, dv, pv);
      Mat3d C;
      if (!TriadRotation(pu, pv, du, dv, C)) continue;
      const int32_t nc = Inliers(i, begin, end, nbr, id, broken, flag, X, x, b, C);
      if (nc <= best) continue;
      FitSums g;  // the refit over the bonds C keeps
      for (int32_t k = begin; k < end; ++k) {
        if (broken[id[k]] || (flag[k] & kBreakFlag)) continue;
        Vec3d d, p;
        BondVectors(i, nbr[k], X, x, d, p);
        const Vec3d e = d - C * p;
        const double p2 = Dot(p, p);
        if (Dot(e, e) <= b.s2 * p2) g.Add(d, p, 1 / p2, Dot(d, d));
      }
      Mat3d G;
      FitRotation(g, G);
      const int32_t ng = Inliers(i, begin, end, nbr, id, broken, flag, X, x, b, G);
      R = ng >= nc ? G : C;
      best = ng >= nc ? ng : nc;
    }
}

/// The rest of InferParticleBreaks where the residual bound is above S: the rotation, the trim,
/// the consensus and the judgement of every bond; returns the entries flagged besides those the
/// strain already flagged. Kept out of line on the CPU (SHARDMESH_COLD), so that the one-pass
/// path of most particles keeps its registers.
SHARDMESH_COLD int32_t TrimAndJudge(int32_t i, int32_t begin, int32_t end, const int32_t* nbr, const int32_t* id,
                                    const uint8_t* broken, const Vec3d* X, const float* x, const BreakBounds& b,
                                    const FitSums& sums, int32_t in_fit, uint8_t* flag) {
  Mat3d R;
  FitRotation(sums, R);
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
    return 0;
  }
  ConsensusFit(i, begin, end, nbr, id, broken, flag, X, x, b, R);
  // Judge every intact bond against the last fit, and by its strain.
  int32_t flagged = 0;
  for (int32_t k = begin; k < end; ++k) {
    if (broken[id[k]]) continue;
    Vec3d d, p;
    BondVectors(i, nbr[k], X, x, d, p);
    const double p2 = Dot(p, p);
    const Vec3d e = d - R * p;
    const bool strain = StrainBreaks(b, Dot(d, d), p2);
    const bool brk = strain || Dot(e, e) > b.s2 * p2;
    flag[k] = brk ? kBreakFlag : 0;
    flagged += brk && !strain ? 1 : 0;
  }
  return flagged;
}

/// Break inference of particle i (the header comment): writes flag[k] for its list entries
/// k in [off[i], off[i+1]) (kBreakFlag where the bond breaks as seen from i; 0 otherwise, also
/// for bonds already broken). nbr, id: the bond CSR's neighbours and bond ids (RestMesh
/// bond_adj, bond_adj_id); broken: one byte a bond, nonzero = broken before this frame; X: rest
/// positions (N); x: world positions (N x 3 floats). Returns the number of entries flagged.
/// Bonds beyond S by strain are left out of the first fit (they break anyway). Where the
/// first fit's ResidualBound is <= S no residual can be above S: the rotation is not needed
/// (most particles, most frames: one pass over the bonds).
SHARDMESH_HD int32_t InferParticleBreaks(int32_t i, const int32_t* off, const int32_t* nbr, const int32_t* id,
                                         const uint8_t* broken, const Vec3d* X, const float* x, const BreakBounds& b,
                                         uint8_t* flag) {
  const int32_t begin = off[i], end = off[i + 1];
  // The first fit's sums, and the strain test.
  FitSums sums;
  int32_t in_fit = 0, flagged = 0;
  for (int32_t k = begin; k < end; ++k) {
    flag[k] = 0;
    if (broken[id[k]]) continue;
    Vec3d d, p;
    BondVectors(i, nbr[k], X, x, d, p);
    const double p2 = Dot(p, p), d2 = Dot(d, d);
    if (!(p2 > 0)) continue;
    if (StrainBreaks(b, d2, p2)) {
      flag[k] = kBreakFlag | kTrimmedFlag;
      ++flagged;
      continue;
    }
    sums.Add(d, p, 1 / p2, d2);
    ++in_fit;
  }
  if (in_fit > 0) {
    double F[9];
    if (AffineFit(sums, F) && ResidualBound(sums, F) <= b.s) in_fit = 0;  // nothing above S
  }
  if (in_fit == 0) {
    for (int32_t k = begin; k < end; ++k) flag[k] &= kBreakFlag;
    return flagged;
  }
  return flagged + TrimAndJudge(i, begin, end, nbr, id, broken, X, x, b, sums, in_fit, flag);
}

}  // namespace shardmesh
