// shardmesh sim: the discretised scene the simulator integrates, before and after meshing.
//
// A Model is every body of a scene turned into particles, one tet mesh over them and the
// peridynamic bonds (Silling 2000, "Reformulation of elasticity theory for discontinuities
// and long-range forces"; the PMB model as in Parks et al., LAMMPS PERI). Bodies are
// concatenated: body b owns particles [first, first + count); tets and bonds never join two
// bodies. Shapes (N particles, T tets, B bonds):
//   X           N      rest positions, metres (world frame at t = 0)
//   v0          N      initial velocities, m/s
//   body        N      body id of each particle
//   tets        T x 4  particle ids, positively oriented
//   bonds       B x 2  (lo, hi), lo < hi, sorted ascending and unique; every tet edge is one
//                      (the RestMesh is built with exactly this list, so bond ids agree)
//   bond_edge   B      1 when the bond is a tet edge (its breaking changes the surface)
//   part        N      which part of its body's shape a particle fills (Bodies.h: 0 the main
//                      shape, k + 1 a vase's handle k); for analysis only, the simulator
//                      ignores it
#pragma once

#include "core/common/Vec.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace shardmesh::sim {

/// How a body moves.
enum class Motion : uint8_t {
  Dynamic = 0,    ///< peridynamic solid: bonds carry force and break
  Rigid = 1,      ///< free rigid body (projectile): contact forces move it, bonds never break
  Kinematic = 2,  ///< follows its keyframed path whatever hits it (the chopping hand)
};
const char* MotionName(Motion m);

/// PMB material. Poisson's ratio is fixed at 1/4 by the bond-based model, so Young's modulus
/// E and the bulk modulus k are tied: k = E / (3 (1 - 2 nu)) = 2E/3.
struct Material {
  std::string name;
  double density = 1000;          ///< kg/m^3
  double bulk_modulus = 1e6;      ///< k, Pa
  double critical_stretch = 0.01; ///< s0: a bond breaks for good once its stretch exceeds it
  /// G0, J/m^2; when > 0 it replaces critical_stretch: s0 = CriticalStretch(*this, delta), so
  /// a body keeps its toughness whatever its spacing (the large variants' finer lattices).
  double fracture_energy = 0;
  double friction = 0.5;          ///< Coulomb coefficient against colliders
  /// A skin of residual compression (tempered glass): the bonds with an end in a body's skin
  /// (its rest-surface particles and those within skin_depth m of one) break at skin_factor s0
  /// instead of s0. 1 = no skin.
  double skin_factor = 1;
  double skin_depth = 0;
};

/// The critical stretch a body of `material` with horizon `delta` (m) uses: the material's
/// critical_stretch, or from its fracture energy G0 the PMB relation of Silling & Askari
/// (2005), s0 = sqrt(5 G0 / (9 k delta)) (the work to break every bond across a unit crack
/// area equals G0).
inline double CriticalStretch(const Material& material, double delta) {
  if (material.fracture_energy > 0) return std::sqrt(5.0 * material.fracture_energy / (9.0 * material.bulk_modulus * delta));
  return material.critical_stretch;
}

/// One key of a kinematic path: at time t (s) the body is rotated by `rotation_deg` (XYZ
/// Euler angles, degrees, about its rest centroid) and its centroid moved by `offset` (m) from
/// where it rests. Between keys, offsets and angles interpolate linearly; outside, the nearest
/// key holds.
struct Keyframe {
  double t = 0;
  Vec3d offset{0, 0, 0};
  Vec3d rotation_deg{0, 0, 0};
};

struct BodyInfo {
  std::string name;
  Motion motion = Motion::Dynamic;
  int32_t material = 0;      ///< index into Model::materials
  int32_t first = 0, count = 0;  ///< particle range
  double spacing = 0;        ///< lattice spacing h, m
  double horizon = 0;        ///< delta, m
  double particle_volume = 0;  ///< V = h^3, m^3
  Vec3d angular_velocity{0, 0, 0};  ///< rad/s about the centroid, for Rigid bodies
  std::vector<Keyframe> path;  ///< Kinematic bodies only
};

struct Model {
  std::vector<Material> materials;
  std::vector<BodyInfo> bodies;
  std::vector<Vec3d> X, v0;
  std::vector<int32_t> body;
  std::vector<std::array<int32_t, 4>> tets;
  std::vector<std::array<int32_t, 2>> bonds;
  std::vector<uint8_t> bond_edge;
  std::vector<uint8_t> part;

  int32_t num_particles() const { return int32_t(X.size()); }
  int64_t num_bonds() const { return int64_t(bonds.size()); }
};

}  // namespace shardmesh::sim
