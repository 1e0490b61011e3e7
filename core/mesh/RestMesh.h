// shardmesh: the rest mesh, a tetrahedral mesh over the rest-configuration particles.
//
// Shapes (N particles, T tets, E edges, F faces, B bonds):
//   X          N       rest positions (double)
//   tets       T x 4   particle ids, positively oriented: det(X1-X0, X2-X0, X3-X0) > 0
//   edges      E x 2   unique undirected edges, (lo, hi) with lo < hi, sorted
//   tet_edges  T x 6   edge ids in the local order e01, e02, e03, e12, e13, e23
//   faces      F x 3   unique faces, ascending particle ids, sorted
//   tet_faces  T x 4   face ids; face k is the face opposite local vertex k
//   face_tets  F x 2   the tets on each side, ascending (second -1 when the face is on the boundary)
//   adj_offsets N+1, adj   particle adjacency over mesh edges, CSR, neighbours ascending
//   bonds      B x 2   interaction pairs (lo, hi), in the caller's order (bond ids are the
//                      caller's; each pair is stored lo first); a superset of the edges
//   edge_bond  E       the bond of each edge; bond_edge B: the edge of each bond or -1
//   bond_adj_offsets N+1, bond_adj, bond_adj_id   per-particle bond CSR: neighbour particle
//                      and bond id, neighbours ascending (the Procrustes fit runs over these)
//
// A RestMesh is immutable once built (Finalize computes every derived array) and is shared
// between sessions through std::shared_ptr<const RestMesh>.
#pragma once

#include "core/common/Status.h"
#include "core/common/Vec.h"

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace shardmesh {

using Tet = std::array<int32_t, 4>;
using Edge = std::array<int32_t, 2>;
using Face = std::array<int32_t, 3>;

/// Local vertex pairs of the six tet edges, in the order used everywhere (bit k of a
/// pattern is edge k): e01, e02, e03, e12, e13, e23.
inline constexpr int kTetEdgeVerts[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};

/// What building or validating a mesh changed or found, for the user to read.
struct MeshReport {
  int64_t inverted_fixed = 0;        ///< tets given with negative orientation, reordered
  int64_t removed_by_carving = 0;    ///< Delaunay tets dropped by the carving rule
  int64_t unreferenced_particles = 0;  ///< particles in no tet
  std::vector<std::string> notes;    ///< human-readable lines
};

struct RestMesh {
  std::vector<Vec3d> X;
  std::vector<Tet> tets;
  std::vector<Edge> edges;
  std::vector<std::array<int32_t, 6>> tet_edges;
  std::vector<Face> faces;
  std::vector<std::array<int32_t, 4>> tet_faces;
  std::vector<std::array<int32_t, 2>> face_tets;
  std::vector<uint8_t> face_boundary;  ///< 1 when the face belongs to exactly one tet
  std::vector<int32_t> adj_offsets, adj;
  std::vector<Edge> bonds;
  std::vector<int32_t> edge_bond, bond_edge;
  std::vector<int32_t> bond_adj_offsets, bond_adj, bond_adj_id;

  int32_t num_particles() const { return int32_t(X.size()); }
  int32_t num_tets() const { return int32_t(tets.size()); }
  int32_t num_edges() const { return int32_t(edges.size()); }
  int32_t num_faces() const { return int32_t(faces.size()); }
  int32_t num_bonds() const { return int32_t(bonds.size()); }

  /// Edge id of (a, b) in either order, or -1. O(log degree).
  int32_t FindEdge(int32_t a, int32_t b) const;
  /// Total rest volume (sum of tet volumes).
  double Volume() const;
  /// Mean rest edge length.
  double MeanEdgeLength() const;
};

/// Validates X and tets and computes every derived array. Checks, each with a message that
/// names the element: non-finite coordinates, indices out of range, repeated vertices in a
/// tet, duplicate tets, zero-volume tets (|det| <= 1e-12 * L^3 with L the tet's longest edge);
/// inverted tets are fixed (two vertices swapped) and counted in the report; particles in no
/// tet are reported. Inverted tets have local vertices 2 and 3 swapped; a face in three or more
/// tets is an error (overlapping tets). `bonds` empty means "the mesh edges"; otherwise every mesh edge must be a
/// bond (else InvalidArgument naming the first missing edge).
StatusOr<RestMesh> FinalizeRestMesh(std::vector<Vec3d> X, std::vector<Tet> tets,
                                    std::vector<Edge> bonds = {}, MeshReport* report = nullptr);

}  // namespace shardmesh
