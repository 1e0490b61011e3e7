// shardmesh: synthetic fracture scenes with a known answer, for tests, the demo, benchmarks
// and the accuracy charts. Each piece moves on a known rigid path, so every output vertex has
// a ground-truth position.
//
//   BlockLattice      a jittered lattice block split into tets (6 per cell, Kuhn split)
//   FragmentedBlock   the block cut into Voronoi fragments (bonds across fragments broken),
//                     each fragment flying apart on its own rigid path (rotation + translation)
//   HingedScene       two blocks joined by a thin bridge that bends: each block rigid, the
//                     bridge not; per particle follows each block, per component cannot
#pragma once

#include "core/common/Status.h"
#include "core/mesh/RestMesh.h"

#include <functional>
#include <memory>
#include <vector>

namespace shardmesh {

/// Jittered lattice block of nx x ny x nz cells of size h (particles on the (n+1)^3 nodes,
/// moved by up to jitter*h, seeded), 6 tets per cell. Bonds = mesh edges.
StatusOr<RestMesh> BlockLattice(int nx, int ny, int nz, double h, double jitter, uint32_t seed);

/// A rigid transform x = R p + t (row-major R).
struct Rigid {
  double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  double t[3] = {0, 0, 0};
  Vec3d Apply(const Vec3d& p) const {
    return {R[0] * p.x + R[1] * p.y + R[2] * p.z + t[0], R[3] * p.x + R[4] * p.y + R[5] * p.z + t[1],
            R[6] * p.x + R[7] * p.y + R[8] * p.z + t[2]};
  }
};
/// Rotation by `angle` radians about unit `axis` through `center`, then translation `shift`.
Rigid RigidAbout(const Vec3d& center, const Vec3d& axis, double angle, const Vec3d& shift);

struct SyntheticScene {
  std::string name;
  std::shared_ptr<RestMesh> mesh;
  int num_frames = 0;
  /// Ground-truth rigid piece of each particle, or -1 where the motion is not rigid.
  std::vector<int32_t> piece;
  /// Frame k: world positions (N x 3) and the bonds that break at this frame.
  std::function<void(int k, std::vector<float>& x, std::vector<int32_t>& broken)> frame;
  /// Frame k: the rigid motion of piece p (valid for p >= 0).
  std::function<Rigid(int k, int p)> motion;
};

/// n^3 cells of size h, `fragments` Voronoi fragments; bonds across fragments break at
/// `break_frame`; from then on fragment f rotates and drifts away from the block's centre.
StatusOr<SyntheticScene> FragmentedBlock(int n, int fragments, int frames, uint32_t seed,
                                         int break_frame = 1);

/// Two n x n x n blocks side by side joined by a 1-cell-thick bridge; the second block swings
/// about the bridge by up to `max_angle` radians over the frames, the bridge bending smoothly.
StatusOr<SyntheticScene> HingedScene(int n, int frames, double max_angle);

}  // namespace shardmesh
