#include "core/extract/FrameChecks.h"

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

StatusOr<std::vector<Quatf>> CheckState(const Extractor::State& s, const RestMesh& mesh,
                                        const std::vector<uint8_t>& now) {
  const int32_t N = mesh.num_particles(), B = mesh.num_bonds();
  if (s.bond_broken.size() != size_t(B))
    return InvalidArgument("state: {} bond flags for {} bonds", s.bond_broken.size(), B);
  if (s.rotations.size() != 9 * size_t(N))
    return InvalidArgument("state: {} rotation floats for {} particles", s.rotations.size(), N);
  if (!s.last_positions.empty()) {
    const Status st = ValidatePositions(s.last_positions.data(), s.last_positions.size(), N);
    if (!st.ok()) return InvalidArgument("state: last-positions: {}", std::string(st.message()));
  }
  std::vector<Quatf> q(static_cast<size_t>(N));
  for (int32_t i = 0; i < N; ++i) {
    Mat3d R;
    for (int k = 0; k < 9; ++k) {
      R.m[k] = s.rotations[9 * size_t(i) + k];
      if (!std::isfinite(R.m[k])) return InvalidArgument("state: rotation of particle {} is not finite", i);
    }
    if (std::abs(Determinant(R) - 1.0) > 1e-3)
      return InvalidArgument("state: rotation of particle {} is not a rotation (det {})", i, Determinant(R));
    q[size_t(i)] = ExtractRotation(R, Quatf{1, 0, 0, 0});
  }
  for (int32_t b = 0; b < B; ++b)
    if (now[size_t(b)] && !s.bond_broken[size_t(b)])
      return FailedPrecondition("state: bond {} is broken in this session but intact in the state (breaks never heal)", b);
  return q;
}

}  // namespace shardmesh
