// shardmesh: the in-process API. One Extractor per session: it keeps the rest mesh, the
// broken-edge bits, the rest-space surface and the per-particle rotation history, and turns
// each frame (positions + newly broken bonds) into that frame's Surface.
//
//   auto ex = Extractor::Create(mesh, options);           // StatusOr<std::unique_ptr<...>>
//   ex->Feed(frame_positions /* N x 3 float */, broken_bond_ids);
//   const Surface& s = ex->surface();
//
// The topology step re-derives only the tets whose pattern changed; the transform step runs
// every frame over the particles and the vertices that exist. A Feed that fails (wrong counts,
// NaN positions, unknown bond ids) leaves the session exactly as it was.
#pragma once

#include "core/cases/CaseTable.h"
#include "core/common/Status.h"
#include "core/extract/Surface.h"
#include "core/mesh/RestMesh.h"

#include <memory>
#include <vector>

namespace shardmesh {

enum class TransformMethod : uint8_t {
  PerParticle = 0,     ///< the paper: Procrustes about each particle over its intact bonds
  PerComponent = 1,    ///< the paper's baseline: one Kabsch fit per component of intact bonds
  TranslationOnly = 2, ///< R = I: a lower bound
};
const char* TransformMethodName(TransformMethod m);
StatusOr<TransformMethod> ParseTransformMethod(const std::string& s);  ///< particle|component|translation
StatusOr<F3Set> ParseF3Set(const std::string& s);                      ///< six|three (F3 face topology set)

/// Backend request: Auto picks CUDA when built with it and a GPU is present.
enum class BackendChoice : uint8_t { Auto = 0, Cpu = 1, Cuda = 2 };

struct ExtractOptions {
  TransformMethod method = TransformMethod::PerParticle;
  F3Set f3 = F3Set::Six;
  /// Per-edge cut-point parameter t_e in (0, 1), measured from the edge's lower particle id;
  /// empty means 1/2 for every edge.
  std::vector<float> cut_t;
  BackendChoice backend = BackendChoice::Auto;
};

/// Per-stage timings of the last Feed, milliseconds.
struct FeedStats {
  double upload_ms = 0, topology_ms = 0, rotations_ms = 0, positions_ms = 0, download_ms = 0;
  double infer_ms = 0;  ///< break inference (FeedInference), on the backend's own device
  int64_t tets_rederived = 0;
  bool topology_changed = false;
};

/// Break inference inside a Feed (core/extract/BreakInference.h's criterion, run by the
/// backend on its own device): the bonds the criterion finds at `threshold` over the frame's
/// positions and the bonds intact after the frame's listed breaks are broken in this frame
/// too, and their ids (ascending) go to `found` (may be null). threshold 0: no inference.
struct FeedInference {
  double threshold = 0;
  std::vector<int32_t>* found = nullptr;
};

class Extractor {
 public:
  virtual ~Extractor() = default;

  static StatusOr<std::unique_ptr<Extractor>> Create(std::shared_ptr<const RestMesh> mesh,
                                                     ExtractOptions options);

  /// Feeds one frame: `positions` N x 3 float32 (all particles), `broken_bonds` the ids of the
  /// bonds newly broken in this frame (already broken ones are accepted and ignored). The
  /// first frame may break bonds too. `infer`: break inference as well (FeedInference). On
  /// error nothing changes, except on a device fault (CUDA), after which the session refuses
  /// every further frame.
  virtual Status Feed(const float* positions, size_t num_floats, const std::vector<int32_t>& broken_bonds,
                      const FeedInference& infer = {}) = 0;

  virtual const Surface& surface() const = 0;
  virtual const FeedStats& last_stats() const = 0;
  virtual Device device() const = 0;
  virtual const RestMesh& mesh() const = 0;
  virtual const ExtractOptions& options() const = 0;

  /// Session state, for persistence and resume: a flag per bond (1 = broken), per-particle
  /// rotations as the unit quaternions the backend holds (w, x, y, z; N x 4, exact: a
  /// restored session warm-starts its fits from the same bits), the vertex identities in id order (so a restored
  /// session numbers vertices exactly as before), the number of frames fed and (CPU) the
  /// last frame's positions.
  struct State {
    std::vector<uint8_t> bond_broken;
    std::vector<float> rotations;
    std::vector<int64_t> vertex_keys;
    int64_t frames = 0;
    /// The last frame's positions (N x 3) where the backend fits only the particles vertices
    /// use (CPU); empty otherwise. Lets a restored session fit a particle a crack reaches
    /// next exactly as the uninterrupted session would (Transformer::Fit).
    std::vector<float> last_positions;
    /// Piece ids (N) and the next unused id (PieceTracker); empty in states saved before
    /// pieces existed (then numbered afresh from the broken bonds).
    std::vector<int32_t> pieces;
    int32_t next_piece = 0;
  };
  virtual State SaveState() const = 0;
  virtual Status RestoreState(const State& s) = 0;
};

}  // namespace shardmesh
