// shardmesh: run-time backend choice (auto | cpu | cuda), with the reason, for the log.
#pragma once

#include "core/common/Device.h"
#include "core/common/Status.h"
#include "core/extract/Extractor.h"

#include <string>

namespace shardmesh {

/// Number of usable CUDA devices (0 in a build without CUDA or on a machine without a GPU).
int CudaDeviceCount();
/// True when this build contains the CUDA backend.
bool BuiltWithCuda();

/// Resolves a request: Auto -> Cuda when built with it and a GPU is present, else Cpu.
/// Cuda explicitly requested but unavailable is FailedPrecondition. `reason` says why.
StatusOr<Device> ChooseDevice(BackendChoice choice, std::string* reason);

StatusOr<BackendChoice> ParseBackend(const std::string& s);  ///< auto|cpu|cuda

}  // namespace shardmesh
