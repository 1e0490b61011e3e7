// shardmesh: methods side by side on the same frames (issue 7, "Speed against accuracy").
//
// One run feeds every frame of a scene to every method: shardmesh's three transforms
// (per particle, per component, translation only; core/extract/Extractor.h), the OpenVDB
// skinning peer at chosen voxel sizes (core/skin/Skin.h) and, where the scene has a ground
// truth, the truth itself (the shardmesh surface moved by the pieces' true rigid motions,
// as a reference for the counts that are not zero even there, e.g. self-intersections of
// pieces that really overlap). Each method gives one FrameRow per frame; Totals() sums them.
//
// Units: lengths are in mean rest edge lengths h (RestMesh::MeanEdgeLength), times in ms.
// Metrics a method cannot have are NaN (vertex error, popping, volumes, normals and stretch
// for the skinned surface, which has no vertex identity and no rest space) or -1 (counts).
#pragma once

#include "core/cases/CaseTable.h"
#include "core/common/Status.h"
#include "core/extract/Extractor.h"
#include "core/scenes/Synthetic.h"

#include <functional>
#include <string>
#include <vector>

namespace shardmesh {

struct EvalMethod {
  enum class Kind { Shardmesh, Skin, Truth };
  Kind kind = Kind::Shardmesh;
  TransformMethod transform = TransformMethod::PerParticle;  ///< Shardmesh
  F3Set f3 = F3Set::Six;                                     ///< Shardmesh and Truth
  double voxel_h = 0.5, radius_h = 1.0;                      ///< Skin: voxel and radius in h
  std::string label;                                         ///< e.g. "particle", "vdb-h/2"
};

/// particle | component | translation | truth | vdb:VOXEL:RADIUS (both in h, e.g.
/// "vdb:0.5:1.0"); a "+three" suffix on a shardmesh method selects F3 set 2.
StatusOr<EvalMethod> ParseEvalMethod(const std::string& s);
/// per-particle, per-component, translation-only and the peer at voxel h/2 (radius 1.0h),
/// h/3 (0.8h) and h/4 (0.6h): the three settings of the measurements.
std::vector<EvalMethod> DefaultEvalMethods();

struct EvalOptions {
  int first_frame = 0, num_frames = -1;  ///< -1: to the scene's end
  bool self_intersections = true;        ///< the costliest metric
  /// Surface distances both ways (needs ground truth), from each surface's vertices and
  /// triangle centroids, at most 20000 of them (evenly strided).
  bool distances = true;
  bool cracks = true;                    ///< crack test (segments the skin's level set)
  /// A scene without ground truth (a simulation) is judged against shardmesh's per-particle
  /// surface: the distances are measured to it. Its cracks need not split the solid (a
  /// simulated plate cracks but stays one piece), so they are counted where they have opened:
  /// a *crack site* is a broken mesh edge whose particles have moved apart by at least
  /// `crack_width_h` beyond its rest length, and it is open in a surface when the midpoint of
  /// its particles lies outside the surface's solid (the skin's level set is probed there;
  /// shardmesh's surfaces have every broken edge open by construction). false: no distances
  /// and no crack test without truth.
  bool reference_without_truth = true;
  double crack_width_h = 0.5;  ///< the issue's "crack 0.5h wide"
  double noise_h = 0;                    ///< Gaussian position noise added to every particle, in h
  uint32_t noise_seed = 1;
};

struct FrameRow {
  std::string scene, method;
  int frame = 0;
  double ms = 0;  ///< the method's work for this frame (extractor Feed; skin rasterize+mesh), wall clock
  /// The same work's CPU time, all threads of the process (on a loaded machine the steadier
  /// number for a single thread; with several threads it also counts their waiting).
  double cpu_ms = 0;
  /// What the distances and cracks are measured against: "truth" (the scene's rigid motions),
  /// "particle" (shardmesh's per-particle surface, for scenes without truth) or "" (none).
  std::string reference;
  int64_t triangles = 0, vertices = 0;
  double vertex_rms = NAN, vertex_max = NAN;  ///< against the ground truth, in h
  double closure = NAN;                       ///< share of directed edges matched
  int64_t self_intersections = -1;
  double volume_ratio_min = NAN, volume_ratio_max = NAN;  ///< pieces' volume / rest volume
  int64_t pieces = -1;
  double jump_ratio = NAN;       ///< largest vertex jump / largest particle jump since last frame
  double max_vertex_jump = NAN;  ///< in h
  int64_t flipped_normals = -1;
  double stretch = NAN;          ///< largest |l / L - 1| over triangle edges
  double rotation_error_deg = NAN;  ///< mean angle between fitted and true rotations, over the particles vertices follow
  double to_truth_mean = NAN, to_truth_max = NAN;      ///< surface samples -> reference, in h
  double from_truth_mean = NAN, from_truth_max = NAN;  ///< reference samples -> surface, in h
  /// With truth: ground-truth cracks (pairs of adjacent pieces that have broken apart) and
  /// how many the surface separates; without: crack sites and how many are open (EvalOptions).
  int64_t cracks = -1, cracks_open = -1;
  int64_t dropped_particles = -1;  ///< skin: particles OpenVDB ignored
  int64_t active_tets = 0, total_tets = 0;  ///< tets with a broken edge or a boundary face
  int64_t tets_rederived = -1;
  /// Shardmesh: the Feed's split (FeedStats, wall clock) and the minor page faults it took
  /// (frame -1: the split's means and the faults' sum).
  double topology_ms = NAN, rotations_ms = NAN, positions_ms = NAN;
  int64_t page_faults = -1;
};

/// Called after each row (for printing while the run goes on); may be empty.
using RowCallback = std::function<void(const FrameRow&)>;

/// Runs every method over the frames. `scene.motion` and `scene.piece` give the ground truth
/// where piece >= 0; a scene without (a cache, a simulation) gets NaN for the vertex errors
/// and no Truth rows, and its distances and cracks are taken against the per-particle surface
/// (EvalOptions::reference_without_truth; the to_truth / from_truth fields then hold those).
/// Errors name the method and frame. Sets the process's heap to keep freed memory mapped
/// (KeepFreedMemoryMapped, core/common/CpuTime.h) before it times anything.
StatusOr<std::vector<FrameRow>> Evaluate(const SyntheticScene& scene, const std::vector<EvalMethod>& methods,
                                         const EvalOptions& options, const RowCallback& on_row = {});

/// One row per method (frame = -1): mean ms and cpu_ms, largest errors, jump ratio, stretch and volume
/// deviation, smallest closure, summed self-intersections and open cracks.
std::vector<FrameRow> Totals(const std::vector<FrameRow>& rows);

/// A recorded run as a scene without ground truth (piece = -1 everywhere): a cache, a LAMMPS
/// dump or a folder of particle files (core/io/FrameSource.h), with `break_stretch` and
/// `max_edge` overriding the stored values as in ResolveRest (-1 and 0 keep them; a source
/// without listed breaks needs a break stretch). Its `frame` must be called in ascending
/// order (break inference from stretch is sticky).
StatusOr<SyntheticScene> SceneFromFrames(const std::vector<std::string>& inputs, double break_stretch = -1,
                                         double max_edge = 0);

std::string CsvHeader();
std::string CsvLine(const FrameRow& r);

}  // namespace shardmesh
