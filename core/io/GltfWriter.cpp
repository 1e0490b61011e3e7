// tinygltf's implementation lives in this one translation unit (see GltfTinygltf.h).
#define TINYGLTF_IMPLEMENTATION
#include "core/io/GltfTinygltf.h"

#include "core/io/GltfWriter.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <ostream>
#include <streambuf>

namespace shardmesh {
namespace {

constexpr int kArrayBuffer = 34962;         // bufferView.target for vertex attributes
constexpr int kElementArrayBuffer = 34963;  // bufferView.target for indices

// Appends `bytes` to buffer 0 as a new bufferView; returns its index.
int AddView(tinygltf::Model& m, const void* bytes, size_t n, int target) {
  tinygltf::Buffer& buf = m.buffers[0];
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = buf.data.size();  // every array holds 4-byte values: stays aligned
  view.byteLength = n;
  view.target = target;
  const auto* p = static_cast<const unsigned char*>(bytes);
  buf.data.insert(buf.data.end(), p, p + n);
  m.bufferViews.push_back(view);
  return int(m.bufferViews.size()) - 1;
}

int AddAccessor(tinygltf::Model& m, int view, int component, int type, size_t count) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.byteOffset = 0;
  a.componentType = component;
  a.type = type;
  a.count = count;
  m.accessors.push_back(a);
  return int(m.accessors.size()) - 1;
}

// An integer as a JSON value: tinygltf integers are int32, larger ones go as reals.
template <class T>
tinygltf::Value Integer(T v) {
  if (v >= T(0) ? uint64_t(v) <= uint64_t(std::numeric_limits<int32_t>::max())
                : int64_t(v) >= int64_t(std::numeric_limits<int32_t>::min()))
    return tinygltf::Value(int(v));
  return tinygltf::Value(double(v));
}

tinygltf::Material MakeMaterial(const char* name, double r, double g, double b) {
  tinygltf::Material mat;
  mat.name = name;
  mat.pbrMetallicRoughness.baseColorFactor = {r, g, b, 1.0};
  mat.pbrMetallicRoughness.metallicFactor = 0.0;
  mat.pbrMetallicRoughness.roughnessFactor = 0.8;
  return mat;
}

// An output stream buffer appending to a std::string reserved up front: tinygltf writes the
// GLB through it without the growth copies of std::ostringstream and the copy of str().
class StringSink : public std::streambuf {
 public:
  explicit StringSink(std::string* out) : out_(out) {}

 protected:
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    out_->append(s, size_t(n));
    return n;
  }
  int_type overflow(int_type c) override {
    if (!traits_type::eq_int_type(c, traits_type::eof())) out_->push_back(traits_type::to_char_type(c));
    return traits_type::not_eof(c);
  }

 private:
  std::string* out_;
};

}  // namespace

StatusOr<std::string> EncodeGlb(const Surface& s, SurfaceSelect select) {
  const size_t V = s.num_vertices(), T = s.num_triangles();
  for (size_t v = 0; v < V; ++v)
    if (s.owner[v] > kGltfMaxExactOwner)
      return InvalidArgument("glb frame {}: vertex {}: owner {} exceeds {}, the largest id a float _OWNER holds exactly",
                             s.frame, v, s.owner[v], kGltfMaxExactOwner);

  // Selected triangles per group (0 boundary, 1 interior), Surface order kept.
  const bool want[2] = {select != SurfaceSelect::InteriorOnly, select != SurfaceSelect::BoundaryOnly};
  std::vector<uint32_t> group[2];
  for (size_t t = 0; t < T; ++t) {
    const int g = s.interior[t] ? 1 : 0;
    if (want[g]) group[g].insert(group[g].end(), s.indices.begin() + 3 * t, s.indices.begin() + 3 * t + 3);
  }

  tinygltf::Model m;
  m.asset.version = "2.0";
  m.asset.generator = "shardmesh";
  const char* names[2] = {"boundary", "interior"};
  const double colors[2][3] = {{0.8, 0.8, 0.8}, {0.85, 0.35, 0.25}};  // grey stone, reddish fracture

  tinygltf::Scene scene;
  scene.name = "surface";
  tinygltf::Value::Object extras;
  extras["frame"] = Integer(s.frame);
  extras["topology_version"] = Integer(s.topology_version);
  scene.extras = tinygltf::Value(std::move(extras));
  for (int g = 0; g < 2; ++g) {
    tinygltf::Node node;
    node.name = names[g];
    m.nodes.push_back(node);
    scene.nodes.push_back(g);
  }

  if (!group[0].empty() || !group[1].empty()) {
    m.buffers.emplace_back();
    m.buffers[0].data.reserve(V * 44 + 4 * (group[0].size() + group[1].size()));
    const int pos = AddAccessor(m, AddView(m, s.positions.data(), 12 * V, kArrayBuffer),
                                TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V);
    tinygltf::Accessor& pa = m.accessors[pos];
    pa.minValues = {s.positions[0], s.positions[1], s.positions[2]};
    pa.maxValues = pa.minValues;
    for (size_t v = 1; v < V; ++v)
      for (int c = 0; c < 3; ++c) {
        pa.minValues[c] = std::min(pa.minValues[c], double(s.positions[3 * v + c]));
        pa.maxValues[c] = std::max(pa.maxValues[c], double(s.positions[3 * v + c]));
      }
    const int nrm = AddAccessor(m, AddView(m, s.normals.data(), 12 * V, kArrayBuffer),
                                TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V);
    const std::vector<float> owner(s.owner.begin(), s.owner.end());
    const int own = AddAccessor(m, AddView(m, owner.data(), 4 * V, kArrayBuffer),
                                TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, V);
    std::vector<float> piece(V, -1.f);  // -1 where the surface carries none
    if (s.piece.size() == V) piece.assign(s.piece.begin(), s.piece.end());
    const int pce = AddAccessor(m, AddView(m, piece.data(), 4 * V, kArrayBuffer),
                                TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, V);
    const int rst = AddAccessor(m, AddView(m, s.rest.data(), 12 * V, kArrayBuffer),
                                TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V);
    const int vel = s.velocity.size() == 3 * V  // only where the Surface carries one
                        ? AddAccessor(m, AddView(m, s.velocity.data(), 12 * V, kArrayBuffer),
                                      TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, V)
                        : -1;
    for (int g = 0; g < 2; ++g) {
      if (group[g].empty()) continue;
      tinygltf::Primitive prim;
      prim.mode = TINYGLTF_MODE_TRIANGLES;
      m.materials.push_back(MakeMaterial(names[g], colors[g][0], colors[g][1], colors[g][2]));
      prim.material = int(m.materials.size()) - 1;
      prim.attributes = {{"POSITION", pos}, {"NORMAL", nrm}, {"_OWNER", own}, {"_PIECE", pce}, {"_REST", rst}};
      if (vel >= 0) prim.attributes["_VELOCITY"] = vel;
      prim.indices = AddAccessor(m, AddView(m, group[g].data(), 4 * group[g].size(), kElementArrayBuffer),
                                 TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, group[g].size());
      tinygltf::Mesh mesh;
      mesh.name = names[g];
      mesh.primitives.push_back(prim);
      m.meshes.push_back(mesh);
      m.nodes[g].mesh = int(m.meshes.size()) - 1;
    }
  }
  m.scenes.push_back(scene);
  m.defaultScene = 0;

  std::string out;
  out.reserve((m.buffers.empty() ? 0 : m.buffers[0].data.size()) + 4096);
  StringSink sink(&out);
  std::ostream os(&sink);
  tinygltf::TinyGLTF gltf;
  if (!gltf.WriteGltfSceneToStream(&m, os, /*prettyPrint=*/false, /*writeBinary=*/true) || !os)
    return Internal("glb frame {}: tinygltf could not serialise the model", s.frame);
  return out;
}

}  // namespace shardmesh
