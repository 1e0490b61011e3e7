// shardmesh: the peer a user would pick instead, particle skinning with OpenVDB (issue 7).
// Every particle becomes a sphere of one radius, the spheres are CSG-unioned into a narrow-
// band level set (openvdb::tools::ParticlesToLevelSet) and its zero isosurface is meshed
// (openvdb::tools::volumeToMesh, quads split into triangles). No vertex identity survives
// from frame to frame, so only distance-based metrics apply to this surface.
//
// References: K. Museth, "VDB: High-resolution sparse volumes with dynamic topology", ACM TOG
// 32(3), 2013; OpenVDB 10.0.1 (Debian libopenvdb-dev), tools/ParticlesToLevelSet.h and
// tools/VolumeToMesh.h.
//
// OpenVDB ignores particles whose radius is under `Rmin` voxels (default 1.5): at voxel h/2
// a radius of 0.6h is 1.2 voxels and every particle would be dropped. SkinOptions::rmin_voxels
// is therefore 0 by default; SkinSurface::dropped_particles reports what OpenVDB ignored.
#pragma once

#include "core/common/Status.h"

#include <cstdint>
#include <vector>

namespace shardmesh {

struct SkinOptions {
  double voxel = 0;         ///< voxel size, world units (> 0)
  double radius = 0;        ///< sphere radius, world units (> 0)
  double half_width = 3;    ///< narrow-band half width, voxels (>= 1)
  double rmin_voxels = 0;   ///< OpenVDB's minimum radius in voxels (see above)
  /// Also label each particle with the connected region of the solid (phi < 0) holding it,
  /// for the crack test (costs a segmentation; not part of the timed work).
  bool label_particles = false;
  /// World points (P x 3) whose side of the surface is reported in SkinSurface::probe_inside
  /// (the level set sampled trilinearly there; not part of the timed work).
  std::vector<float> probe_points;
};

/// One skinned frame. Shapes: positions V x 3, indices T x 3 (counter-clockwise from
/// outside), particle_region N (-1: the particle lies in no region), probe_inside P.
struct SkinSurface {
  std::vector<float> positions;
  std::vector<uint32_t> indices;
  std::vector<int32_t> particle_region;
  std::vector<uint8_t> probe_inside;  ///< P: 1 where the probe point lies inside the solid (phi < 0)
  int32_t num_regions = 0;
  int64_t dropped_particles = 0;  ///< ignored by OpenVDB for being under Rmin
  double rasterize_ms = 0, mesh_ms = 0, label_ms = 0;  ///< wall clock
  double cpu_ms = 0;  ///< process CPU time (all threads) of rasterize + mesh
  size_t num_vertices() const { return positions.size() / 3; }
  size_t num_triangles() const { return indices.size() / 3; }
};

/// Skins `positions` (N x 3 float32). Errors: bad sizes or options (naming the option),
/// a non-finite coordinate (naming the particle or probe).
StatusOr<SkinSurface> SkinParticles(const float* positions, size_t num_floats, const SkinOptions& options);

}  // namespace shardmesh
