// shardmesh: closure of a triangle set on vertex identities (spec section 5, properties 2,
// 3, 5): every directed edge (u, v) must be matched by exactly one (v, u).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace shardmesh {

struct ClosureReport {
  int64_t directed_edges = 0;  ///< 3 x triangles
  int64_t unmatched = 0;       ///< directed edges with no opposite
  int64_t duplicated = 0;      ///< directed edges present more than once
  bool closed() const { return unmatched == 0 && duplicated == 0; }
  /// Share of directed edges that are matched exactly once (1 when closed).
  double matched_share() const {
    return directed_edges ? 1.0 - double(unmatched + duplicated) / double(directed_edges) : 1.0;
  }
  std::string first_problem;  ///< e.g. "edge 12->40 unmatched"
};

/// indices: T x 3 vertex ids (any integer type widened to int64).
ClosureReport CheckClosure(const std::vector<int64_t>& indices);
ClosureReport CheckClosure(const std::vector<uint32_t>& indices);

}  // namespace shardmesh
