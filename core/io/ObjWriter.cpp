#include "core/io/ObjWriter.h"

#include <fmt/format.h>

#include <iterator>
#include <map>
#include <vector>

namespace shardmesh {

std::string EncodeObj(const Surface& s, SurfaceSelect select, bool by_piece) {
  const size_t V = s.num_vertices(), T = s.num_triangles();
  size_t counts[2] = {0, 0};  // boundary, interior
  for (size_t t = 0; t < T; ++t) ++counts[s.interior[t] ? 1 : 0];
  const bool want[2] = {select != SurfaceSelect::InteriorOnly, select != SurfaceSelect::BoundaryOnly};
  const size_t selected = (want[0] ? counts[0] : 0) + (want[1] ? counts[1] : 0);

  // fmt writes straight into a std::string's storage through back_inserter (contiguous).
  std::string out;
  out.reserve(128 + 2 * 40 * V + 48 * selected);
  auto it = std::back_inserter(out);
  fmt::format_to(it, "# shardmesh surface\n# frame {}\n# topology_version {}\n# vertices {} triangles {}\n",
                 s.frame, s.topology_version, V, selected);
  // fmt's "{}" prints a float in the shortest form that parses back to the same float.
  for (size_t v = 0; v < V; ++v)
    fmt::format_to(it, "v {} {} {}\n", s.positions[3 * v], s.positions[3 * v + 1], s.positions[3 * v + 2]);
  for (size_t v = 0; v < V; ++v)
    fmt::format_to(it, "vn {} {} {}\n", s.normals[3 * v], s.normals[3 * v + 1], s.normals[3 * v + 2]);
  const char* names[2] = {"boundary", "interior"};
  auto face = [&](size_t t) {
    const uint64_t a = uint64_t(s.indices[3 * t]) + 1, c = uint64_t(s.indices[3 * t + 1]) + 1,
                   d = uint64_t(s.indices[3 * t + 2]) + 1;
    fmt::format_to(it, "f {0}//{0} {1}//{1} {2}//{2}\n", a, c, d);
  };
  if (by_piece && s.piece.size() == V) {
    // A group a piece (a triangle's piece is its first vertex's), ascending ids; inside, the
    // boundary and the interior triangles as materials of those names, in Surface order.
    std::map<int32_t, std::vector<size_t>> pieces;
    for (size_t t = 0; t < T; ++t)
      if (want[s.interior[t] ? 1 : 0]) pieces[s.piece[s.indices[3 * t]]].push_back(t);
    for (const auto& [id, tris] : pieces) {
      fmt::format_to(it, "g piece_{}\n", id);
      for (int g = 0; g < 2; ++g) {
        bool named = false;
        for (const size_t t : tris) {
          if ((s.interior[t] ? 1 : 0) != g) continue;
          if (!named) fmt::format_to(it, "usemtl {}\n", names[g]);
          named = true;
          face(t);
        }
      }
    }
    return out;
  }
  for (int g = 0; g < 2; ++g) {
    if (!want[g] || counts[g] == 0) continue;
    fmt::format_to(it, "g {}\n", names[g]);
    for (size_t t = 0; t < T; ++t)
      if ((s.interior[t] ? 1 : 0) == g) face(t);
  }
  return out;
}

}  // namespace shardmesh
