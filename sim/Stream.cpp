// shardmesh sim: sinks and the overlapped simulate / mesh loop (see Stream.h).
#include "sim/Stream.h"

#include "core/io/SurfaceWriter.h"

#include <fmt/format.h>

#include "core/io/Cache.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

namespace shardmesh::sim {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

StatusOr<std::shared_ptr<const RestMesh>> MakeRestMesh(const Model& model, MeshReport* report) {
  std::vector<Edge> bonds(model.bonds.begin(), model.bonds.end());
  std::vector<Tet> tets(model.tets.begin(), model.tets.end());
  SHARDMESH_ASSIGN_OR_RETURN(RestMesh mesh, FinalizeRestMesh(model.X, std::move(tets), std::move(bonds), report));
  if (mesh.num_bonds() != int32_t(model.bonds.size()))
    return Internal("rest mesh has {} bonds, the model {}", mesh.num_bonds(), model.bonds.size());
  for (size_t b = 0; b < model.bonds.size(); ++b) {
    if (mesh.bonds[b] != model.bonds[b])
      return Internal("rest mesh bond {} is ({}, {}), the model's ({}, {}): ids would not match", b, mesh.bonds[b][0],
                      mesh.bonds[b][1], model.bonds[b][0], model.bonds[b][1]);
    const bool edge = mesh.bond_edge.size() == model.bonds.size() && mesh.bond_edge[b] >= 0;
    if (edge != (model.bond_edge[b] != 0))
      return Internal("bond {} ({}, {}): mesh edge {} in the rest mesh but {} in the model", b, model.bonds[b][0],
                      model.bonds[b][1], edge, model.bond_edge[b] != 0);
  }
  return std::shared_ptr<const RestMesh>(std::make_shared<RestMesh>(std::move(mesh)));
}

std::string FormatStreamSummary(const StreamSummary& sum, double mesh_ms, double write_ms) {
  const double steps = double(sum.frames - 1) * sum.substeps;
  const double frames = double(std::max<int64_t>(1, sum.frames));
  std::string out = fmt::format("particles {}, tets {}, bonds {} (mesh edges {})\n", sum.particles, sum.tets, sum.bonds,
                                sum.mesh_edges);
  out += fmt::format("frames {}, {} substeps of {:.3g} s; broken bonds {} (mesh edges {}); fragments {} ({} of 8+ "
                     "particles)\n",
                     sum.frames, sum.substeps, sum.dt, sum.broken_bonds, sum.broken_edges, sum.fragments,
                     sum.fragments_8);
  out += fmt::format("ms per frame: simulating {:.1f}, meshing {:.1f} (extract {:.1f}, write {:.1f}; overlapped); "
                     "wall {:.1f} s; {:.3g} bond updates/s\n",
                     sum.sim_ms / double(std::max<int64_t>(1, sum.frames - 1)), sum.sink_ms / frames, mesh_ms / frames,
                     write_ms / frames, sum.wall_ms / 1000,
                     steps > 0 ? double(sum.bond_updates) / (sum.sim_ms / 1000) : 0.0);
  return out;
}

ExtractorSink::ExtractorSink(ExtractOptions options, SurfaceFn on_surface)
    : options_(std::move(options)), on_surface_(std::move(on_surface)) {}

Status ExtractorSink::Begin(std::shared_ptr<const RestMesh> mesh, const Model&) {
  SHARDMESH_ASSIGN_OR_RETURN(ex_, Extractor::Create(std::move(mesh), options_));
  return absl::OkStatus();
}

Status ExtractorSink::Consume(const FrameMsg& f) {
  if (!ex_) return FailedPrecondition("extractor sink: Begin was not called");
  auto t0 = std::chrono::steady_clock::now();
  // every broken bond: the rotation fit uses the intact bonds, mesh edges or not
  Status st = ex_->Feed(f.positions.data(), f.positions.size(), f.broken_bonds);
  mesh_ms_ += MsSince(t0);
  if (!st.ok()) return Status(st.code(), fmt::format("frame {}: {}", f.frame, std::string(st.message())));
  if (!on_surface_) return absl::OkStatus();
  t0 = std::chrono::steady_clock::now();
  if (ex_->surface().frame == f.frame) {
    st = on_surface_(ex_->surface());
  } else {
    Surface s = ex_->surface();
    s.frame = f.frame;
    st = on_surface_(s);
  }
  output_ms_ += MsSince(t0);
  return st;
}

struct CacheSink::Impl {
  std::unique_ptr<CacheWriter> writer;
};
CacheSink::CacheSink(std::string path) : path_(std::move(path)) {}
CacheSink::~CacheSink() = default;

Status CacheSink::Begin(std::shared_ptr<const RestMesh>, const Model& model) {
  CacheRest rest;
  rest.X = model.X;
  rest.tets.assign(model.tets.begin(), model.tets.end());
  rest.bonds.assign(model.bonds.begin(), model.bonds.end());
  impl_ = std::make_unique<Impl>();
  SHARDMESH_ASSIGN_OR_RETURN(impl_->writer, CacheWriter::Create(path_, rest));
  return absl::OkStatus();
}

Status CacheSink::Consume(const FrameMsg& f) {
  if (!impl_ || !impl_->writer) return FailedPrecondition("cache sink '{}': Begin was not called", path_);
  return impl_->writer->AppendFrame(f.positions.data(), f.positions.size(), f.broken_bonds, f.time);
}

Status CacheSink::Finish() {
  if (!impl_ || !impl_->writer) return absl::OkStatus();
  Status st = impl_->writer->Close();
  impl_->writer.reset();
  return st;
}

Status ParticleFileSink::Consume(const FrameMsg& f) {
  static_assert(sizeof(float) == 4, "float32");
  std::string bytes(reinterpret_cast<const char*>(f.positions.data()), f.positions.size() * sizeof(float));
  return WriteFileAtomically(fmt::format("{}/particles_{:06d}.bin", folder_, f.frame), bytes);
}

Status TeeSink::Begin(std::shared_ptr<const RestMesh> mesh, const Model& model) {
  for (auto* s : sinks_) SHARDMESH_RETURN_IF_ERROR(s->Begin(mesh, model));
  return absl::OkStatus();
}
Status TeeSink::Consume(const FrameMsg& f) {
  for (auto* s : sinks_) SHARDMESH_RETURN_IF_ERROR(s->Consume(f));
  return absl::OkStatus();
}
Status TeeSink::Finish() {
  Status first = absl::OkStatus();
  for (auto* s : sinks_) {
    Status st = s->Finish();
    if (first.ok()) first = st;
  }
  return first;
}

StatusOr<StreamSummary> RunStream(Simulator& sim, std::shared_ptr<const RestMesh> mesh, FrameSink& sink, int64_t frames,
                                  const std::function<void(const StreamProgress&)>& progress) {
  if (frames < 1) return InvalidArgument("frames {}: must be >= 1", frames);
  const auto t_start = std::chrono::steady_clock::now();
  StreamSummary sum;
  const Model& model = sim.model();
  sum.particles = model.num_particles();
  sum.bonds = model.num_bonds();
  sum.tets = int64_t(model.tets.size());
  for (auto e : model.bond_edge) sum.mesh_edges += e;
  sum.substeps = sim.substeps();
  sum.dt = sim.dt();
  SHARDMESH_RETURN_IF_ERROR(sink.Begin(mesh, model));

  std::mutex mu;
  std::condition_variable cv;
  std::deque<FrameMsg> queue;
  bool done = false;
  Status sink_status = absl::OkStatus();
  double sink_ms = 0;
  std::thread worker([&] {
    for (;;) {
      FrameMsg msg;
      {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock, [&] { return !queue.empty() || done; });
        if (queue.empty()) return;
        msg = std::move(queue.front());
        queue.pop_front();
      }
      cv.notify_all();
      const auto t0 = std::chrono::steady_clock::now();
      Status st = sink.Consume(msg);
      const double ms = MsSince(t0);
      std::lock_guard<std::mutex> lock(mu);
      sink_ms += ms;
      if (!st.ok()) {
        sink_status = st;
        queue.clear();
        return;
      }
    }
  });
  auto push = [&](FrameMsg msg) {
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return queue.size() < 2 || !sink_status.ok(); });
    if (!sink_status.ok()) return false;
    queue.push_back(std::move(msg));
    cv.notify_all();
    return true;
  };
  auto make_msg = [&] {
    FrameMsg m;
    m.frame = sim.frame();
    m.time = sim.time();
    sim.PositionsFloat(&m.positions);
    m.broken_edges = sim.broken_edges_last_frame();
    m.broken_bonds = sim.broken_bonds_last_frame();
    return m;
  };

  Status sim_status = absl::OkStatus();
  bool ok = push(make_msg());
  for (int64_t k = 1; ok && k < frames; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    sim_status = sim.StepFrame();
    const double ms = MsSince(t0);
    sum.sim_ms += ms;
    if (!sim_status.ok()) break;
    ok = push(make_msg());
    if (progress) progress({sim.frame(), frames, sim.num_broken(), sim.num_broken_edges(), ms});
  }
  {
    std::lock_guard<std::mutex> lock(mu);
    done = true;
  }
  cv.notify_all();
  worker.join();
  SHARDMESH_RETURN_IF_ERROR(sim_status);
  SHARDMESH_RETURN_IF_ERROR(sink_status);
  SHARDMESH_RETURN_IF_ERROR(sink.Finish());

  sum.frames = sim.frame() + 1;
  sum.broken_bonds = sim.num_broken();
  sum.broken_edges = sim.num_broken_edges();
  std::vector<int32_t> label;
  sum.fragments = sim.Fragments(&label);
  std::vector<int64_t> size(size_t(sum.fragments), 0);
  for (auto l : label) size[size_t(l)]++;
  for (auto s : size) sum.fragments_8 += s >= 8;
  sum.bond_updates = sim.bond_updates();
  sum.sink_ms = sink_ms;
  sum.wall_ms = MsSince(t_start);
  return sum;
}

}  // namespace shardmesh::sim
