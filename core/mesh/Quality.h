// shardmesh: quality figures of a rest mesh (for `shardmesh mesh info` and the tests).
//
// Dihedral angle of a tet at an edge: the interior angle between the two faces that share
// the edge, pi minus the angle between their outward normals. A sliver is a tet whose
// smallest dihedral angle is below `sliver_degrees` (flat tets with well-spaced vertices,
// which Delaunay leaves in; they make rest-space crack triangles of near-zero area).
#pragma once

#include "core/mesh/RestMesh.h"

#include <array>
#include <cstdint>

namespace shardmesh {

struct MeshQuality {
  int64_t particles = 0, tets = 0, edges = 0, faces = 0, boundary_faces = 0, bonds = 0;
  int64_t unreferenced_particles = 0;
  double volume = 0;                 ///< sum of tet volumes
  double min_tet_volume = 0, max_tet_volume = 0;
  double min_dihedral_deg = 0, max_dihedral_deg = 0;
  int64_t slivers = 0;               ///< tets with min dihedral < sliver_degrees
  double sliver_degrees = 5;
  double mean_edge = 0, min_edge = 0, max_edge = 0;
  Vec3d lo{0, 0, 0}, hi{0, 0, 0};    ///< bounding box of the particles
};

/// The six dihedral angles (radians) of tet (a, b, c, d), in the edge order of kTetEdgeVerts.
std::array<double, 6> DihedralAngles(Vec3d a, Vec3d b, Vec3d c, Vec3d d);

/// Quality figures of a finalized mesh (OpenMP over tets).
MeshQuality ComputeQuality(const RestMesh& m, double sliver_degrees = 5);

}  // namespace shardmesh
