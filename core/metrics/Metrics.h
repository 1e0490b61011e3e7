// shardmesh: accuracy and quality metrics of one frame's triangle surface (issue 7, "Speed
// against accuracy"; ../shared/docs/fracture-surface-spec.md sections 5-7). Closure lives in
// Closure.h; everything else a frame is judged by lives here.
//
// Shapes (V vertices, T triangles, N particles):
//   positions  V x 3  float32 world positions        indices  T x 3  vertex ids
//   rest       V x 3  float32 rest positions         normals  V x 3  unit vertex normals
//
// "Pieces" are the connected components of the triangles through shared vertex ids (vertex
// identity, not world position: two crack sides that touch in space are still two pieces).
//
// References: CGAL Box_intersection_d (Zomorodian and Edelsbrunner, "Fast software for box
// intersections", SoCG 2000) and CGAL's exact Triangle_3/Triangle_3 do_intersect, the two
// building blocks of CGAL Polygon Mesh Processing's self_intersections; PMP's own function
// needs a manifold halfedge mesh, and shardmesh surfaces are non-manifold along hinge fronts
// (Closure.h), so SelfIntersections calls the building blocks on the triangle soup directly.
// Distances: CGAL AABB tree (Alliez, Tayeb, Wormser, CGAL 3D Fast Intersection and Distance
// Computation).
#pragma once

#include "core/common/Status.h"

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

namespace shardmesh {

/// Per-vertex error against a ground truth. `truth` V x 3 (double); vertices with
/// has_truth[v] == 0 are skipped (has_truth empty = all). Errors are divided by `unit`
/// (pass RestMesh::MeanEdgeLength() for "mean rest edge lengths").
struct VertexErrorStats {
  int64_t count = 0;  ///< vertices compared
  double rms = 0, max = 0;
  int64_t worst_vertex = -1;
};
StatusOr<VertexErrorStats> VertexError(const std::vector<float>& positions, const std::vector<double>& truth,
                                       const std::vector<uint8_t>& has_truth, double unit);

/// Number of pairs of triangles that intersect (touching counts) among pairs that share no
/// vertex id; exact predicates. Degenerate (zero-area) triangles are skipped and counted in
/// `degenerate`.
struct SelfIntersectionReport {
  int64_t pairs = 0;
  int64_t degenerate = 0;
  std::array<int64_t, 2> first_pair{-1, -1};  ///< triangle ids of one intersecting pair
};
StatusOr<SelfIntersectionReport> SelfIntersections(const std::vector<float>& positions,
                                                   const std::vector<uint32_t>& indices);

/// Signed enclosed volume of a closed triangle set (divergence theorem, positive for
/// counter-clockwise-from-outside winding).
double SignedVolume(const std::vector<float>& positions, const std::vector<uint32_t>& indices);

/// Each piece's volume in world space against its volume in rest space.
struct PieceVolumeReport {
  std::vector<int32_t> triangle_piece;  ///< T: piece of each triangle
  std::vector<double> volume;           ///< #pieces, world
  std::vector<double> rest_volume;      ///< #pieces, rest
  /// Smallest and largest volume / rest_volume over the pieces whose rest volume is at least
  /// `min_rest_volume` (1 and 1 when there is none).
  double min_ratio = 1, max_ratio = 1;
  int64_t num_pieces() const { return int64_t(volume.size()); }
};
StatusOr<PieceVolumeReport> PieceVolumes(const std::vector<float>& positions, const std::vector<float>& rest,
                                         const std::vector<uint32_t>& indices, double min_rest_volume = 0);

/// Connected components of the triangles through shared vertex ids: `#vertices` labels
/// (-1 for a vertex in no triangle), components numbered by their lowest vertex id.
std::vector<int32_t> VertexComponents(size_t num_vertices, const std::vector<uint32_t>& indices,
                                      int32_t* num_components = nullptr);

/// Temporal coherence ("popping"): the largest displacement of a vertex between two frames
/// (over the vertex ids present in both; ids are append-only) and of a particle.
struct JumpReport {
  double max_vertex_jump = 0, max_particle_jump = 0;
  int64_t worst_vertex = -1;
  /// max_vertex_jump / max_particle_jump (0 when nothing moved; +inf when only vertices did).
  double ratio() const {
    if (max_particle_jump > 0) return max_vertex_jump / max_particle_jump;
    return max_vertex_jump > 0 ? std::numeric_limits<double>::infinity() : 0.0;
  }
};
JumpReport Jumps(const std::vector<float>& prev_vertices, const std::vector<float>& vertices,
                 const std::vector<float>& prev_particles, const std::vector<float>& particles);

/// Vertices whose normal points against the area-weighted normal of their triangles
/// (dot < 0). Vertices in no triangle or whose triangles' normals cancel are not counted.
StatusOr<int64_t> FlippedNormals(const std::vector<float>& positions, const std::vector<float>& normals,
                                 const std::vector<uint32_t>& indices);

/// Largest relative stretch of a triangle edge against its rest length, |l / L - 1| (edges of
/// rest length 0 are skipped).
StatusOr<double> MaxEdgeStretch(const std::vector<float>& positions, const std::vector<float>& rest,
                                const std::vector<uint32_t>& indices);

/// Distance from sample points to a triangle surface.
struct DistanceStats {
  int64_t count = 0;
  double mean = 0, rms = 0, max = 0;
};
/// The points sampled from a surface for distance metrics: the vertices its triangles use
/// (unused vertices are not part of the surface) and its triangles' centroids (x y z
/// interleaved; `indices` must be in range).
std::vector<float> SurfaceSamples(const std::vector<float>& positions, const std::vector<uint32_t>& indices);

/// A triangle surface prepared for distance queries (AABB tree); build once, query often.
class DistanceField {
 public:
  static StatusOr<DistanceField> Build(const std::vector<float>& positions, const std::vector<uint32_t>& indices);
  DistanceField(DistanceField&&) noexcept;
  DistanceField& operator=(DistanceField&&) noexcept;
  ~DistanceField();
  /// Distances of `points` (P x 3) to the surface, divided by `unit`.
  DistanceStats Query(const std::vector<float>& points, double unit) const;

 private:
  struct Impl;
  DistanceField();
  std::unique_ptr<Impl> impl_;
};

/// Cracks the ground truth has (pairs of pieces, (a, b) with a < b) and how many are open in
/// a surface: a crack is open when no region of the surface's solid holds particles of both
/// pieces. `piece` N: ground-truth piece of each particle (-1: none); `region` N: region of
/// the surface's solid holding each particle (-1: none, e.g. a particle the surface lost).
struct CrackReport {
  int64_t cracks = 0, open = 0;
  std::array<int32_t, 2> first_closed{-1, -1};
};
CrackReport CracksOpen(const std::vector<std::array<int32_t, 2>>& cracks, const std::vector<int32_t>& piece,
                       const std::vector<int32_t>& region);

}  // namespace shardmesh
