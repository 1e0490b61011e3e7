#include "core/extract/Backend.h"

#ifdef SHARDMESH_HAVE_CUDA
#include "core/extract/CudaSession.h"  // cuda::DeviceCount, in BackendCUDA.cu
#endif

namespace shardmesh {

bool BuiltWithCuda() {
#ifdef SHARDMESH_HAVE_CUDA
  return true;
#else
  return false;
#endif
}

int CudaDeviceCount() {
#ifdef SHARDMESH_HAVE_CUDA
  return cuda::DeviceCount();
#else
  return 0;
#endif
}

StatusOr<Device> ChooseDevice(BackendChoice choice, std::string* reason) {
  std::string why;
  Device d = Device::Cpu;
  const int n = CudaDeviceCount();
  if (choice == BackendChoice::Cpu) {
    why = "cpu backend requested";
  } else if (!BuiltWithCuda()) {
    if (choice == BackendChoice::Cuda) return FailedPrecondition("cuda backend requested, but this build has no CUDA (SHARDMESH_CUDA=OFF or no nvcc at build time)");
    why = "cpu backend: this build has no CUDA";
  } else if (n == 0) {
    if (choice == BackendChoice::Cuda) return FailedPrecondition("cuda backend requested, but no CUDA device is present");
    why = "cpu backend: no CUDA device present";
  } else {
    d = Device::Cuda;
    why = fmt::format("cuda backend: {} CUDA device(s) present", n);
  }
  if (reason) *reason = why;
  return d;
}

StatusOr<BackendChoice> ParseBackend(const std::string& s) {
  if (s == "auto") return BackendChoice::Auto;
  if (s == "cpu") return BackendChoice::Cpu;
  if (s == "cuda") return BackendChoice::Cuda;
  return InvalidArgument("unknown backend '{}' (expected auto, cpu or cuda)", s);
}

}  // namespace shardmesh
