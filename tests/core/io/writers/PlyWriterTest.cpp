#include "core/io/PlyWriter.h"
#include "core/io/SurfaceWriter.h"
#include "WritersTestUtil.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace shardmesh {
namespace {
using namespace testing_writers;

// Splits the header (through "end_header\n") into lines; returns the byte where data starts.
size_t ParseHeader(const std::string& bytes, std::vector<std::string>* lines) {
  size_t at = 0;
  while (at < bytes.size()) {
    const size_t nl = bytes.find('\n', at);
    if (nl == std::string::npos) break;
    lines->push_back(bytes.substr(at, nl - at));
    at = nl + 1;
    if (lines->back() == "end_header") return at;
  }
  ADD_FAILURE() << "no end_header";
  return bytes.size();
}

std::vector<std::string> ExpectedHeader(int64_t frame, uint64_t version, size_t V, size_t T) {
  return {"ply",
          "format binary_little_endian 1.0",
          "comment shardmesh surface",
          "comment frame " + std::to_string(frame),
          "comment topology_version " + std::to_string(version),
          "element vertex " + std::to_string(V),
          "property float x", "property float y", "property float z",
          "property float nx", "property float ny", "property float nz",
          "property int owner",
          "property int piece",
          "property float rx", "property float ry", "property float rz",
          "element face " + std::to_string(T),
          "property list uchar int vertex_indices",
          "property uchar interior",
          "end_header"};
}

TEST(PlyWriter, HeaderAndBinaryRecordsReadBack) {
  TempDir dir;
  const Surface s = TwoTriangles();
  const std::string path = dir / "two.ply";
  ASSERT_TRUE(WriteSurface(s, SurfaceFormat::Ply, path).ok());
  const std::string bytes = ReadFile(path);
  std::vector<std::string> header;
  size_t at = ParseHeader(bytes, &header);
  EXPECT_EQ(header, ExpectedHeader(42, 7, 4, 2));
  ASSERT_EQ(bytes.size(), at + 4 * 44 + 2 * 14);
  for (size_t v = 0; v < 4; ++v) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(ReadAt<float>(bytes, at + 4 * c), s.positions[3 * v + c]) << v;
    for (int c = 0; c < 3; ++c) EXPECT_EQ(ReadAt<float>(bytes, at + 12 + 4 * c), s.normals[3 * v + c]) << v;
    EXPECT_EQ(ReadAt<int32_t>(bytes, at + 24), s.owner[v]) << v;
    EXPECT_EQ(ReadAt<int32_t>(bytes, at + 28), s.piece[v]) << v;
    for (int c = 0; c < 3; ++c) EXPECT_EQ(ReadAt<float>(bytes, at + 32 + 4 * c), s.rest[3 * v + c]) << v;
    at += 44;
  }
  const int32_t tris[2][3] = {{0, 1, 2}, {1, 3, 2}};
  for (int t = 0; t < 2; ++t) {
    EXPECT_EQ(ReadAt<uint8_t>(bytes, at), 3);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(ReadAt<int32_t>(bytes, at + 1 + 4 * k), tris[t][k]);
    EXPECT_EQ(ReadAt<uint8_t>(bytes, at + 13), t);
    at += 14;
  }
}

TEST(PlyWriter, InteriorOnlyKeepsEveryVertexAndOneFace) {
  const std::string bytes = EncodePly(TwoTriangles(), SurfaceSelect::InteriorOnly);
  std::vector<std::string> header;
  const size_t at = ParseHeader(bytes, &header);
  EXPECT_EQ(header, ExpectedHeader(42, 7, 4, 1));
  ASSERT_EQ(bytes.size(), at + 4 * 44 + 14);
  const size_t f = at + 4 * 44;
  EXPECT_EQ(ReadAt<int32_t>(bytes, f + 1), 1);
  EXPECT_EQ(ReadAt<int32_t>(bytes, f + 5), 3);
  EXPECT_EQ(ReadAt<int32_t>(bytes, f + 9), 2);
  EXPECT_EQ(ReadAt<uint8_t>(bytes, f + 13), 1);
}

TEST(PlyWriter, EmptySurfaceIsAHeaderOnly) {
  Surface s;
  s.frame = 3;
  auto bytes = EncodeSurface(s, SurfaceFormat::Ply);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  std::vector<std::string> header;
  EXPECT_EQ(ParseHeader(*bytes, &header), bytes->size());
  EXPECT_EQ(header, ExpectedHeader(3, 0, 0, 0));
}

}  // namespace
}  // namespace shardmesh
