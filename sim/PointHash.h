// shardmesh simulator: "is any of these points within r of p", for a fixed point set queried
// many times (the skin particles near the rest surface, Simulator::BuildSkin; the interior
// damage that no damaged surface particle shows, HiddenInteriorDamage). The points are hashed in
// cubic cells of side r (the contact grid's GridCoord / PackCell), so a query looks at 27 cells.
// A planar test (distance in two of the axes) adds and queries its points with the third
// coordinate zeroed.
#pragma once

#include "core/common/Vec.h"
#include "sim/PeridynamicsImpl.h"

#include <cstdint>
#include <unordered_map>
#include <vector>

namespace shardmesh::sim {

class PointHash {
 public:
  explicit PointHash(double r) : r_(r), inv_(1 / r) {}

  void Add(const Vec3d& p) { cells_[Key(p, 0, 0, 0)].push_back(p); }

  /// Whether some added point lies within r of p (|q - p| <= r).
  bool AnyWithin(const Vec3d& p) const {
    for (int a = -1; a <= 1; ++a)
      for (int b = -1; b <= 1; ++b)
        for (int c = -1; c <= 1; ++c) {
          const auto it = cells_.find(Key(p, a, b, c));
          if (it == cells_.end()) continue;
          for (const Vec3d& q : it->second)
            if (Norm(q - p) <= r_) return true;
        }
    return false;
  }

 private:
  int64_t Key(const Vec3d& p, int a, int b, int c) const {
    return PackCell(GridCoord(p.x, inv_) + a, GridCoord(p.y, inv_) + b, GridCoord(p.z, inv_) + c);
  }
  double r_, inv_;
  std::unordered_map<int64_t, std::vector<Vec3d>> cells_;
};

}  // namespace shardmesh::sim
