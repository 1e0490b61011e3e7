#include "core/extract/BreakInference.h"

#include "core/extract/BreakInferenceImpl.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>

namespace shardmesh {

namespace {
// The particles [first, last): certified ones (BreakCertificate) are skipped, the others take
// InferParticleBreaks; hit[i] marks those with a flagged entry. Counts go to counts[0..2]:
// entries flagged, particles certified, certifiable particles not certified. A portable build
// and one for CPUs with AVX-512, whose 32 vector registers hold the fit's sums that the
// portable build keeps on the stack: the same operations in the same order (no contraction:
// -ffp-contract=off on this library), so the same bits.
struct RangeArgs {
  const int32_t *off, *nbr, *id;
  const uint8_t* br;
  const Vec3d* X;
  const float* x;
  BreakBounds b;
  const BreakCertificate* cert;  // null: no fast path
  uint8_t* flags;
};
/// Chunk c (particles [first, last)); returns whether an entry was flagged.
inline bool InferRangeBody(int64_t c, int32_t first, int32_t last, const RangeArgs& a, int64_t counts[3]) {
  int64_t flagged = 0;
  if (a.cert && a.cert->ChunkCertified(c)) {  // rigid pieces: only the uncertifiable remain
    int32_t full = 0;
    for (const int32_t* i = a.cert->ChunkFullBegin(c); i != a.cert->ChunkFullEnd(c); ++i, ++full)
      flagged += InferParticleBreaks(*i, a.off, a.nbr, a.id, a.br, a.X, a.x, a.b, a.flags);
    counts[0] += flagged;
    counts[1] += last - first - full;
    return flagged > 0;
  }
  for (int32_t i = first; i < last; ++i) {
    if (a.cert && a.cert->Certified(i)) {
      ++counts[1];
      continue;
    }
    if (a.cert && a.cert->Certifiable(i)) ++counts[2];
    flagged += InferParticleBreaks(i, a.off, a.nbr, a.id, a.br, a.X, a.x, a.b, a.flags);
  }
  counts[0] += flagged;
  return flagged > 0;
}
bool InferRange(int64_t c, int32_t first, int32_t last, const RangeArgs& a, int64_t counts[3]) {
  return InferRangeBody(c, first, last, a, counts);
}
__attribute__((target("avx512f"), flatten)) bool InferRangeAvx512(int64_t c, int32_t first, int32_t last,
                                                                 const RangeArgs& a, int64_t counts[3]) {
  return InferRangeBody(c, first, last, a, counts);
}

/// The index of the first NaN or infinity among v[0, n), or n: blocks tested without branches
/// (all exponent bits set) in parallel, the first bad block searched.
size_t FirstNonFinite(const float* v, size_t n) {
  constexpr int64_t kBlock = 4096;
  const int64_t blocks = (int64_t(n) + kBlock - 1) / kBlock;
  int64_t first_bad = blocks;
#pragma omp parallel for schedule(static) reduction(min : first_bad)
  for (int64_t b = 0; b < blocks; ++b) {
    const size_t e = std::min(n, size_t(b + 1) * size_t(kBlock));
    uint32_t bad = 0;
    for (size_t i = size_t(b) * size_t(kBlock); i < e; ++i) {
      uint32_t u;
      std::memcpy(&u, v + i, 4);
      bad |= (u & 0x7f800000u) == 0x7f800000u ? 1u : 0u;
    }
    if (bad) first_bad = std::min(first_bad, b);
  }
  for (size_t i = size_t(first_bad) * size_t(kBlock); i < n; ++i)
    if (!std::isfinite(v[i])) return i;
  return n;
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
  BreakInferenceScratch own;
  BreakInferenceScratch& s = scratch ? *scratch : own;
  // The certificate pays off from frame to frame; its pass over the positions also tells
  // whether they are all finite.
  const bool certify = scratch && s.certify;
  if (!(certify ? s.certificate.Prepare(mesh, broken, positions, threshold) : true) ||
      (!certify && FirstNonFinite(positions, num_floats) < num_floats)) {
    const size_t bad = FirstNonFinite(positions, num_floats);
    return InvalidArgument("particle {}: coordinate {} is not finite", bad / 3, "xyz"[bad % 3]);
  }
  s.flags.resize(mesh.bond_adj.size());
  const RangeArgs args{mesh.bond_adj_offsets.data(), mesh.bond_adj.data(), mesh.bond_adj_id.data(), broken.data(),
                       mesh.X.data(), positions, MakeBreakBounds(threshold), certify ? &s.certificate : nullptr,
                       s.flags.data()};
  const int64_t np = int64_t(n);
  constexpr int64_t kChunk = BreakCertificate::kChunk;
  const int64_t chunks = (np + kChunk - 1) / kChunk;
  s.hit.resize(size_t(chunks));
  int64_t flagged = 0, certified = 0, missed = 0;
  static const bool avx512 = __builtin_cpu_supports("avx512f") && !std::getenv("SHARDMESH_NO_AVX512");
  const auto range = avx512 ? InferRangeAvx512 : InferRange;
#pragma omp parallel for schedule(static, 1) reduction(+ : flagged, certified, missed)
  for (int64_t c = 0; c < chunks; ++c) {
    int64_t counts[3] = {0, 0, 0};
    s.hit[size_t(c)] = range(c, int32_t(c * kChunk), int32_t(std::min(np, (c + 1) * kChunk)), args, counts) ? 1 : 0;
    flagged += counts[0];
    certified += counts[1];
    missed += counts[2];
  }
  if (certify) s.certificate.Record(certified, missed);
  if (flagged == 0) return absl::OkStatus();
  // One serial pass in list order over the chunks with a flag (the flags of the particles
  // the certificate skipped are stale); a bond flagged from both ends is taken once.
  s.found.clear();
  const int32_t* off = args.off;
  for (int64_t c = 0; c < chunks; ++c) {
    if (!s.hit[size_t(c)]) continue;
    for (int32_t i = int32_t(c * kChunk); i < int32_t(std::min(np, (c + 1) * kChunk)); ++i) {
      if (certify && s.certificate.Certified(i)) continue;
      for (int32_t k = off[i]; k < off[i + 1]; ++k) {
        if (!(s.flags[size_t(k)] & kBreakFlag)) continue;
        const int32_t b = args.id[k];
        if (broken[size_t(b)]) continue;
        broken[size_t(b)] = 1;
        s.found.push_back(b);
      }
    }
  }
  std::sort(s.found.begin(), s.found.end());
  if (newly_broken) newly_broken->insert(newly_broken->end(), s.found.begin(), s.found.end());
  return absl::OkStatus();
}

}  // namespace shardmesh
