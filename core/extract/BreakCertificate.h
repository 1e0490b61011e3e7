// shardmesh: the rigid-body fast path of break inference (core/extract/BreakInference.h). It
// proves, per particle and from a few numbers, that InferParticleBreaks
// (BreakInferenceImpl.h) would flag none of the particle's bonds, so that the CPU driver may
// skip the particle; it never decides a break itself, so the breaks found are the same with it
// and without it, on any backend.
//
// Groups. The particles are grouped so that every intact bond joins two particles of one
// group (the connected components of the intact bonds, or unions of them: bonds never heal, so
// components computed before later breaks still qualify). Per frame, each group g gets any
// rotation R_g (the rotational part of the group's covariance, ExtractRotation, warm-started
// from the group's last) and centre c_g; a particle's deviation is
// u_i = x_i - c_g - R_g (X_i - Xc_g), and eta_g = 2 max_g |u_i| (plus rounding slack). Every
// intact bond of a particle in g then has d_k = R_g p_k + e_k with |e_k| <= eta_g.
//
// The proof, for particle i with n intact bonds of nonzero rest length, rest lengths L_k,
// weights w_k = 1 / L_k^2 (FitSums), and o = |R^T R - I|_F (R = R_g in double):
//   - strain: | |d_k| - L_k | <= o L_k + eta, so with eta <= (S/2 - o) L_min no bond is beyond S
//     either way, and the first fit holds every intact bond (the sums M are the rest-only sums
//     precomputed here, bit for bit);
//   - affine fit: F = A M^-1 = R + G with G = E M^-1, E = sum w_k e_k p_k^T, so
//     |G|_F <= eta (sum_k 1 / L_k) / lambda_min(M), and lambda_min(M) >= 4 det M / (tr M)^2
//     (the two larger eigenvalues' product is at most (tr M / 2)^2). Where AffineFit refuses M
//     (the spread test, which depends on M alone) the particle is never certified;
//   - ResidualBound = sqrt(E_res) + |F^T F - I|_F: E_res, the least-squares residual, is at
//     most that of R: eta^2 sum_k 1 / L_k^2; and |F^T F - I|_F <= o + 2 (1 + o) |G| + |G|^2;
//     with |G| <= 1/2 also det F > 0. So where
//         eta q + o + 2 (1 + o) eta h + (eta h)^2 + slack <= S / 2,   eta h <= 1/2,
//     q = sqrt(sum 1 / L_k^2), h = (sum 1 / L_k) / lambda_min bound, and slack bounds the
//     rounding of the computed E (a difference of sums of about n terms, 1e-13 n^2 cond(M)),
//     the computed bound is at most S and InferParticleBreaks flags nothing.
// The factor 1/2 on S leaves the rest of the rounding a wide margin. Per particle the
// conditions reduce to eta <= tol_i(S), computed once per threshold and intact set.
//
// Cost per frame: one pass over the particles for the deviations (the covariance from a
// subsample of each group: any rotation is valid, the fit only makes the bound tight) and the
// test eta_g <= tol_i. Rigid pieces certify; a body that deforms by more than about S / (2 q)
// (elastic waves, the frame where pieces part) does not, and its particles take the full path.
// Groups are recomputed when bonds have broken since they were and a group failed the last
// frame; the per-particle numbers are updated for the particles whose bonds broke.
#pragma once

#include "core/common/Vec.h"
#include "core/mesh/RestMesh.h"

#include <cstdint>
#include <vector>

namespace shardmesh {

class BreakCertificate {
 public:
  /// Particles (in index order) per driver chunk: the unit ChunkCertified answers for.
  static constexpr int32_t kChunk = 256;

  /// Brings the groups and per-particle numbers up to the intact set `broken` (B bytes) of
  /// `mesh` and the threshold S, then computes the groups' eta for positions x (N x 3).
  /// After it, Certified(i) tells whether particle i's bonds provably stay intact this frame.
  /// Returns false where a coordinate of x is not finite (nothing is certified then).
  bool Prepare(const RestMesh& mesh, const std::vector<uint8_t>& broken, const float* x, double S);

  /// Whether InferParticleBreaks(i) would flag nothing this frame (after Prepare).
  bool Certified(int32_t i) const { return eta_[size_t(group_[size_t(i)])] <= tol_[size_t(i)]; }
  /// Whether particle i can be certified at all at this threshold (a full-rank neighbourhood).
  bool Certifiable(int32_t i) const { return tol_[size_t(i)] >= 0; }

  /// Whether every certifiable particle of chunk c (particles [c kChunk, (c + 1) kChunk)) is
  /// certified this frame: then only ChunkFull(c) need the full criterion.
  bool ChunkCertified(int64_t c) const {
    for (int32_t k = chunk_group_off_[size_t(c)]; k < chunk_group_off_[size_t(c) + 1]; ++k)
      if (!whole_[size_t(chunk_groups_[size_t(k)])]) return false;
    return true;
  }
  /// The particles of chunk c that cannot be certified (ascending): [first, last).
  const int32_t* ChunkFullBegin(int64_t c) const { return full_.data() + full_off_[size_t(c)]; }
  const int32_t* ChunkFullEnd(int64_t c) const { return full_.data() + full_off_[size_t(c) + 1]; }

  /// The caller's count of the frame: particles certified, and certifiable ones that were not
  /// (a group that moved apart or deforms: its groups are recomputed after the next breaks).
  void Record(int64_t certified, int64_t missed) {
    last_certified_ = certified;
    last_failed_ = missed > 0;
  }
  int64_t last_certified() const { return last_certified_; }
  int32_t num_groups() const { return int32_t(group_off_.size()) - 1; }

 private:
  void Reset(const RestMesh& mesh, const std::vector<uint8_t>& broken);
  void Regroup(const RestMesh& mesh);
  void UpdateParticle(const RestMesh& mesh, int32_t i);
  void UpdateTolerance(int32_t i);
  void RefreshChunks();
  void FitGroups(const RestMesh& mesh, const float* x);
  bool Deviations(const float* x);

  const RestMesh* mesh_ = nullptr;
  size_t n_ = 0, bonds_ = 0;
  std::vector<uint8_t> broken_;      ///< the intact set the numbers below are for
  bool stale_groups_ = false;        ///< bonds broke since the groups were computed
  bool stale_chunks_ = true;         ///< tolerances or groups changed since RefreshChunks
  bool last_failed_ = true;          ///< some particle was not certified by the last frame
  int64_t last_certified_ = 0;
  double S_ = -1;                    ///< the threshold tol_ is for

  // Groups (Regroup).
  std::vector<int32_t> group_;       ///< N: the particle's group
  std::vector<int32_t> order_;       ///< N: particles by group, ascending within
  std::vector<int32_t> group_off_;   ///< G + 1 offsets into order_
  std::vector<Vec3d> rest_centre_;   ///< G: rest centres (of the covariance's sample)
  std::vector<double> rest_scale_;   ///< G x 2: max |X_i - rest centre|, max |X_i| (coordinates)
  std::vector<float> rest_local_;    ///< N x 3: X_i - rest centre of its group, as floats
  std::vector<float> rot_;           ///< G x 4: the last rotations (quaternions; warm starts)

  // Per particle (the proof's numbers): L_min, q, h, slack, and tol for S_.
  std::vector<double> lmin_, q_, h_, slack_, tol_;
  std::vector<uint8_t> dirty_;
  std::vector<uint8_t> changed_;     ///< per block of bonds: differs from broken_

  // Per driver chunk (RefreshChunks): the groups it holds, and its uncertifiable particles;
  // per group the smallest tolerance of its certifiable particles.
  std::vector<int32_t> chunk_group_off_, chunk_groups_, full_off_, full_;
  std::vector<double> tol_min_;      ///< G

  // This frame.
  std::vector<double> eta_;          ///< G: eta (+inf where a group fails)
  std::vector<uint8_t> whole_;       ///< G: eta <= tol_min (every certifiable particle passes)
  std::vector<double> centre_;       ///< G x 3: world centres
  std::vector<double> rmat_;         ///< G x 9: rotations
  std::vector<double> dev_;          ///< threads x G: largest |u|^2 seen by each thread
};

}  // namespace shardmesh
