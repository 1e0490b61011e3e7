#include "core/extract/BreakInference.h"

#include "core/extract/BreakInferenceImpl.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

namespace shardmesh {

namespace {
// InferParticleBreaks over the particles [first, last): a portable build and one for CPUs
// with AVX-512, whose 32 vector registers hold the fit's sums that the portable build keeps
// on the stack. The same operations in the same order (no contraction: -ffp-contract=off on
// this library), so the same bits.
int64_t InferRange(int32_t first, int32_t last, const int32_t* off, const int32_t* nbr, const int32_t* id,
                   const uint8_t* br, const Vec3d* X, const float* x, const BreakBounds& b, uint8_t* flags) {
  int64_t any = 0;
  for (int32_t i = first; i < last; ++i) any += InferParticleBreaks(i, off, nbr, id, br, X, x, b, flags);
  return any;
}
__attribute__((target("avx512f"), flatten)) int64_t InferRangeAvx512(int32_t first, int32_t last, const int32_t* off,
                                                                    const int32_t* nbr, const int32_t* id,
                                                                    const uint8_t* br, const Vec3d* X,
                                                                    const float* x, const BreakBounds& b,
                                                                    uint8_t* flags) {
  int64_t any = 0;
  for (int32_t i = first; i < last; ++i) any += InferParticleBreaks(i, off, nbr, id, br, X, x, b, flags);
  return any;
}
}  // namespace

Status CheckBreakThreshold(double threshold, std::string_view option) {
  if (!(threshold >= 0 && threshold <= kMaxBreakThreshold))
    return InvalidArgument("{}: {} must be a number in [0, {}] (a strain, relative to the rest length; 0 = off)",
                           option, threshold, kMaxBreakThreshold);
  return absl::OkStatus();
}

Status InferBreaks(const RestMesh& mesh, const float* positions, size_t num_floats, double threshold,
                   std::vector<uint8_t>& broken, std::vector<int32_t>* newly_broken,
                   BreakInferenceScratch* scratch) {
  if (!(threshold > 0 && threshold <= kMaxBreakThreshold))
    return InvalidArgument("break threshold {} must be in (0, {}]", threshold, kMaxBreakThreshold);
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
  BreakInferenceScratch own;
  BreakInferenceScratch& s = scratch ? *scratch : own;
  s.flags.resize(mesh.bond_adj.size());
  const BreakBounds bounds = MakeBreakBounds(threshold);
  const int32_t* off = mesh.bond_adj_offsets.data();
  const int32_t* nbr = mesh.bond_adj.data();
  const int32_t* id = mesh.bond_adj_id.data();
  const uint8_t* br = broken.data();
  const Vec3d* X = mesh.X.data();
  uint8_t* flags = s.flags.data();
  const int64_t np = int64_t(n);
  int64_t any = 0;
  static const bool avx512 = __builtin_cpu_supports("avx512f") && !std::getenv("SHARDMESH_NO_AVX512");
  const auto range = avx512 ? InferRangeAvx512 : InferRange;
  constexpr int64_t kChunk = 256;
#pragma omp parallel for schedule(static, 1) reduction(+ : any)
  for (int64_t c = 0; c < (np + kChunk - 1) / kChunk; ++c)
    any += range(int32_t(c * kChunk), int32_t(std::min(np, (c + 1) * kChunk)), off, nbr, id, br, X, positions, bounds,
                 flags);
  if (any == 0) return absl::OkStatus();
  // One serial pass in list order; a bond flagged from both ends is taken once.
  s.found.clear();
  for (size_t k = 0; k < s.flags.size(); ++k) {
    if (!(s.flags[k] & kBreakFlag)) continue;
    const int32_t b = id[k];
    if (broken[size_t(b)]) continue;
    broken[size_t(b)] = 1;
    s.found.push_back(b);
  }
  std::sort(s.found.begin(), s.found.end());
  if (newly_broken) newly_broken->insert(newly_broken->end(), s.found.begin(), s.found.end());
  return absl::OkStatus();
}

}  // namespace shardmesh
