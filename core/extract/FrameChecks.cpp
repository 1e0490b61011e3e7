#include "core/extract/FrameChecks.h"

#include "core/extract/BreakInference.h"

#include <cmath>

namespace shardmesh {

Status ValidatePositions(const float* x, size_t n, int32_t N) {
  if (n != 3 * size_t(N))
    return InvalidArgument("positions: expected 3 x {} = {} floats, got {}", N, 3 * size_t(N), n);
  if (n && !x) return InvalidArgument("positions: null buffer");
  for (size_t k = 0; k < n; ++k)
    if (!std::isfinite(x[k]))
      return InvalidArgument("positions: particle {} has a non-finite coordinate {} = {}", k / 3, "xyz"[k % 3], x[k]);
  return absl::OkStatus();
}

Status ValidateBrokenBonds(const std::vector<int32_t>& ids, int32_t B) {
  for (size_t k = 0; k < ids.size(); ++k)
    if (ids[k] < 0 || ids[k] >= B)
      return InvalidArgument("broken bonds: id {} (entry {}) out of range [0, {})", ids[k], k, B);
  return absl::OkStatus();
}

Status CheckInference(const FeedInference& infer) {
  return CheckBreakThreshold(infer.threshold, "break inference threshold");
}

std::vector<float> QuatsToFloats(const std::vector<Quatf>& q) {
  std::vector<float> f(4 * q.size());
  for (size_t i = 0; i < q.size(); ++i) {
    f[4 * i] = q[i].w;
    f[4 * i + 1] = q[i].x;
    f[4 * i + 2] = q[i].y;
    f[4 * i + 3] = q[i].z;
  }
  return f;
}

StatusOr<std::vector<float>> QuatFloatsFromMatrices(const std::vector<float>& R) {
  if (R.size() % 9) return InvalidArgument("rotation matrices: {} floats, not a multiple of 9", R.size());
  std::vector<Quatf> q(R.size() / 9);
  for (size_t i = 0; i < q.size(); ++i) {
    Mat3d M;
    for (int k = 0; k < 9; ++k) {
      M.m[k] = R[9 * i + size_t(k)];
      if (!std::isfinite(M.m[k])) return InvalidArgument("state: rotation of particle {} is not finite", i);
    }
    if (std::abs(Determinant(M) - 1.0) > 1e-3)
      return InvalidArgument("state: rotation of particle {} is not a rotation (det {})", i, Determinant(M));
    q[i] = ExtractRotation(M, Quatf{1, 0, 0, 0});
  }
  return QuatsToFloats(q);
}

StatusOr<std::vector<Quatf>> CheckState(const Extractor::State& s, const RestMesh& mesh,
                                        const std::vector<uint8_t>& now) {
  const int32_t N = mesh.num_particles(), B = mesh.num_bonds();
  if (s.bond_broken.size() != size_t(B))
    return InvalidArgument("state: {} bond flags for {} bonds", s.bond_broken.size(), B);
  if (s.rotations.size() != 4 * size_t(N))
    return InvalidArgument("state: {} rotation floats for {} particles (4 a particle: a quaternion)",
                           s.rotations.size(), N);
  if (!s.last_positions.empty()) {
    const Status st = ValidatePositions(s.last_positions.data(), s.last_positions.size(), N);
    if (!st.ok()) return InvalidArgument("state: last-positions: {}", std::string(st.message()));
  }
  std::vector<Quatf> q(static_cast<size_t>(N));
  for (int32_t i = 0; i < N; ++i) {
    const float* r = &s.rotations[4 * size_t(i)];
    double n2 = 0;
    for (int k = 0; k < 4; ++k) {
      if (!std::isfinite(r[k])) return InvalidArgument("state: rotation of particle {} is not finite", i);
      n2 += double(r[k]) * r[k];
    }
    if (std::abs(n2 - 1.0) > 1e-3)
      return InvalidArgument("state: rotation of particle {} is not a unit quaternion (norm^2 {})", i, n2);
    q[size_t(i)] = Quatf{r[0], r[1], r[2], r[3]};
  }
  for (int32_t b = 0; b < B; ++b)
    if (now[size_t(b)] && !s.bond_broken[size_t(b)])
      return FailedPrecondition("state: bond {} is broken in this session but intact in the state (breaks never heal)", b);
  return q;
}

}  // namespace shardmesh
