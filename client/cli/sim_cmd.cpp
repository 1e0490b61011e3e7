// shardmesh sim SCENE: run the built-in peridynamic simulator on a scene file and stream every
// frame to the mesher (through the service: a server in this process unless --server names
// one; or, with --direct, the extraction library), writing surfaces and optionally a cache.
#include "client/cli/Command.h"
#include "client/lib/Connection.h"
#include "client/lib/ServiceSink.h"
#include "core/io/SurfaceWriter.h"
#include "sim/Analysis.h"
#include "sim/Scene.h"
#include "sim/Stream.h"

#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <memory>

namespace shardmesh::cli {
namespace {

struct SimArgs {
  std::string scene, variant, out, format = "ply", cache, server, set, method = "particle", f3 = "six",
              backend = "auto";
  int64_t frames = 0;
  bool in_process = false, direct = false, no_mesh = false, quiet = false, velocity = false, obj_pieces = false;
};


void Run(const SimArgs& a) {
  const BackendChoice backend = OrDie(ParseBackend(a.backend));
  std::string overrides = a.set;
  if (a.frames > 0) {
    if (!overrides.empty()) throw CliError("--frames and --set together: put \"frames\" into --set", 2);
    overrides = fmt::format(R"({{"frames": {}}})", a.frames);
  }
  sim::Scene scene = OrDie(sim::LoadScene(a.scene, a.variant, overrides));
  std::fprintf(stderr, "scene %s%s%s: %s\n", scene.name.c_str(), a.variant.empty() ? "" : ":", a.variant.c_str(),
               scene.description.c_str());
  scene.sim.backend = backend;
  sim::Model model = OrDie(sim::BuildModel(scene));
  for (const auto& b : model.bodies) {
    std::fprintf(stderr, "  body %-10s %-9s %7d particles, spacing %.4g m", b.name.c_str(), sim::MotionName(b.motion),
                 b.count, b.spacing);
    if (b.motion == sim::Motion::Dynamic)
      std::fprintf(stderr, ", critical stretch %.4g", sim::CriticalStretch(model.materials[size_t(b.material)], b.horizon));
    std::fprintf(stderr, "\n");
  }
  MeshReport report;
  auto mesh = OrDie(sim::MakeRestMesh(model, &report));
  auto simulator = OrDie(sim::Simulator::Create(std::move(model), scene.sim));
  for (const auto& n : simulator->notes()) std::fprintf(stderr, "  %s\n", n.c_str());

  std::unique_ptr<FrameSequenceWriter> writer;
  FrameSequenceOptions wo;
  wo.velocity = a.velocity;
  wo.obj_pieces = a.obj_pieces;
  if (!a.out.empty())
    writer = OrDie(FrameSequenceWriter::Create(a.out, OrDie(ParseSurfaceFormat(a.format)), SurfaceSelect::Both, wo));
  ExtractOptions eo;
  eo.method = OrDie(ParseTransformMethod(a.method));
  eo.f3 = OrDie(ParseF3Set(a.f3));
  eo.backend = backend;
  double write_ms = 0;
  auto write = [&](const Surface& s) {
    const auto t0 = std::chrono::steady_clock::now();
    Status st = writer ? writer->Write(s) : absl::OkStatus();
    write_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return st;
  };
  // Meshing: through the service (an in-process server unless --server names one), or with
  // --direct straight into the library's Extractor.
  sim::ExtractorSink extractor(eo, write);
  client::Connection conn;
  std::unique_ptr<client::ServiceSink> service;
  std::vector<sim::FrameSink*> sinks;
  if (a.no_mesh) {
    if (writer) throw CliError("--no-mesh and --out together: there would be no surfaces to write", 2);
  } else if (a.direct) {
    sinks.push_back(&extractor);
  } else {
    client::Endpoint endpoint(a.server, false, "");
    endpoint.backend = backend;  // an in-process server's; a remote server has its own --backend
    conn = OrDie(client::Open(endpoint));
    service = std::make_unique<client::ServiceSink>(conn.client.get(), client::ToWireOptions(eo), write);
    sinks.push_back(service.get());
    std::fprintf(stderr, "  meshing through the %s\n", conn.where.c_str());
  }
  std::unique_ptr<sim::ParticleFileSink> particles;
  if (writer) {
    particles = std::make_unique<sim::ParticleFileSink>(a.out);
    sinks.push_back(particles.get());
  }
  std::unique_ptr<sim::CacheSink> cache;
  if (!a.cache.empty()) {
    cache = std::make_unique<sim::CacheSink>(a.cache);
    sinks.push_back(cache.get());
  }
  sim::TeeSink tee(sinks);
  auto progress = [&](const sim::StreamProgress& p) {
    if (a.quiet) return;
    std::fprintf(stderr, "\r  frame %lld/%lld  broken bonds %lld (mesh edges %lld)  %.0f ms   ", (long long)p.frame,
                 (long long)p.frames - 1, (long long)p.broken_bonds, (long long)p.broken_edges, p.sim_ms);
    std::fflush(stderr);
  };
  auto sum = OrDie(sim::RunStream(*simulator, mesh, tee, scene.frames, progress));
  if (writer) OrDie(writer->Finish());
  if (!a.quiet) std::fprintf(stderr, "\n");
  std::fputs(sim::FormatStreamSummary(sum, service ? service->mesh_ms() : extractor.mesh_ms(), write_ms).c_str(),
             stdout);
  std::fputs(sim::FormatFractureStats(sim::AnalyzeFracture(*simulator)).c_str(), stdout);
  if (writer) std::printf("surfaces: %s (%s)\n", a.out.c_str(), a.format.c_str());
  if (!a.cache.empty()) std::printf("cache: %s\n", a.cache.c_str());
}

void Setup(CLI::App& app) {
  auto args = std::make_shared<SimArgs>();
  auto* c = app.add_subcommand("sim", "Simulate a scene (peridynamic brittle fracture) and mesh every frame");
  c->add_option("scene", args->scene, "Scene file (scenes/*.json, format in docs/scenes.md)")->required();
  c->add_option("--variant", args->variant, "Scene variant, e.g. large (the GPU-machine size)");
  auto* srv = c->add_option("--server", args->server, "HOST:PORT of a shardmesh server (default: one in this process)");
  c->add_flag("--in-process", args->in_process, "Mesh through a server inside this process (the default)")->excludes(srv);
  c->add_flag("--direct", args->direct, "Skip the service: call the extraction library directly")->excludes(srv);
  c->add_option("--out", args->out, "Folder for one surface file per frame");
  c->add_option("--format", args->format, "ply | obj | glb | vtp")->check(CLI::IsMember({"ply", "obj", "glb", "vtp"}));
  c->add_option("--frames", args->frames, "Override the scene's frame count")->check(CLI::PositiveNumber);
  c->add_flag("--velocity", args->velocity,
              "Write each vertex's velocity (length units per frame; PLY vx vy vz, glTF _VELOCITY, VTP velocity)");
  c->add_flag("--obj-pieces", args->obj_pieces, "OBJ: a group per piece (boundary and interior as materials)");
  c->add_option("--set", args->set, "JSON merge patch applied to the scene, e.g. '{\"fps\": 120}'");
  c->add_option("--cache", args->cache, "Also write an HDF5 cache of the run (docs/cache-format.md)");
  c->add_option("--method", args->method, "Transform: particle | component | translation")->capture_default_str();
  c->add_option("--f3", args->f3, "F3 face topology set: six | three (paper Sect. 5, Fig. 7)")->capture_default_str();
  c->add_flag("--no-mesh", args->no_mesh, "Simulate only (no meshing; with --cache, a cache to replay later)")
      ->excludes(srv);
  c->add_option("--backend", args->backend,
                "Backend of the simulator and of the meshing (--direct or the in-process server): auto | cpu | cuda "
                "(auto: the GPU when present)")
      ->capture_default_str();
  c->add_flag("-q,--quiet", args->quiet, "No progress line");
  c->callback([args] { Run(*args); });
}

}  // namespace
SHARDMESH_CLI_COMMAND(Setup);
}  // namespace shardmesh::cli
