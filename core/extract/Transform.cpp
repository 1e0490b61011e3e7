#include "core/extract/Transform.h"

#include "core/common/DisjointSets.h"

#include <numeric>

namespace shardmesh {

std::vector<int32_t> BondComponents(const RestMesh& mesh, const std::vector<uint8_t>& bond_broken) {
  return PairComponents(mesh.num_particles(), mesh.bonds, bond_broken);
}

Transformer::Transformer(const RestMesh& mesh, TransformMethod method)
    : mesh_(mesh), method_(method), rot_(mesh.num_particles(), Quatf{1, 0, 0, 0}),
      anchor_(3 * size_t(mesh.num_particles()), 0.f) {
  BondsChanged(std::vector<uint8_t>(mesh.num_bonds(), 0));
}

void Transformer::BondsChanged(const std::vector<uint8_t>& bond_broken) {
  if (method_ != TransformMethod::PerComponent) return;
  const std::vector<int32_t> comp = BondComponents(mesh_, bond_broken);
  // dense component numbers in ascending root order; roots_[s] = the root of component s
  roots_.clear();
  seg_.assign(comp.size(), -1);
  std::vector<int32_t> seg_of_root(comp.size(), -1);
  for (size_t i = 0; i < comp.size(); ++i) {
    const int32_t r = comp[i];
    if (seg_of_root[r] < 0) {
      seg_of_root[r] = int32_t(roots_.size());
      roots_.push_back(r);
    }
    seg_[i] = seg_of_root[r];
  }
}

void Transformer::RestoreHistory(const uint8_t* fitted, const std::vector<float>& x_prev) {
  fitted_.assign(fitted, fitted + mesh_.num_particles());
  have_prev_ = x_prev.size() == anchor_.size();
  if (have_prev_) anchor_ = x_prev;
}

std::vector<float> Transformer::last_positions() const { return have_prev_ ? anchor_ : std::vector<float>{}; }

void Transformer::Fit(const float* x, const std::vector<uint8_t>& bond_broken, const uint8_t* only,
                      const std::vector<int32_t>& newly_broken) {
  const int32_t N = mesh_.num_particles();
  const double* X = &mesh_.X[0].x;
  if (method_ == TransformMethod::TranslationOnly) {
#pragma omp parallel for schedule(static)
    for (int32_t i = 0; i < N; ++i) rot_[i] = {1, 0, 0, 0};
    std::copy(x, x + 3 * size_t(N), anchor_.begin());
    return;
  }
  if (method_ == TransformMethod::PerParticle) {
    const int32_t* off = mesh_.bond_adj_offsets.data();
    const int32_t* nbr = mesh_.bond_adj.data();
    const int32_t* bid = mesh_.bond_adj_id.data();
    const uint8_t* br = bond_broken.data();
    if (!only) {
#pragma omp parallel for schedule(dynamic, 2048)
      for (int32_t i = 0; i < N; ++i) rot_[i] = FitParticleRotation(i, off, nbr, bid, br, X, x, rot_[i]);
    } else {
      fitted_.resize(size_t(N), 0);
      // Catch-up: newcomers to the set are fitted on the last frame first (bonds as they were).
      bool newcomers = false;
      if (have_prev_)
        for (int32_t i = 0; i < N && !newcomers; ++i) newcomers = only[i] && !fitted_[i];
      if (newcomers) {
        prev_broken_ = bond_broken;
        for (int32_t b : newly_broken) prev_broken_[b] = 0;
        const uint8_t* pb = prev_broken_.data();
        const float* xp = anchor_.data();  // per particle, the anchors are the last frame's positions
#pragma omp parallel for schedule(dynamic, 2048)
        for (int32_t i = 0; i < N; ++i)
          if (only[i] && !fitted_[i]) rot_[i] = FitParticleRotation(i, off, nbr, bid, pb, X, xp, rot_[i]);
      }
#pragma omp parallel for schedule(dynamic, 2048)
      for (int32_t i = 0; i < N; ++i)
        if (only[i]) rot_[i] = FitParticleRotation(i, off, nbr, bid, br, X, x, rot_[i]);
      std::copy(only, only + N, fitted_.begin());
      have_prev_ = true;
    }
    std::copy(x, x + 3 * size_t(N), anchor_.begin());
    return;
  }
  // Per component: one Kabsch fit about the centroids (serial sums in particle order, so the
  // result does not depend on the thread count). Work arrays are per component (seg_ numbers
  // the components densely), kept between frames.
  const size_t S = roots_.size();
  std::vector<double>& cX = scratch_.cX;
  std::vector<double>& cx = scratch_.cx;
  std::vector<double>& A = scratch_.A;
  std::vector<int64_t>& cnt = scratch_.cnt;
  std::vector<Quatf>& crot = scratch_.crot;
  cX.assign(3 * S, 0.0);
  cx.assign(3 * S, 0.0);
  A.assign(9 * S, 0.0);
  cnt.assign(S, 0);
  crot.resize(S);
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = seg_[i];
    ++cnt[c];
    for (int k = 0; k < 3; ++k) {
      cX[3 * c + k] += X[3 * i + k];
      cx[3 * c + k] += x[3 * i + k];
    }
  }
  for (size_t c = 0; c < S; ++c)
    for (int k = 0; k < 3; ++k) {
      cX[3 * c + k] /= double(cnt[c]);
      cx[3 * c + k] /= double(cnt[c]);
    }
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = seg_[i];
    double q[3], p[3];
    for (int k = 0; k < 3; ++k) {
      q[k] = double(x[3 * i + k]) - cx[3 * c + k];
      p[k] = X[3 * i + k] - cX[3 * c + k];
    }
    AddCovariance(q, p, &A[9 * size_t(c)]);
  }
  // warm start: the previous rotation of the component's root (its smallest particle id)
#pragma omp parallel for schedule(dynamic, 256)
  for (int64_t c = 0; c < int64_t(S); ++c) crot[c] = ComponentRotation(&A[9 * size_t(c)], cnt[c], rot_[roots_[c]]);
#pragma omp parallel for schedule(static)
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = seg_[i];
    rot_[i] = crot[c];
    ComponentAnchor(crot[c], &X[3 * i], &cX[3 * c], &cx[3 * c], &anchor_[3 * size_t(i)]);
  }
}

void TransformVertices(int64_t V, const int32_t* owner, const float* offset, const float* rest_normal,
                       const Quatf* rot, const float* anchor, float* pos, float* nrm) {
#pragma omp parallel for schedule(static)
  for (int64_t v = 0; v < V; ++v) TransformVertex(int32_t(v), owner, offset, rest_normal, rot, anchor, pos, nrm);
}

}  // namespace shardmesh
