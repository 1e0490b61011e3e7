// `shardmesh demo`: the README's first command. Runs the built-in rigid-fragment scene (a
// block cut into Voronoi fragments flying apart) through the extraction, in process, on the
// backend the machine has, writes every frame and prints a per-frame summary.
#include "client/cli/Command.h"
#include "core/extract/Backend.h"
#include "core/extract/Extractor.h"
#include "core/io/SurfaceWriter.h"
#include "core/metrics/Closure.h"
#include "core/scenes/Synthetic.h"

#include <fmt/format.h>

#include <chrono>

namespace shardmesh::cli {
namespace {

struct DemoArgs {
  std::string out = "out/demo";
  std::string format = "glb";
  std::string method = "particle";
  std::string f3 = "six";
  std::string backend = "auto";
  int cells = 16;
  int fragments = 12;
  int frames = 24;
};


void Run(const DemoArgs& a) {
  using Clock = std::chrono::steady_clock;
  ExtractOptions opt;
  opt.method = OrDie(ParseTransformMethod(a.method));
  opt.f3 = OrDie(ParseF3Set(a.f3));
  opt.backend = OrDie(ParseBackend(a.backend));
  std::string reason;
  OrDie(ChooseDevice(opt.backend, &reason).status());
  fmt::print("shardmesh demo: {}\n", reason);

  auto scene = OrDie(FragmentedBlock(a.cells, a.fragments, a.frames, 7));
  const RestMesh& m = *scene.mesh;
  fmt::print("scene: {} ({} cells a side, {} fragments): {} particles, {} tets, {} edges, {} bonds\n", scene.name,
             a.cells, a.fragments, m.num_particles(), m.num_tets(), m.num_edges(), m.num_bonds());
  auto ex = OrDie(Extractor::Create(scene.mesh, opt));
  auto writer = OrDie(FrameSequenceWriter::Create(a.out, OrDie(ParseSurfaceFormat(a.format))));
  fmt::print("method {}, F3 set {}, writing {} frames to {}/\n\n", a.method, a.f3, a.frames, a.out);
  fmt::print("{:>5} {:>7} {:>9} {:>9} {:>9} {:>9} {:>6} {:>8} {:>7}\n", "frame", "breaks", "rederived",
             "vertices", "boundary", "interior", "topo", "ms", "closed");
  std::vector<float> x;
  std::vector<int32_t> broken;
  double total_ms = 0;
  for (int k = 0; k < scene.num_frames; ++k) {
    scene.frame(k, x, broken);
    const auto t0 = Clock::now();
    OrDie(ex->Feed(x.data(), x.size(), broken));
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    total_ms += ms;
    const Surface& s = ex->surface();
    int64_t interior = 0;
    for (uint8_t f : s.interior) interior += f;
    const bool closed = CheckClosure(s.indices).closed();
    OrDie(writer->Write(s));
    fmt::print("{:>5} {:>7} {:>9} {:>9} {:>9} {:>9} {:>6} {:>8.2f} {:>7}\n", k, broken.size(),
               ex->last_stats().tets_rederived, s.num_vertices(), int64_t(s.num_triangles()) - interior, interior,
               s.topology_version, ms, closed ? "yes" : "NO");
    if (!closed) throw CliError(fmt::format("frame {}: the surface is not closed", k));
  }
  OrDie(writer->Finish());
  fmt::print("\n{} frames, {:.2f} ms per frame on the {} backend; frames in {}/\n", scene.num_frames,
             total_ms / scene.num_frames, DeviceName(ex->device()), a.out);
}

void Setup(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "Run the built-in rigid-fragment scene end to end and write its frames");
  auto a = std::make_shared<DemoArgs>();
  cmd->add_option("--out", a->out, "Output folder")->capture_default_str();
  cmd->add_option("--format", a->format, "ply|obj|glb|vtp")->capture_default_str();
  cmd->add_option("--method", a->method, "particle|component|translation")->capture_default_str();
  cmd->add_option("--f3", a->f3, "six|three")->capture_default_str();
  cmd->add_option("--backend", a->backend, "auto|cpu|cuda")->capture_default_str();
  cmd->add_option("--cells", a->cells, "Lattice cells a side")->capture_default_str();
  cmd->add_option("--fragments", a->fragments, "Voronoi fragments")->capture_default_str();
  cmd->add_option("--frames", a->frames, "Frames")->capture_default_str();
  cmd->callback([a] { Run(*a); });
}
SHARDMESH_CLI_COMMAND(Setup);

}  // namespace
}  // namespace shardmesh::cli
