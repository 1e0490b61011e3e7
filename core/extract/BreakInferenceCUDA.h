// shardmesh: the device driver of break inference (BreakInferenceCUDA.cu). Plain structs and
// the CUDA runtime's types only, like CudaSession.h: host code and .cu files share it.
//
// One launch over the particles (a thread a particle, InferParticleBreaks of
// BreakInferenceImpl.h, the CPU's body), then the ids of the bonds found, ascending, by a
// stable selection. Same criterion, same arithmetic (no FMA contraction), so the same bonds as
// the CPU's InferBreaks.
#pragma once

#include <cuda_runtime.h>

#include <cstddef>
#include <cstdint>

namespace shardmesh::cuda {

/// Device arrays (N particles, B bonds, K = bond_off[N] list entries).
struct InferArgs {
  int32_t N = 0, B = 0;
  const double* X = nullptr;           ///< N x 3 rest positions
  const float* x = nullptr;            ///< N x 3 world positions of the frame
  const int32_t* bond_off = nullptr;   ///< N + 1, the bond CSR
  const int32_t* bond_nbr = nullptr;   ///< K
  const int32_t* bond_id = nullptr;    ///< K
  const uint8_t* bond_broken = nullptr;  ///< B, nonzero = broken before the inference
  uint8_t* entry_flags = nullptr;      ///< K, scratch
  uint8_t* bond_found = nullptr;       ///< B, scratch: 1 = found broken now
  int32_t* found = nullptr;            ///< B: out, the ids found, ascending
  int32_t* found_count = nullptr;      ///< 1: out, how many
  void* scratch = nullptr;             ///< InferScratchBytes(B) bytes
  size_t scratch_bytes = 0;
};

/// Bytes of temporary storage the selection needs for `num_bonds` bonds.
size_t InferScratchBytes(int32_t num_bonds);
/// Enqueues the inference at `threshold` (> 0) on stream `s`.
cudaError_t LaunchInferBreaks(const InferArgs& a, double threshold, cudaStream_t s);

}  // namespace shardmesh::cuda
