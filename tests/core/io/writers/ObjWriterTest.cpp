#include "core/io/ObjWriter.h"
#include "core/io/SurfaceWriter.h"
#include "WritersTestUtil.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

namespace shardmesh {
namespace {
using namespace testing_writers;

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream is(text);
  for (std::string line; std::getline(is, line);) out.push_back(line);
  return out;
}

TEST(ObjWriter, LinesAreExact) {
  TempDir dir;
  const std::string path = dir / "two.obj";
  ASSERT_TRUE(WriteSurface(TwoTriangles(), SurfaceFormat::Obj, path).ok());
  const std::string text = ReadFile(path);
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n');
  const std::vector<std::string> want = {
      "# shardmesh surface", "# frame 42", "# topology_version 7", "# vertices 4 triangles 2",
      "v 0 0 0", "v 1 0 0", "v 0 1 0", "v 1.5 1.25 -2",
      "vn 0 0 1", "vn 0 0 1", "vn 0.6 0 0.8", "vn 0 -1 0",
      "g boundary", "f 1//1 2//2 3//3",
      "g interior", "f 2//2 4//4 3//3"};
  EXPECT_EQ(Lines(text), want);
}

// By piece: a group a piece in ascending id (a triangle's piece is its first vertex's: 0 and
// 2 here), boundary and interior as materials inside; the other lines as without.
TEST(ObjWriter, GroupsByPiece) {
  const std::vector<std::string> lines = Lines(EncodeObj(TwoTriangles(), SurfaceSelect::Both, /*by_piece=*/true));
  const std::vector<std::string> tail(lines.end() - 6, lines.end());
  EXPECT_EQ(tail, (std::vector<std::string>{"g piece_0", "usemtl boundary", "f 1//1 2//2 3//3", "g piece_2",
                                             "usemtl interior", "f 2//2 4//4 3//3"}));
  EXPECT_EQ(lines.size(), 4u + 8u + 6u);
  // Without piece ids, the boundary and interior groups as usual.
  Surface none = TwoTriangles();
  none.piece.clear();
  EXPECT_EQ(EncodeObj(none, SurfaceSelect::Both, true), EncodeObj(none, SurfaceSelect::Both));
}

TEST(ObjWriter, ShortestFloatsReadBackExactly) {
  Surface s = TwoTriangles();
  s.positions[0] = 0.1f;
  s.positions[1] = 1.0f / 3.0f;
  s.positions[2] = -123456.789f;
  const std::vector<std::string> lines = Lines(EncodeObj(s, SurfaceSelect::Both));
  ASSERT_GT(lines.size(), 4u);
  std::istringstream is(lines[4]);
  std::string tag, x, y, z;
  is >> tag >> x >> y >> z;
  EXPECT_EQ(tag, "v");
  EXPECT_EQ(x, "0.1");
  EXPECT_EQ(std::strtof(x.c_str(), nullptr), s.positions[0]);
  EXPECT_EQ(std::strtof(y.c_str(), nullptr), s.positions[1]);
  EXPECT_EQ(std::strtof(z.c_str(), nullptr), s.positions[2]);
}

TEST(ObjWriter, SelectDropsTheOtherGroup) {
  const std::vector<std::string> b = Lines(EncodeObj(TwoTriangles(), SurfaceSelect::BoundaryOnly));
  ASSERT_EQ(b.size(), 14u);
  EXPECT_EQ(b[3], "# vertices 4 triangles 1");
  EXPECT_EQ(b[12], "g boundary");
  EXPECT_EQ(b[13], "f 1//1 2//2 3//3");
  const std::vector<std::string> i = Lines(EncodeObj(TwoTriangles(), SurfaceSelect::InteriorOnly));
  ASSERT_EQ(i.size(), 14u);
  EXPECT_EQ(i[12], "g interior");
  EXPECT_EQ(i[13], "f 2//2 4//4 3//3");
}

TEST(ObjWriter, EmptySurfaceIsTheCommentHeader) {
  Surface s;
  s.frame = 1;
  s.topology_version = 2;
  auto text = EncodeSurface(s, SurfaceFormat::Obj);
  ASSERT_TRUE(text.ok()) << text.status();
  EXPECT_EQ(*text, "# shardmesh surface\n# frame 1\n# topology_version 2\n# vertices 0 triangles 0\n");
}

}  // namespace
}  // namespace shardmesh
