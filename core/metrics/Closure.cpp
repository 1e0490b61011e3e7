#include "core/metrics/Closure.h"

#include <algorithm>
#include <utility>

namespace shardmesh {

ClosureReport CheckClosure(const std::vector<int64_t>& idx) {
  ClosureReport r;
  std::vector<std::pair<int64_t, int64_t>> d;
  d.reserve(idx.size());
  for (size_t t = 0; t + 2 < idx.size(); t += 3)
    for (int k = 0; k < 3; ++k) d.push_back({idx[t + k], idx[t + (k + 1) % 3]});
  r.directed_edges = int64_t(d.size());
  std::sort(d.begin(), d.end());
  for (size_t i = 0; i < d.size();) {
    size_t j = i;
    while (j < d.size() && d[j] == d[i]) ++j;
    const auto rev = std::make_pair(d[i].second, d[i].first);
    auto lo = std::lower_bound(d.begin(), d.end(), rev);
    auto hi = std::upper_bound(lo, d.end(), rev);
    const int64_t n_same = int64_t(j - i), n_rev = int64_t(hi - lo);
    if (n_same > n_rev) {
      r.unmatched += n_same - n_rev;
      if (r.first_problem.empty())
        r.first_problem = "edge " + std::to_string(d[i].first) + "->" + std::to_string(d[i].second) + " used " +
                          std::to_string(n_same) + " times, the opposite " + std::to_string(n_rev) + " times";
    }
    if (d[i].first < d[i].second && n_same + n_rev > 2) ++r.nonmanifold;
    if (d[i].first > d[i].second && n_rev == 0 && n_same > 2) ++r.nonmanifold;
    i = j;
  }
  return r;
}

ClosureReport CheckClosure(const std::vector<uint32_t>& idx) {
  return CheckClosure(std::vector<int64_t>(idx.begin(), idx.end()));
}

}  // namespace shardmesh
