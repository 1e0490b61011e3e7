// shardmesh: disjoint sets (union-find with path halving), the one place components of
// particles, vertices or tets are computed. A set's root is its smallest member, so labels
// do not depend on the order of the unions.
#pragma once

#include <array>
#include <cstdint>
#include <numeric>
#include <vector>

namespace shardmesh {

class DisjointSets {
 public:
  explicit DisjointSets(size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }
  int32_t Find(int32_t a) {
    while (parent_[size_t(a)] != a) a = parent_[size_t(a)] = parent_[size_t(parent_[size_t(a)])];
    return a;
  }
  void Unite(int32_t a, int32_t b) {
    a = Find(a);
    b = Find(b);
    if (a < b) parent_[size_t(b)] = a;
    else if (b < a) parent_[size_t(a)] = b;
  }

 private:
  std::vector<int32_t> parent_;
};

/// Components of n items joined by `pairs`, skipping pair k where skip[k] != 0 (skip may be
/// empty): comp[i] = smallest item in i's component.
inline std::vector<int32_t> PairComponents(int32_t n, const std::vector<std::array<int32_t, 2>>& pairs,
                                           const std::vector<uint8_t>& skip = {}) {
  DisjointSets d(static_cast<size_t>(n));
  for (size_t k = 0; k < pairs.size(); ++k)
    if (skip.empty() || !skip[k]) d.Unite(pairs[k][0], pairs[k][1]);
  std::vector<int32_t> comp(static_cast<size_t>(n));
  for (int32_t i = 0; i < n; ++i) comp[size_t(i)] = d.Find(i);
  return comp;
}

}  // namespace shardmesh
