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
  if (method_ == TransformMethod::PerComponent) comp_ = BondComponents(mesh_, bond_broken);
}

void Transformer::Fit(const float* x, const std::vector<uint8_t>& bond_broken) {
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
#pragma omp parallel for schedule(dynamic, 2048)
    for (int32_t i = 0; i < N; ++i) rot_[i] = FitParticleRotation(i, off, nbr, bid, br, X, x, rot_[i]);
    std::copy(x, x + 3 * size_t(N), anchor_.begin());
    return;
  }
  // Per component: one Kabsch fit about the centroids (serial sums in particle order, so the
  // result does not depend on the thread count).
  std::vector<double> cX(3 * size_t(N), 0.0), cx(3 * size_t(N), 0.0), A(9 * size_t(N), 0.0);
  std::vector<int32_t> cnt(N, 0);
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = comp_[i];
    ++cnt[c];
    for (int k = 0; k < 3; ++k) {
      cX[3 * c + k] += X[3 * i + k];
      cx[3 * c + k] += x[3 * i + k];
    }
  }
  for (int32_t c = 0; c < N; ++c)
    if (cnt[c])
      for (int k = 0; k < 3; ++k) {
        cX[3 * c + k] /= cnt[c];
        cx[3 * c + k] /= cnt[c];
      }
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = comp_[i];
    double q[3], p[3];
    for (int k = 0; k < 3; ++k) {
      q[k] = double(x[3 * i + k]) - cx[3 * c + k];
      p[k] = X[3 * i + k] - cX[3 * c + k];
    }
    AddCovariance(q, p, &A[9 * size_t(c)]);
  }
  std::vector<Quatf> crot(N);
#pragma omp parallel for schedule(dynamic, 256)
  for (int32_t c = 0; c < N; ++c)
    if (cnt[c]) crot[c] = ComponentRotation(&A[9 * size_t(c)], cnt[c], rot_[c]);
#pragma omp parallel for schedule(static)
  for (int32_t i = 0; i < N; ++i) {
    const int32_t c = comp_[i];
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
