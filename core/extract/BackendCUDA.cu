// shardmesh: CUDA device discovery and the copy-bandwidth roofline (CudaSession.h).
#include "core/extract/CudaSession.h"

#include <cuda_runtime.h>

#include <cstdio>

namespace shardmesh::cuda {

int DeviceCount() {
  int n = 0;
  if (cudaGetDeviceCount(&n) != cudaSuccess) {
    cudaGetLastError();  // clear the sticky-free error so later calls start clean
    return 0;
  }
  return n;
}

std::string DeviceName() {
  if (DeviceCount() == 0) return "";
  cudaDeviceProp p;
  if (cudaGetDeviceProperties(&p, 0) != cudaSuccess) return "";
  char buf[320];
  std::snprintf(buf, sizeof buf, "%s (sm_%d%d, %.1f GiB)", p.name, p.major, p.minor,
                double(p.totalGlobalMem) / (1024.0 * 1024.0 * 1024.0));
  return buf;
}

namespace {
__global__ void StreamCopy(const float4* __restrict__ in, float4* __restrict__ out, size_t n) {
  for (size_t i = blockIdx.x * size_t(blockDim.x) + threadIdx.x; i < n; i += size_t(gridDim.x) * blockDim.x)
    out[i] = in[i];
}
__global__ void Fill(float4* out, size_t n) {
  for (size_t i = blockIdx.x * size_t(blockDim.x) + threadIdx.x; i < n; i += size_t(gridDim.x) * blockDim.x)
    out[i] = make_float4(float(i & 1023), 1.f, 2.f, 3.f);
}
}  // namespace

int MeasureCopyBandwidth(size_t bytes, int iters, double* memcpy_gbs, double* kernel_gbs, std::string* err) {
  const size_t n = bytes / sizeof(float4);
  float4 *a = nullptr, *b = nullptr;
  cudaEvent_t e0, e1;
  auto fail = [&](cudaError_t c, const char* what) {
    if (err) *err = std::string(what) + ": " + cudaGetErrorString(c);
    cudaFree(a);
    cudaFree(b);
    return c == cudaErrorMemoryAllocation ? kResourceExhausted : kInternal;
  };
  cudaError_t c;
  if ((c = cudaMalloc(&a, n * sizeof(float4))) != cudaSuccess) return fail(c, "cudaMalloc (roofline)");
  if ((c = cudaMalloc(&b, n * sizeof(float4))) != cudaSuccess) return fail(c, "cudaMalloc (roofline)");
  cudaEventCreate(&e0);
  cudaEventCreate(&e1);
  int sms = 132;
  cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, 0);
  Fill<<<sms * 8, 256>>>(a, n);
  // Warm-up, then timed.
  cudaMemcpy(b, a, n * sizeof(float4), cudaMemcpyDeviceToDevice);
  StreamCopy<<<sms * 8, 256>>>(a, b, n);
  if ((c = cudaDeviceSynchronize()) != cudaSuccess) return fail(c, "roofline warm-up");
  float ms = 0;
  cudaEventRecord(e0);
  for (int i = 0; i < iters; ++i) cudaMemcpyAsync(i & 1 ? a : b, i & 1 ? b : a, n * sizeof(float4), cudaMemcpyDeviceToDevice);
  cudaEventRecord(e1);
  cudaEventSynchronize(e1);
  cudaEventElapsedTime(&ms, e0, e1);
  if (memcpy_gbs) *memcpy_gbs = 2.0 * double(n * sizeof(float4)) * iters / (ms * 1e-3) / 1e9;
  cudaEventRecord(e0);
  for (int i = 0; i < iters; ++i) StreamCopy<<<sms * 8, 256>>>(i & 1 ? b : a, i & 1 ? a : b, n);
  cudaEventRecord(e1);
  cudaEventSynchronize(e1);
  cudaEventElapsedTime(&ms, e0, e1);
  if (kernel_gbs) *kernel_gbs = 2.0 * double(n * sizeof(float4)) * iters / (ms * 1e-3) / 1e9;
  if ((c = cudaGetLastError()) != cudaSuccess) return fail(c, "roofline kernels");
  cudaEventDestroy(e0);
  cudaEventDestroy(e1);
  cudaFree(a);
  cudaFree(b);
  return kOk;
}

}  // namespace shardmesh::cuda
