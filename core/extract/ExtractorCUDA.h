// shardmesh: the CUDA Extractor (issue 4): the same extraction as the CPU backend, with the
// session state resident on the GPU (core/extract/CudaSession.h says what lives there and how
// the topology step runs). Same triangles over the same vertex ids as the CPU; positions equal
// to float rounding.
//
// Where each step runs:
//   break inference     device, when the session infers breaks (Session::InferBreaks)
//   topology step       device (EmitImpl.h bodies, CUB scans)
//   per-particle fit    device (FitParticleRotation, TransformImpl.h)
//   per-component fit   device (Session::FitComponents): union-find labels when bonds broke, the
//                       particles sorted by component (CUB radix sort), the centroid and
//                       covariance sums per component (CUB ReduceByKey), one rotation and the
//                       anchors per component (AddCovariance, ComponentRotation, ComponentAnchor:
//                       TransformImpl.h, the CPU's bodies)
//   translation only    device
//   vertex positions    device (TransformVertexOf)
// A CUDA error in the middle of a Feed (e.g. the device running out of memory) leaves the
// session unusable: later calls return the same error.
#pragma once

#include "core/extract/Extractor.h"

#include <memory>

namespace shardmesh {

/// Creates a CUDA extractor. Fails with FailedPrecondition in a build without CUDA or on a
/// machine without a GPU; with ResourceExhausted when device memory (or `max_device_bytes`,
/// 0 = no bound beyond the card) does not suffice. Options are validated by Extractor::Create.
StatusOr<std::unique_ptr<Extractor>> CreateCudaExtractor(std::shared_ptr<const RestMesh> mesh,
                                                        ExtractOptions options, size_t max_device_bytes = 0);

/// Device memory held by a CUDA extractor's session, in bytes (0 for other extractors).
size_t CudaDeviceBytes(const Extractor& ex);

namespace cuda {
class Session;
}
/// The device session of a CUDA extractor (null for others), for benchmarks that time single
/// steps (cuda::Session::RederiveAll, BreakEdges, FitRotations, TransformVertices).
cuda::Session* CudaSessionOf(Extractor& ex);

}  // namespace shardmesh
