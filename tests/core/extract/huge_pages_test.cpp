// HugeVector (core/common/HugePages.h): the storage of a surface's growing arrays.
#include "core/common/HugePages.h"
#include "tests/common/Vectors.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <numeric>

namespace shardmesh {
namespace {

TEST(HugeVector, GrowingKeepsTheContents) {
  HugeVector<int32_t> v;
  for (int32_t i = 0; i < (1 << 21); ++i) v.push_back(i);  // through small and huge blocks
  std::vector<int32_t> want(size_t(1) << 21);
  std::iota(want.begin(), want.end(), 0);
  EXPECT_EQ(AsStd(v), want);
  v.resize(7);
  v.shrink_to_fit();  // back to a small block
  EXPECT_EQ(AsStd(v), (std::vector<int32_t>{0, 1, 2, 3, 4, 5, 6}));
}

TEST(HugeVector, LargeBlocksStartOnHugePageBoundaries) {
  HugeVector<float> small(16, 1.f), large(kHugeMinBytes / sizeof(float), 2.f);
  EXPECT_EQ(UsesHugePages(large.capacity() * sizeof(float)), UsesHugePages(kHugeMinBytes));
  EXPECT_FALSE(UsesHugePages(small.capacity() * sizeof(float)));
  if (UsesHugePages(kHugeMinBytes)) {
    EXPECT_EQ(reinterpret_cast<uintptr_t>(large.data()) % kHugePageBytes, 0u);
  }
  // Copies and swaps between small and large blocks free each with its own kind.
  HugeVector<float> a = large, b = small;
  a.swap(b);
  EXPECT_EQ(a.size(), 16u);
  EXPECT_EQ(b.size(), large.size());
  EXPECT_EQ(b.back(), 2.f);
}

}  // namespace
}  // namespace shardmesh
