// shardmesh: break inference on the device (core/extract/BreakInference.h's criterion), the
// CPU's per-particle body (BreakInferenceImpl.h) in a thread a particle. The session's own
// device arrays are read; the flags and the list are the caller's buffers
// (cuda::Session::InferBreaks, which owns and counts them).
#include "core/extract/BreakInferenceCUDA.h"

#include "core/extract/BreakInferenceImpl.h"

#include <cub/device/device_select.cuh>
#include <thrust/iterator/counting_iterator.h>

namespace shardmesh::cuda {
namespace {

constexpr int kBlock = 256;
unsigned Grid(int64_t n) { return unsigned((n + kBlock - 1) / kBlock); }

// Particle i's list entries flagged (InferParticleBreaks); each flagged entry marks its bond.
// Both ends of a bond may mark it: they write the same byte.
__global__ void KInferParticles(InferArgs a, BreakBounds b) {
  const int32_t i = int32_t(blockIdx.x * int64_t(blockDim.x) + threadIdx.x);
  if (i >= a.N) return;
  const Vec3d* X = reinterpret_cast<const Vec3d*>(a.X);
  if (InferParticleBreaks(i, a.bond_off, a.bond_nbr, a.bond_id, a.bond_broken, X, a.x, b, a.entry_flags) == 0) return;
  for (int32_t k = a.bond_off[i]; k < a.bond_off[i + 1]; ++k)
    if (a.entry_flags[k] & kBreakFlag) a.bond_found[a.bond_id[k]] = 1;
}

}  // namespace

size_t InferScratchBytes(int32_t num_bonds) {
  size_t bytes = 0;
  cub::DeviceSelect::Flagged(nullptr, bytes, thrust::counting_iterator<int32_t>(0), static_cast<const uint8_t*>(nullptr),
                             static_cast<int32_t*>(nullptr), static_cast<int32_t*>(nullptr), num_bonds);
  return bytes;
}

cudaError_t LaunchInferBreaks(const InferArgs& a, double threshold, cudaStream_t s) {
  if (a.N == 0) return cudaMemsetAsync(a.found_count, 0, sizeof(int32_t), s);
  cudaMemsetAsync(a.bond_found, 0, size_t(a.B), s);
  KInferParticles<<<Grid(a.N), kBlock, 0, s>>>(a, MakeBreakBounds(threshold));
  // the marked bonds' ids, ascending (a stable selection over 0..B-1)
  size_t bytes = a.scratch_bytes;
  return cub::DeviceSelect::Flagged(a.scratch, bytes, thrust::counting_iterator<int32_t>(0), a.bond_found, a.found,
                                    a.found_count, a.B, s);
}

}  // namespace shardmesh::cuda
