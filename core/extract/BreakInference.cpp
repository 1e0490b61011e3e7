#include "core/extract/BreakInference.h"

#include <cmath>

namespace shardmesh {

Status InferBreaks(const RestMesh& mesh, const float* positions, size_t num_floats,
                   double threshold, std::vector<uint8_t>& broken,
                   std::vector<int32_t>* newly_broken) {
  if (!std::isfinite(threshold) || threshold <= 0)
    return InvalidArgument("break stretch threshold {} must be finite and > 0", threshold);
  const size_t n = mesh.X.size();
  if (num_floats != 3 * n)
    return InvalidArgument("positions hold {} floats, expected 3 x {} particles = {}", num_floats, n,
                           3 * n);
  if (broken.size() != mesh.bonds.size())
    return InvalidArgument("broken bits hold {} entries, expected {} bonds", broken.size(),
                           mesh.bonds.size());
  for (size_t i = 0; i < num_floats; ++i)
    if (!std::isfinite(positions[i]))
      return InvalidArgument("particle {}: coordinate {} is not finite", i / 3, "xyz"[i % 3]);
  for (size_t b = 0; b < mesh.bonds.size(); ++b) {
    if (broken[b]) continue;
    const int32_t i = mesh.bonds[b][0], j = mesh.bonds[b][1];
    const Vec3d d0 = mesh.X[size_t(i)] - mesh.X[size_t(j)];
    const double rest = Norm(d0);
    if (!(rest > 0)) continue;
    const Vec3d xi{positions[3 * size_t(i)], positions[3 * size_t(i) + 1], positions[3 * size_t(i) + 2]};
    const Vec3d xj{positions[3 * size_t(j)], positions[3 * size_t(j) + 1], positions[3 * size_t(j) + 2]};
    if (Norm(xi - xj) / rest - 1.0 > threshold) {
      broken[b] = 1;
      if (newly_broken) newly_broken->push_back(int32_t(b));
    }
  }
  return absl::OkStatus();
}

}  // namespace shardmesh
