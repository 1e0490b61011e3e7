// shardmesh sim: numbers that say what a run's fracture looks like (docs/scenes.md tables,
// the scene tests, the `shardmesh sim` summary).
//
//   FractureStats st = AnalyzeFracture(*sim);      // after the last frame
//   std::fputs(FormatFractureStats(st).c_str(), stdout);
//
// A piece is a connected component of the intact bonds (Simulator::Fragments). Per body: its
// pieces, the sizes of the largest, the share of its particles in "dust" (pieces of fewer
// than `dust_below` particles), its broken bonds, how many broken tet edges lie inside the
// body (neither end on the rest mesh's boundary surface, so the crack cannot be seen from
// outside), for flat bodies the radial cracks around the impact, and for each part of its
// shape past the main one (a vase's handles, Model::part) whether it left the main piece.
#pragma once

#include "sim/Simulator.h"

#include <cstdint>
#include <string>
#include <vector>

namespace shardmesh::sim {

struct PartStats {
  int32_t part = 0;            ///< Model::part value (k + 1 = handle k)
  int32_t particles = 0;
  double in_main = 0;          ///< share of its particles in the body's largest piece, [0, 1]
  int32_t pieces = 0;          ///< pieces its particles are in
};

/// Radial cracks of a flat body around the centre of its broken bonds (rest positions, in the
/// plane of its two longer extents): the ring from 0.5 to 0.8 of its half extent (past the
/// crater, short of the rim) is cut into 36 sectors of 10 degrees; a sector is cracked when at least
/// 8% of the body's bonds with their midpoint in it are broken (one broken bond used to do:
/// the scattered bonds a stress wave breaks then counted as cracks).
struct RadialCracks {
  int32_t sectors_cracked = 0;  ///< of 36
  int32_t runs = 0;             ///< maximal runs of cracked sectors (circularly): separate cracks
};

struct BodyStats {
  std::string name;
  Motion motion = Motion::Dynamic;
  int32_t particles = 0;
  int64_t bonds = 0, broken_bonds = 0;
  int64_t edges = 0, broken_edges = 0;  ///< tet-edge bonds
  int64_t broken_edges_inside = 0;      ///< broken tet edges with neither end on the surface
  int32_t pieces = 0;                   ///< pieces holding its particles
  std::vector<int32_t> largest;         ///< particles of its largest pieces, descending (<= 6)
  double dust = 0;                      ///< share of its particles in pieces < dust_below
  bool flat = false;                    ///< thinnest rest extent < 1/4 of the longest
  RadialCracks radial;                  ///< flat bodies with broken bonds only
  std::vector<PartStats> parts;         ///< parts 1.. (handles), when the body has any
};

struct FractureStats {
  int32_t pieces = 0;  ///< over the whole scene (rigid and kinematic bodies are one each)
  int32_t dust_below = 10;
  std::vector<BodyStats> bodies;
};

/// Per particle: 1 if it lies on the boundary surface of the rest tet mesh (a vertex of a face
/// used by one tet only).
std::vector<uint8_t> RestSurfaceParticles(const Model& m);

/// The bounding box of a body's rest positions, and its thinnest axis (0, 1 or 2).
struct RestBox {
  Vec3d lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  int thinnest() const;
};
RestBox BodyRestBox(const Model& m, const BodyInfo& b);

/// A body's damage (per particle, the share of its bonds broken) and its interior damage that
/// no face shows (docs/scenes.md, the glass plate): of the interior particles (not on the rest
/// surface) with damage > `threshold`, those with no surface particle damaged above it within
/// 1 spacing across the body's thinnest rest extent (in the plane of the other two: a plate's
/// column of particles above and below), so the damage shows on neither face.
struct InteriorDamage {
  std::vector<double> damage;    ///< the body's particles, in order
  std::vector<uint8_t> surface;  ///< the same: 1 on the rest surface
  int32_t interior = 0;          ///< interior particles damaged above the threshold
  int32_t hidden = 0;            ///< of those, under undamaged faces
  int32_t surface_particles = 0, surface_damaged = 0;
};
InteriorDamage HiddenInteriorDamage(const Simulator& sim, int32_t body, double threshold = 0.15);

/// The statistics of the simulator's current state. `dust_below` >= 1.
FractureStats AnalyzeFracture(const Simulator& sim, int32_t dust_below = 10);

/// One line per dynamic body (and one per part), for a terminal or a log.
std::string FormatFractureStats(const FractureStats& stats);

}  // namespace shardmesh::sim
