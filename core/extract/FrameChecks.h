// shardmesh: the checks every backend's Extractor runs before it touches session state, so
// that a bad frame or a bad saved state is rejected with the same message everywhere and
// leaves the session as it was.
#pragma once

#include "core/common/Status.h"
#include "core/extract/Extractor.h"
#include "core/extract/TransformImpl.h"

#include <vector>

namespace shardmesh {

/// positions: 3N finite floats. Errors name the particle and coordinate.
Status ValidatePositions(const float* x, size_t num_floats, int32_t num_particles);
/// Newly broken bond ids: each in [0, B). Errors name the id and its entry.
Status ValidateBrokenBonds(const std::vector<int32_t>& ids, int32_t num_bonds);
/// A Feed's inference: a threshold CheckBreakThreshold accepts (0: none).
Status CheckInference(const FeedInference& infer);
/// Rotations as a state holds them: the quaternions' floats (w, x, y, z), N x 4.
std::vector<float> QuatsToFloats(const std::vector<Quatf>& q);
/// Rotations given as row-major 3x3 matrices (N x 9; state dirs written before the state held
/// quaternions) as a state's quaternions (the nearest rotation of each). Errors name the
/// particle whose matrix is not finite or not a rotation.
StatusOr<std::vector<float>> QuatFloatsFromMatrices(const std::vector<float>& R);
/// A saved state against the session it is restored into: sizes, finite unit quaternions, and
/// no bond that is broken now but intact in the state (breaks never heal). Returns the
/// rotations as quaternions.
StatusOr<std::vector<Quatf>> CheckState(const Extractor::State& s, const RestMesh& mesh,
                                        const std::vector<uint8_t>& bond_broken_now);

}  // namespace shardmesh
