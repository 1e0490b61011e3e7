// shardmesh: the transform step (paper Sect. 3.4) on the CPU: per-particle rigid transforms
// (rotation + the world position of the particle's rest position, its "anchor"), then every
// vertex as x = R_owner (p_rest - X_owner) + anchor_owner. Methods: per particle (the paper,
// with history), per component (the paper's baseline), translation only. Kernel bodies in
// TransformImpl.h.
#pragma once

#include "core/extract/Extractor.h"
#include "core/extract/TransformImpl.h"

#include <vector>

namespace shardmesh {

class Transformer {
 public:
  Transformer(const RestMesh& mesh, TransformMethod method);

  /// Bonds changed: recompute components (per-component method only).
  void BondsChanged(const std::vector<uint8_t>& bond_broken);
  /// One frame: x (N x 3) world positions.
  ///
  /// `only` (N flags; null = every particle) restricts the per-particle method to the
  /// particles some vertex uses (Topology::owns_vertex()); the others are never seen and keep
  /// their rotation. A particle that joins the set (a crack reached it) is first fitted on the
  /// previous frame's positions and bonds (`newly_broken`: the bonds that broke in this frame),
  /// so that its history, which decides where it has no intact bond left or a rank-deficient
  /// neighbourhood (spec section 6), is its last frame's fit, as if it had been fitted all along.
  /// (The two agree exactly wherever the previous frame's fit was well determined.)
  /// The per-particle fit runs over lists of the intact bonds kept from call to call, so
  /// `bond_broken` must be the previous call's with `newly_broken` added (any state on the
  /// first call and after RestoreHistory).
  void Fit(const float* x, const std::vector<uint8_t>& bond_broken, const uint8_t* only = nullptr,
           const std::vector<int32_t>& newly_broken = {});

  /// The positions of the last frame fitted with `only` (empty before it), for the catch-up
  /// above; saved and restored with a session (Extractor::State::last_positions).
  std::vector<float> last_positions() const;
  /// After a restore: `fitted` (N flags) the particles whose history is current, `x_prev`
  /// (N x 3, or empty: no catch-up on the next frame) their last positions.
  void RestoreHistory(const uint8_t* fitted, const std::vector<float>& x_prev);

  const std::vector<Quatf>& rotations() const { return rot_; }
  std::vector<Quatf>& mutable_rotations() { return rot_; }
  const std::vector<float>& anchors() const { return anchor_; }  ///< N x 3

 private:
  const RestMesh& mesh_;
  TransformMethod method_;
  std::vector<Quatf> rot_;
  std::vector<float> rest_rows_;  // RestRows(mesh_) (per particle)
  std::vector<float> pos_rows_;   // PositionRowsOf the positions being fitted (per particle)
  // Per particle: its intact bonds' neighbours, ascending, in live_nbr_[off_i, off_i + live_cnt_[i])
  // with off the mesh's bond CSR (the fit's summation order is the full CSR's, broken skipped).
  // Kept by each Fit from its newly_broken, rebuilt after construction or a restore.
  std::vector<int32_t> live_nbr_, live_cnt_;
  bool lists_valid_ = false;
  std::vector<int64_t> drop_key_;   // DropFromBondLists' scratch: (particle << 32 | neighbour) of a frame's few drops
  std::vector<uint8_t> drop_mark_;  // and the particles of many (N flags)
  /// i's list afresh: its CSR neighbours whose bond is not `broken`, in CSR order.
  void FillBondList(int32_t i, const uint8_t* broken);
  void RebuildBondLists(const std::vector<uint8_t>& bond_broken, const std::vector<int32_t>& newly_broken);
  /// Drops newly_broken from the lists (bond_broken has them): few merged out, many refilled.
  void DropFromBondLists(const std::vector<int32_t>& newly_broken, const std::vector<uint8_t>& bond_broken);
  std::vector<float> anchor_;
  std::vector<uint8_t> fitted_;  // per particle: fitted in the last frame (`only` set)
  bool have_prev_ = false;       // anchor_ holds the last frame's positions (a frame was fitted with `only`)
  std::vector<int32_t> seg_;    // dense component number of each particle (PerComponent)
  std::vector<int32_t> roots_;  // root particle of each component, ascending
  struct Scratch {              // per-component sums, reused every frame
    std::vector<double> cX, cx, A;
    std::vector<int64_t> cnt;
    std::vector<Quatf> crot;
  } scratch_;
};

/// The rest positions as the per-particle fit reads them: N x 4 floats, each X_i less the
/// centre of the rest bounding box (so float keeps the offsets X_j - X_i accurate far from the
/// origin), the 4th word 0 (16-byte rows).
std::vector<float> RestRows(const RestMesh& mesh);

/// x (N x 3) in 16-byte rows (N x 4, the 4th word 0), as the CPU fit reads them (PositionRows).
void PositionRowsOf(const float* x, int32_t N, std::vector<float>& rows);

/// Connected components of the intact bonds: comp[i] = smallest particle id in i's component.
std::vector<int32_t> BondComponents(const RestMesh& mesh, const std::vector<uint8_t>& bond_broken);

/// A particle's rigid transform as vertices read it: the columns of R = QuatToMat(rotation)
/// and w, its anchor, in vector registers (PlaceVertexCols; the 4th lanes 0): one cache line.
struct alignas(64) OwnerFrame {
  CovarianceRow c[3];
  CovarianceRow w;
};

/// Vertex positions and normals for V vertices over N particles' rotations and anchors (CPU,
/// parallel). With many vertices a particle (V >= 4 N: a cracked plate's surface) the OwnerFrame
/// of each particle with owns[i] (the vertex owners) is made once (in `frames`, kept by the
/// caller between frames) and each vertex reads its owner's (PlaceVertexCols); with few (a large
/// block's shell) each vertex converts its owner's rotation itself (TransformVertex), which
/// spares the pass over the particles and the frames' memory traffic. The same result.
void TransformVertices(int64_t V, const int32_t* owner, const float* offset, const float* rest_normal, int32_t N,
                       const uint8_t* owns, const Quatf* rot, const float* anchor, std::vector<OwnerFrame>& frames,
                       float* pos, float* nrm);

}  // namespace shardmesh
