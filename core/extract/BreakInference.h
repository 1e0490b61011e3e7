// shardmesh: break inference from stretch, for simulators that export positions only
// (issue "The service"; docs/fracture-surface-spec.md section 1: breaks never heal).
//
// A bond (i, j) with rest length L = |X_i - X_j| breaks in the first frame where its strain
//     s = |x_i - x_j| / L - 1
// exceeds a threshold S (dimensionless). Breaks are sticky: a bond once broken stays broken
// even when it is compressed again. The CLI (LAMMPS replay), the cache reader and the server
// all call this one function.
//
// Shapes (N particles, B bonds):
//   X            N       rest positions (RestMesh::X)
//   bonds        B x 2   RestMesh::bonds
//   positions    N x 3   float32 world positions of the frame
//   broken       B       1 = broken so far; updated in place
#pragma once

#include "core/common/Status.h"
#include "core/mesh/RestMesh.h"

#include <cstdint>
#include <vector>

namespace shardmesh {

/// Appends to `newly_broken` (ascending) the ids of the bonds not yet marked in `broken`
/// whose strain in this frame exceeds `threshold`, and marks them. Bonds of zero rest length
/// never break by stretch. Errors (nothing changed): threshold not finite or <= 0,
/// `broken.size() != bonds`, `num_floats != 3 N`, a non-finite coordinate (naming the
/// particle).
Status InferBreaks(const RestMesh& mesh, const float* positions, size_t num_floats,
                   double threshold, std::vector<uint8_t>& broken,
                   std::vector<int32_t>* newly_broken);

}  // namespace shardmesh
