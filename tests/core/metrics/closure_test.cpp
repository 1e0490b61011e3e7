#include "core/metrics/Closure.h"

#include <gtest/gtest.h>

namespace shardmesh {
namespace {

// A tetrahedron's four faces, outward.
const std::vector<int64_t> kTet = {1, 2, 3, 0, 3, 2, 0, 1, 3, 0, 2, 1};

TEST(Closure, TetSurfaceIsClosed) {
  const auto r = CheckClosure(kTet);
  EXPECT_TRUE(r.closed());
  EXPECT_EQ(r.directed_edges, 12);
  EXPECT_EQ(r.unmatched, 0);
  EXPECT_EQ(r.nonmanifold, 0);
  EXPECT_DOUBLE_EQ(r.matched_share(), 1.0);
}

TEST(Closure, MissingTriangleLeavesThreeUnmatched) {
  std::vector<int64_t> t(kTet.begin(), kTet.end() - 3);
  const auto r = CheckClosure(t);
  EXPECT_FALSE(r.closed());
  EXPECT_EQ(r.unmatched, 3);
  EXPECT_DOUBLE_EQ(r.matched_share(), 1.0 - 3.0 / 9.0);
  EXPECT_FALSE(r.first_problem.empty());
}

TEST(Closure, FlippedTriangleIsNotClosed) {
  auto t = kTet;
  std::swap(t[1], t[2]);
  EXPECT_FALSE(CheckClosure(t).closed());
}

TEST(Closure, TwoTetsSharingAnEdgeAreClosedButNonManifold) {
  auto t = kTet;
  for (int64_t v : kTet) t.push_back(v == 2 || v == 3 ? v + 10 : v);  // shares edge 0-1
  const auto r = CheckClosure(t);
  EXPECT_TRUE(r.closed());
  EXPECT_EQ(r.nonmanifold, 1);
}

}  // namespace
}  // namespace shardmesh
