// shardmesh: building a rest mesh from particles or from a closed surface.
//
// From particles: the 3D Delaunay triangulation of the rest positions (CGAL, Parallel_tag with
// TBB), carved to the solid by one rule (CarveRule), then cleaned so that the boundary is an
// edge-manifold surface (every boundary edge in exactly two boundary faces: kept tets around a
// mesh edge that are not in its largest contiguous run of kept tets are removed, repeated
// until none is left). Particle indices never change: particles left in no tet are reported
// (MeshReport::unreferenced_particles), not dropped, because the simulation owns them.
//
// From a closed surface: particles on a jittered cubic lattice of spacing h inside the surface
// (seeded, reproducible), then the above with CarveRule::Surface plus an edge-length bound
// (see LatticeOptions::max_edge for the default and why). Here the particles are ours, so
// those left in no tet are dropped and the rest renumbered in lattice order.
//
// References: CGAL 3D Triangulations (Delaunay_triangulation_3, parallel insertion),
// CGAL Polygon Mesh Processing (Side_of_triangle_mesh for point-in-solid tests).
//
// No CGAL in this header (it is included by code that nvcc compiles).
#pragma once

#include "core/mesh/RestMesh.h"

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace shardmesh {

/// Hooks for long work. `should_stop` is polled in the long loops (about every 10^4 items);
/// when it returns true the call returns absl::CancelledError. `progress(stage, fraction)`
/// reports a stage name and its completed fraction in [0, 1]. Both may be empty.
struct BuildControl {
  std::function<bool()> should_stop;
  std::function<void(const std::string& stage, double fraction)> progress;

  bool Stop() const { return should_stop && should_stop(); }
  void Progress(const std::string& stage, double f) const {
    if (progress) progress(stage, f);
  }
};

/// A closed, oriented triangle surface (the solid's boundary).
///   V  #vertices x 3,  F  #triangles x 3 (counter-clockwise seen from outside)
struct ClosedSurface {
  std::vector<Vec3d> V;
  std::vector<Face> F;
};

/// Reads a triangle surface from OFF, OBJ or PLY (by extension, CGAL's readers). Polygons are
/// triangulated. Fails when the file cannot be read, the surface is not closed (an edge not in
/// exactly two triangles) or is empty.
StatusOr<ClosedSurface> ReadClosedSurface(const std::string& path);
/// Checks that a surface is a closed 2-manifold with finite coordinates (message names the
/// first bad vertex, triangle or edge).
Status ValidateClosedSurface(const ClosedSurface& s);
/// Enclosed volume (divergence theorem; positive for outward orientation) and area.
double SurfaceVolume(const ClosedSurface& s);
double SurfaceArea(const ClosedSurface& s);

/// Puts tets in their canonical order: within each tet the smallest id first and the next
/// smallest second, by an even permutation (so the orientation is kept); then the list in
/// ascending lexicographic order. A pure function of the set of tets.
void CanonicalizeTets(std::vector<Tet>& tets);

/// Raw Delaunay tets of the points (finite cells only), positively oriented, in canonical
/// order (CanonicalizeTets). `#tets x 4` particle ids. Points must be finite; of coincident
/// points only the smallest id is triangulated (the others end up in no tet). CGAL resolves
/// degenerate (cospherical) configurations by a symbolic perturbation that depends on the
/// points alone, so the result is the same for any insertion order, sequential or parallel,
/// and any thread count. `parallel` uses CGAL's Parallel_tag (TBB).
StatusOr<std::vector<Tet>> DelaunayTets(const std::vector<Vec3d>& X, bool parallel = true,
                                        const BuildControl& control = {});

/// How Delaunay tets are carved to the solid.
enum class CarveRule {
  None,     ///< keep every Delaunay tet (the convex hull)
  Bonds,    ///< keep tets whose six edges are all bonds (CarveOptions::bonds)
  Surface,  ///< keep tets whose centroid is inside CarveOptions::surface
  Length,   ///< keep tets whose six edges are all <= CarveOptions::max_edge
};

struct CarveOptions {
  CarveRule rule = CarveRule::None;
  std::vector<Edge> bonds;            ///< for Bonds; also become the mesh's bonds when set
  const ClosedSurface* surface = nullptr;  ///< for Surface (must outlive the call)
  double max_edge = 0;                ///< for Length; with Surface an extra bound when > 0
  bool manifold_boundary = true;      ///< remove tets that make a boundary edge non-manifold
  bool parallel = true;               ///< parallel Delaunay and carving
  /// The Delaunay tets of X when the caller has them already (DelaunayTets of the same X);
  /// null: computed here.
  const std::vector<Tet>* delaunay = nullptr;
};

/// Delaunay of the particles, carved, cleaned, finalized. report->removed_by_carving counts
/// the Delaunay tets dropped (by the rule and by the manifold clean-up; notes tell which).
StatusOr<RestMesh> BuildFromParticles(std::vector<Vec3d> X, const CarveOptions& carve, MeshReport* report = nullptr,
                                      const BuildControl& control = {});

/// Particles filling a closed surface.
struct LatticeOptions {
  double spacing = 0;   ///< h, required (> 0)
  uint64_t seed = 1;    ///< jitter seed; the same seed gives the same particles bit for bit
  double jitter = 0.2;  ///< each coordinate moves uniformly in [-jitter h, +jitter h]
  /// Edge-length bound for the carve, 0 = default sqrt(3) (1 + 2 jitter) h: the longest edge
  /// between two jittered corners of one lattice cube, so no tet inside one cube is removed,
  /// while the long slivers Delaunay puts across concave parts of the hull (which the
  /// centroid test may keep when their centroid falls inside) are removed. Negative: none.
  double max_edge = 0;
  bool parallel = true;
};

/// The jittered lattice points inside `s`, in lattice order (x fastest, then y, then z).
StatusOr<std::vector<Vec3d>> FillSurface(const ClosedSurface& s, const LatticeOptions& opt,
                                         const BuildControl& control = {});

/// FillSurface, Delaunay, carve (centroid inside and edge bound), manifold clean-up, drop the
/// particles left in no tet, finalize.
StatusOr<RestMesh> BuildFromSurface(const ClosedSurface& s, const LatticeOptions& opt, MeshReport* report = nullptr,
                                    const BuildControl& control = {});

}  // namespace shardmesh
