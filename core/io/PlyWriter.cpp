#include "core/io/PlyWriter.h"

#include "core/io/SurfaceWriter.h"

#include <fmt/format.h>

namespace shardmesh {

std::string EncodePly(const Surface& in, SurfaceSelect select) {
  const Surface selected = select == SurfaceSelect::Both ? Surface() : Select(in, select);
  const Surface& s = select == SurfaceSelect::Both ? in : selected;
  const size_t V = s.num_vertices(), T = s.num_triangles();
  const bool velocity = V > 0 && s.velocity.size() == 3 * V;  // only where the Surface carries one
  std::string out = fmt::format(
      "ply\n"
      "format binary_little_endian 1.0\n"
      "comment shardmesh surface\n"
      "comment frame {}\n"
      "comment topology_version {}\n"
      "element vertex {}\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property float nx\nproperty float ny\nproperty float nz\n"
      "property int owner\n"
      "property int piece\n"
      "property float rx\nproperty float ry\nproperty float rz\n"
      "{}"
      "element face {}\n"
      "property list uchar int vertex_indices\n"
      "property uchar interior\n"
      "end_header\n",
      s.frame, s.topology_version, V, velocity ? "property float vx\nproperty float vy\nproperty float vz\n" : "", T);
  const size_t header = out.size();
  out.reserve(header + 44 * V + 14 * T);
  const bool pieces = s.piece.size() == V;  // -1 where the surface carries none
  using io_internal::AppendRaw;
  for (size_t v = 0; v < V; ++v) {
    AppendRaw(out, &s.positions[3 * v], 3);
    AppendRaw(out, &s.normals[3 * v], 3);
    AppendRaw(out, s.owner[v]);
    AppendRaw(out, pieces ? s.piece[v] : int32_t(-1));
    AppendRaw(out, &s.rest[3 * v], 3);
    if (velocity) AppendRaw(out, &s.velocity[3 * v], 3);
  }
  for (size_t t = 0; t < T; ++t) {
    AppendRaw(out, uint8_t(3));
    for (int k = 0; k < 3; ++k) AppendRaw(out, int32_t(s.indices[3 * t + k]));
    AppendRaw(out, s.interior[t]);
  }
  return out;
}

}  // namespace shardmesh
