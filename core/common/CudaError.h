// shardmesh: how the CUDA sessions (extraction: core/extract/CudaSession, simulation:
// sim/CudaSim) report errors: a code and a message naming the step, the first error kept.
//
// The codes are plain C++ (host headers include this file); ErrorState needs the CUDA runtime
// and exists only in .cu translation units (include <cuda_runtime.h> before this header).
#pragma once

#include <string>

namespace shardmesh::cuda {

enum Code : int { kOk = 0, kResourceExhausted = 1, kInternal = 2 };

#ifdef __CUDACC__
/// The first CUDA error of a session: `code` (kResourceExhausted for an allocation failure,
/// else kInternal) and `err` ("<prefix><what>: <CUDA's message>"). Fail() returns false so
/// that callers can write `return Fail(c, "step")`.
struct ErrorState {
  int code = kOk;
  std::string err;
  const char* prefix = "cuda: ";

  bool Fail(cudaError_t c, const char* what) {
    if (code != kOk) return false;
    code = c == cudaErrorMemoryAllocation ? kResourceExhausted : kInternal;
    err = std::string(prefix) + what + ": " + cudaGetErrorString(c);
    cudaGetLastError();
    return false;
  }
  bool Check(const char* what) {
    const cudaError_t c = cudaGetLastError();
    return c == cudaSuccess ? true : Fail(c, what);
  }
};
#endif

}  // namespace shardmesh::cuda
