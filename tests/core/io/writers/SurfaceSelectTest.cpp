// Select and ToSoup (core/extract/Surface.cpp), which the writers rely on.
#include "core/extract/Surface.h"
#include "WritersTestUtil.h"

#include <gtest/gtest.h>

#include <vector>

namespace shardmesh {
namespace {
using namespace testing_writers;

TEST(SurfaceSelect, SelectKeepsVerticesAndFiltersTriangles) {
  const Surface s = TwoTriangles();
  const Surface both = Select(s, SurfaceSelect::Both);
  EXPECT_EQ(both.indices, s.indices);
  EXPECT_EQ(both.interior, s.interior);
  const Surface in = Select(s, SurfaceSelect::InteriorOnly);
  EXPECT_EQ(in.frame, 42);
  EXPECT_EQ(in.topology_version, 7u);
  EXPECT_EQ(in.positions, s.positions);
  EXPECT_EQ(in.normals, s.normals);
  EXPECT_EQ(in.rest, s.rest);
  EXPECT_EQ(in.owner, s.owner);
  EXPECT_EQ(in.indices, (std::vector<uint32_t>{1, 3, 2}));
  EXPECT_EQ(in.interior, (std::vector<uint8_t>{1}));
  const Surface bd = Select(s, SurfaceSelect::BoundaryOnly);
  EXPECT_EQ(bd.indices, (std::vector<uint32_t>{0, 1, 2}));
  EXPECT_EQ(bd.interior, (std::vector<uint8_t>{0}));
  EXPECT_EQ(bd.num_vertices(), 4u);
}

TEST(SurfaceSelect, ToSoupExpandsEveryCorner) {
  const Surface s = TwoTriangles();
  const Surface soup = ToSoup(s);
  EXPECT_EQ(soup.frame, 42);
  EXPECT_EQ(soup.topology_version, 7u);
  ASSERT_EQ(soup.num_vertices(), 6u);
  EXPECT_EQ(soup.indices, (std::vector<uint32_t>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(soup.interior, s.interior);
  const uint32_t corners[6] = {0, 1, 2, 1, 3, 2};
  for (int i = 0; i < 6; ++i) {
    const uint32_t v = corners[i];
    EXPECT_EQ(soup.owner[size_t(i)], s.owner[v]) << i;
    for (int c = 0; c < 3; ++c) {
      EXPECT_EQ(soup.positions[size_t(3 * i + c)], s.positions[3 * v + c]) << i;
      EXPECT_EQ(soup.normals[size_t(3 * i + c)], s.normals[3 * v + c]) << i;
      EXPECT_EQ(soup.rest[size_t(3 * i + c)], s.rest[3 * v + c]) << i;
    }
  }
  const Surface in = ToSoup(s, SurfaceSelect::InteriorOnly);
  ASSERT_EQ(in.num_vertices(), 3u);
  EXPECT_EQ(in.owner, (std::vector<int32_t>{9, 3, 11}));
  EXPECT_EQ(in.indices, (std::vector<uint32_t>{0, 1, 2}));
  EXPECT_EQ(in.interior, (std::vector<uint8_t>{1}));
  EXPECT_EQ(ToSoup(Surface()).num_vertices(), 0u);
  EXPECT_EQ(ToSoup(s, SurfaceSelect::BoundaryOnly).owner, (std::vector<int32_t>{5, 9, 11}));
}

}  // namespace
}  // namespace shardmesh
