// shardmesh: piece ids, the fragments a renderer or an effects tool treats as objects (Houdini's
// `piece` / `name`, rigid-body workflows). A piece is a connected component of the particles by
// their intact bonds; a vertex's piece is its owner's.
//
// Ids are deterministic and stable while a piece exists:
//   - at the start the components are numbered 0, 1, ... in ascending order of their smallest
//     particle id;
//   - when bonds break, a piece that falls apart keeps its id on the part that holds its
//     smallest particle; each other part gets the next unused id (ids are never reused). The
//     breaks of a frame are taken in ascending bond id, so the numbering of a piece that falls
//     into several parts in one frame follows them.
// Finding whether a broken bond split its piece is a search from both ends at once over the
// intact bonds: it stops when the two meet (the piece holds) or when one side runs out (that
// side is a part), so it costs about the smaller part, not the piece. After a split, the
// particles the part found was bonded to are searched pairwise the same way (the rest of the
// piece may have been joined only through it). Where the part found holds the piece's smallest
// particle, the rest takes the new id: one pass over the particles.
//
// Shapes: piece() is N (one id per particle); Apply writes Surface::piece (V).
#pragma once

#include "core/common/Status.h"
#include "core/extract/Surface.h"
#include "core/mesh/RestMesh.h"

#include <cstdint>
#include <vector>

namespace shardmesh {

/// The connected components of the particles by their intact bonds (`broken`: B bytes,
/// nonzero = broken), numbered 0, 1, ... in ascending order of their smallest particle: one
/// label per particle (N); `count` gets the number of components.
std::vector<int32_t> BondComponents(const RestMesh& mesh, const std::vector<uint8_t>& broken, int32_t* count);

class PieceTracker {
 public:
  /// Numbers the components of the intact bonds (`broken`: B bytes, nonzero = broken).
  void Reset(const RestMesh& mesh, const std::vector<uint8_t>& broken);
  /// After the bonds `new_bonds` were marked in `broken`: splits the pieces they part. Returns
  /// whether any particle's id changed.
  bool Update(const RestMesh& mesh, const std::vector<uint8_t>& broken, std::vector<int32_t> new_bonds);
  /// Sets s->piece from the owners (where the topology or the pieces changed since the last
  /// call, or force) and s->pieces_version.
  void Apply(Surface* s, bool force) const;

  const std::vector<int32_t>& piece() const { return piece_; }
  int32_t next_id() const { return int32_t(piece_min_.size()); }
  uint64_t version() const { return version_; }

  /// Restores saved ids (N of them, each below next_id, as piece() and next_id() gave them).
  Status Restore(const RestMesh& mesh, const std::vector<uint8_t>& broken, std::vector<int32_t> piece,
                 int32_t next_id);

 private:
  /// Whether a and c are no longer joined by intact bonds; then side_ holds the part of one of
  /// them (the one whose search ran out first) and side_of_a_ says which.
  bool Parted(const RestMesh& mesh, const std::vector<uint8_t>& broken, int32_t a, int32_t c);

  std::vector<int32_t> piece_;      ///< N
  std::vector<int32_t> piece_min_;  ///< per id: its smallest particle
  uint64_t version_ = 0;
  mutable uint64_t applied_version_ = ~uint64_t(0), applied_topology_ = ~uint64_t(0);
  // Search scratch: visit marks of the two sides (a stamp per search) and the two queues.
  std::vector<uint32_t> mark_a_, mark_b_, mark_t_;
  uint32_t stamp_ = 0, touch_stamp_ = 0;
  std::vector<int32_t> qa_, qb_, side_;
  bool side_of_a_ = false;
};

}  // namespace shardmesh
