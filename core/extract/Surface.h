// shardmesh: one frame's output surface, the form every writer, the server and the
// simulator read.
//
// Shapes (V vertices, T triangles):
//   positions  V x 3  world positions, float32
//   normals    V x 3  unit vertex normals (the owner's rotation applied to the rest normal)
//   owner      V      owner particle id (the index particles are numbered by)
//   piece      V      the owner's piece: its fragment, stable across frames (Pieces.h)
//   rest       V x 3  rest-space position of the vertex (for stable texturing)
//   velocity   V x 3  optional (empty when not asked for): the vertex's rigid motion since the
//                     previous frame, length units per frame (SetVelocity)
//   indices    T x 3  vertex ids, counter-clockwise seen from outside the piece
//   interior   T      1 for fracture (interior) triangles, 0 for boundary triangles
//
// Triangle order (documented, the same on every backend): the boundary faces' triangles in
// ascending face id, then the interior triangles in ascending tet id, each group in the
// table's order. Vertex ids are stable while the topology does not change; new cracks append.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace shardmesh {

struct Surface {
  int64_t frame = 0;
  uint64_t topology_version = 0;  ///< changes only when some tet's pattern changed
  uint64_t pieces_version = 0;    ///< changes when some particle's piece changed
  std::vector<float> positions, normals, rest, velocity;
  std::vector<int32_t> owner, piece;
  std::vector<uint32_t> indices;
  std::vector<uint8_t> interior;

  size_t num_vertices() const { return owner.size(); }
  size_t num_triangles() const { return interior.size(); }
};

/// Which triangles a consumer wants.
enum class SurfaceSelect : uint8_t { Both = 0, BoundaryOnly = 1, InteriorOnly = 2 };

/// Expands an indexed surface into a triangle soup (3 vertices a triangle, no sharing),
/// keeping only the selected triangles.
Surface ToSoup(const Surface& s, SurfaceSelect select = SurfaceSelect::Both);
/// Keeps only the selected triangles (vertices unchanged).
Surface Select(const Surface& s, SurfaceSelect select);

/// Sets s->velocity (V x 3): for each vertex that `prev` has too (vertex ids are append-only),
/// (position now - position in prev) / (s->frame - prev->frame), which is exactly the owner's
/// rigid motion applied to the vertex; 0 for a vertex new in this frame, and for every vertex
/// where prev is null or not an earlier frame. `prev` needs only frame and positions.
void SetVelocity(const Surface* prev, Surface* s);

}  // namespace shardmesh
