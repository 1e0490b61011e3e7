// shardmesh sim: turning one body's shape into particles, tets and bonds.
//
// Particles sit on a cubic lattice of spacing h in the body's own frame (optionally jittered
// by up to `jitter * h` per coordinate, from a seeded generator). The rest mesh is the
// Freudenthal (Kuhn) triangulation of that lattice: each lattice cube is cut along its main
// diagonal into 6 tets, consistently in every cube, so the tets conform. A tet is kept when
// its 4 particles lie inside the shape (the carving rule); particles in no kept tet are
// dropped. On an unjittered lattice this is one of the Delaunay triangulations of the
// particles (the 8 corners of a cube are cospherical); it needs no predicates, so it stays
// valid with a small jitter (< 0.1). The bonds are all particle pairs whose lattice offset
// is within the horizon delta (|offset| * h <= delta) and that do not cross a gap of the
// shape (the lattice nodes nearest to 1/3, 1/2, 2/3 of the way must be inside); tet edges
// have lattice offsets of length 1, sqrt 2 or sqrt 3, so with delta >= sqrt(3) h every tet
// edge is a bond (checked).
//
// A large jitter (0.1 <= jitter < 0.5; ~0.5 is one random point per lattice cell) makes an
// irregular body, so that cracks do not follow the lattice planes: the particles are pushed
// apart until no two are closer than `min_gap` h (the contact radius: a pair closer than that
// would be thrown apart by contact the moment its bond breaks), tets that the jitter
// flattens below 0.1 h^3 (or inverts) get their particles' offsets halved until none is, and
// pairs are bonded by their jittered distance (|X_q - X_p| <= delta; tet edges always).
#pragma once

#include "core/common/Status.h"
#include "core/common/Vec.h"

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace shardmesh::sim {

/// A shape in its body frame (metres; primitives centred at the origin, y up).
struct Shape {
  enum class Kind : uint8_t { Sphere, Box, Cylinder, Plate, Vase, Mesh };
  Kind kind = Kind::Sphere;
  double radius = 0.5;              ///< sphere, cylinder, disc plate (0: rectangular plate)
  Vec3d size{1, 1, 1};              ///< box and rectangular plate: full extents x, y, z
  double height = 1;                ///< cylinder (along y)
  double thickness = 0.05;          ///< plate (along y)
  // Vase (axis y): outer radius profile, piecewise linear, as (y, r) with y ascending.
  std::vector<std::array<double, 2>> profile;
  double wall = 0.05, bottom = 0.05;  ///< wall and bottom thickness
  struct Handle {
    double angle_deg = 0;  ///< azimuth of the handle's plane about the y axis (0: +x)
    double y_top = 0.7, y_bottom = 0.3;  ///< where it meets the wall
    double reach = 0.2;    ///< how far it bulges out past the wall
    double thickness = 0.06;  ///< tube diameter
  };
  std::vector<Handle> handles;
  // Closed triangle surface (read by core/mesh/Build.h ReadClosedSurface), already scaled
  // into the body frame.
  std::string path;
  std::vector<Vec3d> mesh_vertices;
  std::vector<std::array<int32_t, 3>> mesh_faces;
};
const char* ShapeKindName(Shape::Kind k);
StatusOr<Shape::Kind> ParseShapeKind(const std::string& s);

/// Axis-aligned bounds of the shape in its frame.
void ShapeBounds(const Shape& s, Vec3d* lo, Vec3d* hi);

/// Whether p (body frame) is inside an analytic shape (not Mesh: meshes are classified a
/// lattice row at a time by FillLattice).
bool InsideAnalytic(const Shape& s, Vec3d p);
/// Which part of an analytic shape p (body frame) is in: -1 outside, 0 the main shape (a
/// vase's wall and bottom), k + 1 a vase's handle k (where a handle runs into the wall, the
/// wall wins). Mesh shapes: -1.
int32_t AnalyticPart(const Shape& s, Vec3d p);

/// One body's discretisation, in the body frame. Shapes: X  N, tets T x 4 (positively
/// oriented), bonds B x 2 sorted unique with lo < hi, bond_edge B (1: a tet edge), part N
/// (AnalyticPart of the particle's lattice node, before jitter; 0 for meshes).
struct LatticeBody {
  std::vector<Vec3d> X;
  std::vector<uint8_t> part;
  std::vector<std::array<int32_t, 4>> tets;
  std::vector<std::array<int32_t, 2>> bonds;
  std::vector<uint8_t> bond_edge;
};

struct LatticeOptions {
  double spacing = 0.05;       ///< h, m
  double horizon = 3.015;      ///< delta / h
  double jitter = 0.0;         ///< max offset per coordinate, in units of h; [0, 0.5)
  double min_gap = 0.9;        ///< jitter >= 0.1: least distance between particles, in h
  uint64_t seed = 1;
  int64_t max_particles = 4000000;  ///< refuse larger bodies (ResourceExhausted)
};

/// Fills `shape` with particles, tets and bonds as described at the top of this file.
/// Errors: bad options, an empty result ("body fills no tet: spacing too large"), too many
/// particles, and (Internal) a tet edge that is not a bond.
StatusOr<LatticeBody> FillLattice(const Shape& shape, const LatticeOptions& options);

}  // namespace shardmesh::sim
