#include "core/io/GltfTinygltf.h"
#include "core/io/GltfWriter.h"
#include "core/io/SurfaceWriter.h"
#include "WritersTestUtil.h"

#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

namespace shardmesh {
namespace {
using namespace testing_writers;

tinygltf::Model Load(const std::string& bytes) {
  tinygltf::Model m;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  const bool ok = loader.LoadBinaryFromMemory(&m, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                              unsigned(bytes.size()));
  EXPECT_TRUE(ok) << err;
  EXPECT_EQ(err, "");
  EXPECT_EQ(warn, "");
  return m;
}

// The accessor's elements as floats (or uint32 for indices), read through its buffer view.
template <class T>
std::vector<T> Read(const tinygltf::Model& m, int accessor) {
  const tinygltf::Accessor& a = m.accessors.at(size_t(accessor));
  const tinygltf::BufferView& v = m.bufferViews.at(size_t(a.bufferView));
  const int comps = a.type == TINYGLTF_TYPE_VEC3 ? 3 : 1;
  std::vector<T> out(a.count * size_t(comps));
  EXPECT_EQ(v.byteLength, out.size() * sizeof(T));
  const auto& data = m.buffers.at(size_t(v.buffer)).data;
  EXPECT_LE(v.byteOffset + a.byteOffset + out.size() * sizeof(T), data.size());
  std::memcpy(out.data(), data.data() + v.byteOffset + a.byteOffset, out.size() * sizeof(T));
  return out;
}

TEST(GltfWriter, GlbHeaderAndChunksAreValid) {
  TempDir dir;
  const std::string path = dir / "two.glb";
  ASSERT_TRUE(WriteSurface(TwoTriangles(), SurfaceFormat::Glb, path).ok());
  const std::string b = ReadFile(path);
  ASSERT_GE(b.size(), 28u);
  EXPECT_EQ(b.substr(0, 4), "glTF");
  EXPECT_EQ(ReadAt<uint32_t>(b, 4), 2u);
  EXPECT_EQ(ReadAt<uint32_t>(b, 8), b.size());
  const uint32_t json_len = ReadAt<uint32_t>(b, 12);
  EXPECT_EQ(json_len % 4, 0u);
  EXPECT_EQ(ReadAt<uint32_t>(b, 16), 0x4E4F534Au);  // "JSON"
  const size_t bin = 20 + json_len;
  const uint32_t bin_len = ReadAt<uint32_t>(b, bin);
  EXPECT_EQ(ReadAt<uint32_t>(b, bin + 4), 0x004E4942u);  // "BIN\0"
  // 4 vertices x (3 + 3 + 1 + 1 + 3) floats + 2 triangles x 3 indices, 4 bytes each.
  EXPECT_EQ(bin_len, 4u * 44 + 2 * 12);
  EXPECT_EQ(bin + 8 + bin_len, b.size());
}

TEST(GltfWriter, NamesAttributesAndExtrasReadBack) {
  const Surface s = TwoTriangles();
  auto bytes = EncodeSurface(s, SurfaceFormat::Glb);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  const tinygltf::Model m = Load(*bytes);
  EXPECT_EQ(m.asset.version, "2.0");
  ASSERT_EQ(m.scenes.size(), 1u);
  EXPECT_EQ(m.defaultScene, 0);
  const tinygltf::Scene& sc = m.scenes[0];
  ASSERT_TRUE(sc.extras.IsObject());
  ASSERT_TRUE(sc.extras.Has("frame"));
  ASSERT_TRUE(sc.extras.Has("topology_version"));
  EXPECT_EQ(sc.extras.Get("frame").GetNumberAsInt(), 42);
  EXPECT_EQ(sc.extras.Get("topology_version").GetNumberAsInt(), 7);
  ASSERT_EQ(sc.nodes, (std::vector<int>{0, 1}));
  ASSERT_EQ(m.nodes.size(), 2u);
  ASSERT_EQ(m.meshes.size(), 2u);
  const char* names[2] = {"boundary", "interior"};
  const std::vector<uint32_t> tris[2] = {{0, 1, 2}, {1, 3, 2}};
  int shared[5] = {-1, -1, -1, -1, -1};
  for (int g = 0; g < 2; ++g) {
    SCOPED_TRACE(names[g]);
    EXPECT_EQ(m.nodes[size_t(g)].name, names[g]);
    ASSERT_GE(m.nodes[size_t(g)].mesh, 0);
    const tinygltf::Mesh& mesh = m.meshes[size_t(m.nodes[size_t(g)].mesh)];
    EXPECT_EQ(mesh.name, names[g]);
    ASSERT_EQ(mesh.primitives.size(), 1u);
    const tinygltf::Primitive& p = mesh.primitives[0];
    EXPECT_EQ(p.mode, TINYGLTF_MODE_TRIANGLES);
    ASSERT_GE(p.material, 0);
    EXPECT_EQ(m.materials[size_t(p.material)].name, names[g]);
    ASSERT_EQ(p.attributes.size(), 5u);
    const char* attrs[5] = {"POSITION", "NORMAL", "_OWNER", "_PIECE", "_REST"};
    for (int k = 0; k < 5; ++k) {
      ASSERT_EQ(p.attributes.count(attrs[k]), 1u) << attrs[k];
      const int acc = p.attributes.at(attrs[k]);
      if (g == 0) shared[k] = acc;
      EXPECT_EQ(acc, shared[k]) << attrs[k] << ": both primitives share one vertex set";
      EXPECT_EQ(m.accessors[size_t(acc)].count, 4u);
      EXPECT_EQ(m.accessors[size_t(acc)].componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
    }
    const tinygltf::Accessor& ia = m.accessors[size_t(p.indices)];
    EXPECT_EQ(ia.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);
    EXPECT_EQ(ia.count, 3u);
    EXPECT_EQ(Read<uint32_t>(m, p.indices), tris[g]);
  }
  const tinygltf::Primitive& p = m.meshes[0].primitives[0];
  EXPECT_EQ(Read<float>(m, p.attributes.at("POSITION")), s.positions);
  EXPECT_EQ(Read<float>(m, p.attributes.at("NORMAL")), s.normals);
  EXPECT_EQ(Read<float>(m, p.attributes.at("_OWNER")), (std::vector<float>{5, 9, 11, 3}));
  EXPECT_EQ(Read<float>(m, p.attributes.at("_PIECE")), (std::vector<float>{0, 2, 2, 1}));
  EXPECT_EQ(Read<float>(m, p.attributes.at("_REST")), s.rest);
  const tinygltf::Accessor& pos = m.accessors[size_t(p.attributes.at("POSITION"))];
  EXPECT_EQ(pos.type, TINYGLTF_TYPE_VEC3);
  EXPECT_EQ(pos.minValues, (std::vector<double>{0.0, 0.0, -2.0}));
  EXPECT_EQ(pos.maxValues, (std::vector<double>{1.5, 1.25, 0.0}));
}

TEST(GltfWriter, BoundaryOnlyLeavesTheInteriorNodeWithoutMesh) {
  auto bytes = EncodeSurface(TwoTriangles(), SurfaceFormat::Glb, SurfaceSelect::BoundaryOnly);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  const tinygltf::Model m = Load(*bytes);
  ASSERT_EQ(m.nodes.size(), 2u);
  ASSERT_EQ(m.meshes.size(), 1u);
  EXPECT_EQ(m.nodes[0].mesh, 0);
  EXPECT_EQ(m.nodes[1].mesh, -1);
  EXPECT_EQ(m.meshes[0].name, "boundary");
  EXPECT_EQ(Read<uint32_t>(m, m.meshes[0].primitives[0].indices), (std::vector<uint32_t>{0, 1, 2}));
}

TEST(GltfWriter, EmptySurfaceIsTwoEmptyNodes) {
  Surface s;
  s.frame = 5;
  auto bytes = EncodeSurface(s, SurfaceFormat::Glb);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  EXPECT_EQ(ReadAt<uint32_t>(*bytes, 8), bytes->size());
  EXPECT_EQ(bytes->size(), 20 + size_t(ReadAt<uint32_t>(*bytes, 12)));  // no BIN chunk
  const tinygltf::Model m = Load(*bytes);
  ASSERT_EQ(m.nodes.size(), 2u);
  EXPECT_EQ(m.nodes[0].name, "boundary");
  EXPECT_EQ(m.nodes[1].name, "interior");
  EXPECT_EQ(m.nodes[0].mesh, -1);
  EXPECT_EQ(m.meshes.size(), 0u);
  EXPECT_EQ(m.buffers.size(), 0u);
  EXPECT_EQ(m.accessors.size(), 0u);
  EXPECT_EQ(m.scenes.at(0).extras.Get("frame").GetNumberAsInt(), 5);
}

TEST(GltfWriter, LargeCountersBecomeExactReals) {
  Surface s = TwoTriangles();
  s.frame = int64_t(1) << 40;
  s.topology_version = (uint64_t(1) << 33) + 1;
  auto bytes = EncodeSurface(s, SurfaceFormat::Glb);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  const tinygltf::Model m = Load(*bytes);
  EXPECT_EQ(m.scenes[0].extras.Get("frame").GetNumberAsDouble(), 1099511627776.0);
  EXPECT_EQ(m.scenes[0].extras.Get("topology_version").GetNumberAsDouble(), 8589934593.0);
}

TEST(GltfWriter, OwnerBeyondFloatPrecisionIsRefused) {
  Surface s = TwoTriangles();
  s.owner[2] = kGltfMaxExactOwner + 1;
  auto bytes = EncodeSurface(s, SurfaceFormat::Glb);
  ASSERT_FALSE(bytes.ok());
  EXPECT_EQ(bytes.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(bytes.status().message(),
            "glb frame 42: vertex 2: owner 16777217 exceeds 16777216, the largest id a float _OWNER holds exactly");
  s.owner[2] = kGltfMaxExactOwner;
  EXPECT_TRUE(EncodeSurface(s, SurfaceFormat::Glb).ok());
}

}  // namespace
}  // namespace shardmesh
