#include "core/extract/Extractor.h"

#include "core/extract/Backend.h"
#include "core/extract/BreakInference.h"
#include "core/extract/FrameChecks.h"
#include "core/extract/Pieces.h"
#include "core/extract/ExtractorCUDA.h"
#include "core/extract/Topology.h"
#include "core/extract/Transform.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>

namespace shardmesh {

const char* TransformMethodName(TransformMethod m) {
  switch (m) {
    case TransformMethod::PerParticle: return "particle";
    case TransformMethod::PerComponent: return "component";
    default: return "translation";
  }
}

StatusOr<TransformMethod> ParseTransformMethod(const std::string& s) {
  if (s == "particle" || s == "per-particle") return TransformMethod::PerParticle;
  if (s == "component" || s == "per-component") return TransformMethod::PerComponent;
  if (s == "translation" || s == "translation-only") return TransformMethod::TranslationOnly;
  return InvalidArgument("unknown transform method '{}' (expected particle, component or translation)", s);
}

StatusOr<F3Set> ParseF3Set(const std::string& s) {
  if (s == "six") return F3Set::Six;
  if (s == "three") return F3Set::Three;
  return InvalidArgument("--f3 must be six or three, got '{}'", s);
}

namespace {

using Clock = std::chrono::steady_clock;
double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

class CpuExtractor final : public Extractor {
 public:
  CpuExtractor(std::shared_ptr<const RestMesh> mesh, ExtractOptions opt)
      : mesh_(std::move(mesh)), opt_(std::move(opt)), topo_(*mesh_, opt_.f3, opt_.cut_t),
        xf_(*mesh_, opt_.method), bond_broken_(mesh_->num_bonds(), 0) {
    SwapSurface();  // the surface holds them from now on
    surface_.topology_version = topo_.version();
    pieces_.Reset(*mesh_, bond_broken_);
    pieces_.Apply(&surface_, true);
  }

  Status Feed(const float* x, size_t n, const std::vector<int32_t>& broken, const FeedInference& infer) override {
    const auto t0 = Clock::now();
    SHARDMESH_RETURN_IF_ERROR(ValidatePositions(x, n, mesh_->num_particles()));
    SHARDMESH_RETURN_IF_ERROR(ValidateBrokenBonds(broken, mesh_->num_bonds()));
    SHARDMESH_RETURN_IF_ERROR(CheckInference(infer));
    // Validated: from here on nothing fails.
    stats_ = FeedStats{};
    std::vector<int32_t> new_edges, new_bonds;
    for (int32_t b : broken) {
      if (bond_broken_[b]) continue;
      bond_broken_[b] = 1;
      new_bonds.push_back(b);
    }
    if (infer.threshold > 0) {
      const auto ti = Clock::now();
      const size_t first = new_bonds.size();
      SHARDMESH_RETURN_IF_ERROR(
          InferBreaks(*mesh_, x, n, infer.threshold, bond_broken_, &new_bonds, &infer_scratch_));
      if (infer.found) infer.found->assign(new_bonds.begin() + int64_t(first), new_bonds.end());
      stats_.infer_ms = Ms(ti, Clock::now());
    }
    for (int32_t b : new_bonds)
      if (mesh_->bond_edge[b] >= 0) new_edges.push_back(mesh_->bond_edge[b]);
    const auto t1 = Clock::now();
    stats_.tets_rederived = new_edges.empty() ? 0 : BreakEdges(new_edges);
    const auto t2 = Clock::now();
    if (!new_bonds.empty()) xf_.BondsChanged(bond_broken_);
    // Per particle, only the particles some vertex follows are fitted (spec section 8: work
    // follows what exists); Transformer::Fit keeps the others' history exact.
    xf_.Fit(x, bond_broken_, topo_.owns_vertex().data(), new_bonds);
    const auto t3 = Clock::now();
    if (topo_.version() != surface_.topology_version) {
      surface_.topology_version = topo_.version();
      stats_.topology_changed = true;
    }
    const int64_t V = topo_.num_vertices();
    surface_.positions.resize(3 * size_t(V));
    surface_.normals.resize(3 * size_t(V));
    TransformVertices(V, surface_.owner.data(), topo_.vertex_offset().data(),
                      topo_.vertex_rest_normal().data(), mesh_->num_particles(), topo_.owns_vertex().data(),
                      xf_.rotations().data(), xf_.anchors().data(), owner_frames_, surface_.positions.data(),
                      surface_.normals.data());
    if (!new_bonds.empty()) pieces_.Update(*mesh_, bond_broken_, new_bonds);
    pieces_.Apply(&surface_, false);
    surface_.frame = frames_++;
    const auto t4 = Clock::now();
    stats_.upload_ms = Ms(t0, t1);
    stats_.topology_ms = Ms(t1, t2);
    stats_.rotations_ms = Ms(t2, t3);
    stats_.positions_ms = Ms(t3, t4);
    return absl::OkStatus();
  }

  const Surface& surface() const override { return surface_; }
  const FeedStats& last_stats() const override { return stats_; }
  Device device() const override { return Device::Cpu; }
  const RestMesh& mesh() const override { return *mesh_; }
  const ExtractOptions& options() const override { return opt_; }

  State SaveState() const override {
    State s;
    s.bond_broken = bond_broken_;
    s.frames = frames_;
    s.vertex_keys = topo_.vertex_key();
    s.last_positions = xf_.last_positions();
    s.rotations = QuatsToFloats(xf_.rotations());
    s.pieces = pieces_.piece();
    s.next_piece = pieces_.next_id();
    return s;
  }

  Status RestoreState(const State& s) override {
    SHARDMESH_ASSIGN_OR_RETURN(std::vector<Quatf> q, CheckState(s, *mesh_, bond_broken_));
    PieceTracker pieces;  // checked before anything changes
    if (s.pieces.empty())
      pieces.Reset(*mesh_, s.bond_broken);
    else
      SHARDMESH_RETURN_IF_ERROR(pieces.Restore(*mesh_, s.bond_broken, s.pieces, s.next_piece));
    const int32_t B = mesh_->num_bonds();
    std::vector<int32_t> edges;
    for (int32_t b = 0; b < B; ++b)
      if (s.bond_broken[b] && !bond_broken_[b] && mesh_->bond_edge[b] >= 0) edges.push_back(mesh_->bond_edge[b]);
    SwapSurface();
    const Status pre = topo_.PreassignVertices(s.vertex_keys);
    SwapSurface();
    SHARDMESH_RETURN_IF_ERROR(pre);
    bond_broken_ = s.bond_broken;
    BreakEdges(edges);
    xf_.BondsChanged(bond_broken_);
    xf_.mutable_rotations() = q;
    xf_.RestoreHistory(topo_.owns_vertex().data(), s.last_positions);
    frames_ = s.frames;
    surface_.topology_version = topo_.version();
    pieces_ = std::move(pieces);
    pieces_.Apply(&surface_, true);
    return absl::OkStatus();
  }

 private:
  // The triangles, vertex owners and rest points live in surface_ and are never copied:
  // they go back to the topology for a change (which edits the triangles in place and appends
  // vertices) and come out again.
  void SwapSurface() { topo_.SwapSurface(surface_.indices, surface_.interior, surface_.owner, surface_.rest); }
  int64_t BreakEdges(const std::vector<int32_t>& edges) {
    SwapSurface();
    const int64_t n = topo_.BreakEdges(edges);
    SwapSurface();
    return n;
  }

  std::shared_ptr<const RestMesh> mesh_;
  ExtractOptions opt_;
  Topology topo_;
  Transformer xf_;
  std::vector<uint8_t> bond_broken_;
  PieceTracker pieces_;
  Surface surface_;
  std::vector<OwnerFrame> owner_frames_;  // TransformVertices' per-particle scratch
  BreakInferenceScratch infer_scratch_;
  FeedStats stats_;
  int64_t frames_ = 0;
};

}  // namespace

StatusOr<std::unique_ptr<Extractor>> Extractor::Create(std::shared_ptr<const RestMesh> mesh,
                                                        ExtractOptions options) {
  if (!mesh) return InvalidArgument("no rest mesh");
  if (mesh->num_tets() == 0) return InvalidArgument("rest mesh has no tets");
  if (mesh->bond_adj_offsets.size() != size_t(mesh->num_particles()) + 1)
    return InvalidArgument("rest mesh is not finalized (call FinalizeRestMesh)");
  if (!options.cut_t.empty()) {
    if (options.cut_t.size() != size_t(mesh->num_edges()))
      return InvalidArgument("cut_t: {} values for {} edges", options.cut_t.size(), mesh->num_edges());
    for (size_t e = 0; e < options.cut_t.size(); ++e)
      if (!(options.cut_t[e] > 0.f && options.cut_t[e] < 1.f))
        return InvalidArgument("cut_t: edge {} has t = {} (must be in (0, 1))", e, options.cut_t[e]);
  }
  if (options.f3 != F3Set::Six && options.f3 != F3Set::Three) return InvalidArgument("f3: unknown set");
  std::string reason;
  SHARDMESH_ASSIGN_OR_RETURN(Device d, ChooseDevice(options.backend, &reason));
  spdlog::info("extractor backend: {}", reason);
  if (d == Device::Cuda) return CreateCudaExtractor(std::move(mesh), std::move(options));
  return std::unique_ptr<Extractor>(new CpuExtractor(std::move(mesh), std::move(options)));
}

}  // namespace shardmesh
