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
/// A saved state against the session it is restored into: sizes, finite proper rotations, and
/// no bond that is broken now but intact in the state (breaks never heal). Returns the
/// rotations as quaternions.
StatusOr<std::vector<Quatf>> CheckState(const Extractor::State& s, const RestMesh& mesh,
                                        const std::vector<uint8_t>& bond_broken_now);

}  // namespace shardmesh
