// shardmesh sim: streaming a simulation's frames to where they are meshed.
//
// The simulator is a client like any other: it hands its rest configuration to a FrameSink
// once, then every frame as it is produced. The sink is in-process (ExtractorSink: the
// Extractor of core/extract), a cache file (CacheSink: core/io/Cache.h), the particle files the
// viewer draws (ParticleFileSink), several at once (TeeSink), or the service through the gRPC
// client library (client::ServiceSink, client/lib/ServiceSink.h). RunStream simulates frame
// k + 1 on the calling thread while a worker thread feeds frame k to the sink (a queue of 2
// frames).
//
//   SHARDMESH_ASSIGN_OR_RETURN(auto mesh, MakeRestMesh(sim->model()));
//   ExtractorSink sink(options, [&](const Surface& s) { return writer->Write(s); });
//   SHARDMESH_ASSIGN_OR_RETURN(StreamSummary sum, RunStream(*sim, mesh, sink, frames));
#pragma once

#include "core/common/Status.h"
#include "core/extract/Extractor.h"
#include "core/mesh/RestMesh.h"
#include "sim/Simulator.h"

#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace shardmesh::sim {

/// One frame as it travels. Frame 0 is the initial state (it carries no breaks).
struct FrameMsg {
  int64_t frame = 0;
  double time = 0;                   ///< simulated seconds
  std::vector<float> positions;      ///< N x 3
  std::vector<int32_t> broken_edges; ///< mesh-edge bonds newly broken in this frame (ascending)
  std::vector<int32_t> broken_bonds; ///< every bond newly broken in this frame (ascending)
};

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  /// Called once, before any frame. `model` is the simulator's (bond ids agree with mesh).
  virtual Status Begin(std::shared_ptr<const RestMesh> mesh, const Model& model) = 0;
  virtual Status Consume(const FrameMsg& frame) = 0;
  virtual Status Finish() = 0;
};

/// The RestMesh of a model: FinalizeRestMesh over its particles, tets and full bond list;
/// checks that the mesh keeps the bonds in the model's order (so ids match) and that its
/// edges are exactly the bonds flagged in Model::bond_edge.
StatusOr<std::shared_ptr<const RestMesh>> MakeRestMesh(const Model& model, MeshReport* report = nullptr);

/// Meshes each frame in-process and hands each surface to `on_surface` (may be empty).
class ExtractorSink : public FrameSink {
 public:
  using SurfaceFn = std::function<Status(const Surface&)>;
  ExtractorSink(ExtractOptions options, SurfaceFn on_surface);
  Status Begin(std::shared_ptr<const RestMesh> mesh, const Model& model) override;
  Status Consume(const FrameMsg& frame) override;
  Status Finish() override { return absl::OkStatus(); }
  const Extractor* extractor() const { return ex_.get(); }
  double mesh_ms() const { return mesh_ms_; }      ///< total time in Extractor::Feed
  double output_ms() const { return output_ms_; }  ///< total time in on_surface

 private:
  ExtractOptions options_;
  SurfaceFn on_surface_;
  std::unique_ptr<Extractor> ex_;
  double mesh_ms_ = 0, output_ms_ = 0;
};

/// Appends every frame to an HDF5 cache (rest positions, tets, bonds; all newly broken bonds).
class CacheSink : public FrameSink {
 public:
  explicit CacheSink(std::string path);
  ~CacheSink() override;
  Status Begin(std::shared_ptr<const RestMesh> mesh, const Model& model) override;
  Status Consume(const FrameMsg& frame) override;
  Status Finish() override;

 private:
  std::string path_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Forwards to several sinks in order.
class TeeSink : public FrameSink {
 public:
  explicit TeeSink(std::vector<FrameSink*> sinks) : sinks_(std::move(sinks)) {}
  Status Begin(std::shared_ptr<const RestMesh> mesh, const Model& model) override;
  Status Consume(const FrameMsg& frame) override;
  Status Finish() override;

 private:
  std::vector<FrameSink*> sinks_;
};

/// Writes each frame's particle positions beside the surfaces, as <folder>/particles_<frame,
/// 6 digits>.bin (N x 3 little-endian float32, world space), the file the viewer draws the
/// particles from (docs/viewer.md).
class ParticleFileSink : public FrameSink {
 public:
  explicit ParticleFileSink(std::string folder) : folder_(std::move(folder)) {}
  Status Begin(std::shared_ptr<const RestMesh>, const Model&) override { return absl::OkStatus(); }
  Status Consume(const FrameMsg& frame) override;
  Status Finish() override { return absl::OkStatus(); }

 private:
  std::string folder_;
};

struct StreamProgress {
  int64_t frame = 0, frames = 0;
  int64_t broken_bonds = 0, broken_edges = 0;
  double sim_ms = 0;  ///< this frame's simulation time
};

struct StreamSummary {
  int64_t frames = 0, particles = 0, bonds = 0, mesh_edges = 0, tets = 0;
  int64_t broken_bonds = 0, broken_edges = 0, fragments = 0, fragments_8 = 0;  ///< _8: >= 8 particles
  int64_t bond_updates = 0;
  double sim_ms = 0;     ///< total wall time simulating (calling thread)
  double sink_ms = 0;    ///< total wall time in the sink (worker thread)
  double wall_ms = 0;    ///< whole run
  int32_t substeps = 0;
  double dt = 0;
};

/// The run's summary as `shardmesh sim` prints it (three lines): particles, tets and bonds;
/// frames, substeps, broken bonds and fragments; ms per frame simulating and meshing
/// (`mesh_ms`, `write_ms`: totals in the extractor and in writing) and bond updates/s.
std::string FormatStreamSummary(const StreamSummary& sum, double mesh_ms, double write_ms);

/// Sends frame 0 (the current state) and then `frames - 1` simulated frames to `sink`,
/// overlapping simulation and sink work. Stops at the first error of either side.
StatusOr<StreamSummary> RunStream(Simulator& sim, std::shared_ptr<const RestMesh> mesh, FrameSink& sink,
                                  int64_t frames, const std::function<void(const StreamProgress&)>& progress = {});

}  // namespace shardmesh::sim
