// shardmesh tests: a Surface's arrays (HugeVector, core/common/HugePages.h) as plain
// std::vectors, so EXPECT_EQ compares them with the vectors a test builds or reads back.
#pragma once

#include <vector>

namespace shardmesh {

template <class T, class A>
std::vector<T> AsStd(const std::vector<T, A>& v) {
  return std::vector<T>(v.begin(), v.end());
}

}  // namespace shardmesh
