// shardmesh: host/device portability for the kernel bodies shared by the CPU and CUDA backends.
//
// A kernel body is an inline function marked SHARDMESH_HD in a *Impl.h header. It includes
// only this header, Vec.h and plain structs: no CGAL, gRPC, protobuf or STL containers, so
// that nvcc compiles it as it is (see docs/design.md, "One kernel body").
#pragma once

#if defined(__CUDACC__)
#define SHARDMESH_HD __host__ __device__ __forceinline__
#else
#define SHARDMESH_HD inline
#endif

namespace shardmesh {

/// Where work runs. Cpu is always there; Cuda only in builds with SHARDMESH_CUDA and on a
/// machine with a GPU (see core/extract/Backend.h for the run-time choice).
enum class Device { Cpu, Cuda };

inline const char* DeviceName(Device d) { return d == Device::Cpu ? "cpu" : "cuda"; }

}  // namespace shardmesh
