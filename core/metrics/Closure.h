// shardmesh: closure of a triangle set on vertex identities (spec section 5, properties 2,
// 3, 5): every occurrence of a directed edge (u, v) must be matched by exactly one
// occurrence of (v, u), i.e. each undirected edge is used as often in one direction as in
// the other. Across a mesh, several partial cracks can end on the same intact edge (each
// tet's hinge front along it), so an edge may be used by more than two triangles while the
// surface is still closed: such edges are counted as non-manifold, not as holes.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace shardmesh {

struct ClosureReport {
  int64_t directed_edges = 0;  ///< 3 x triangles
  int64_t unmatched = 0;       ///< directed-edge occurrences left without an opposite one
  int64_t nonmanifold = 0;     ///< undirected edges used by more than two triangles
  bool closed() const { return unmatched == 0; }
  /// Share of directed-edge occurrences that are matched (1 when closed).
  double matched_share() const {
    return directed_edges ? 1.0 - double(unmatched) / double(directed_edges) : 1.0;
  }
  std::string first_problem;  ///< e.g. "edge 12->40 unmatched"
};

/// indices: T x 3 vertex ids (any integer type widened to int64).
ClosureReport CheckClosure(const std::vector<int64_t>& indices);
ClosureReport CheckClosure(const std::vector<uint32_t>& indices);

}  // namespace shardmesh
