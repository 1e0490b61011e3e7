// `shardmesh eval`: speed against accuracy over a run (issue 7). Feeds the same frames to
// several methods (shardmesh's transforms, the OpenVDB skinning peer at chosen voxel sizes,
// the ground truth where the scene has one) and prints the metrics of core/metrics/Evaluate.h
// per frame and in total; --csv writes every row.
//
//   shardmesh eval --scene fragments
//   shardmesh eval --scene hinge --methods particle,component --csv hinge.csv
//   shardmesh eval --cache run.h5 --methods particle,component,translation
//   shardmesh eval --cache 'dump.*.lammpstrj' --break-stretch 0.05 --methods particle
#include "client/cli/Command.h"
#include "core/metrics/Evaluate.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

namespace shardmesh::cli {
namespace {

struct EvalArgs {
  std::string scene = "fragments";
  std::vector<std::string> cache;
  double break_stretch = -1, max_edge = 0;
  std::string methods = "particle,component,translation,vdb:0.5:1.0,vdb:0.333:0.8,vdb:0.25:0.6";
  std::string csv;
  int cells = 12, fragments = 8, frames = 12;
  double angle = 1.5;
  double noise = 0;
  bool no_self_intersections = false, no_distances = false, quiet = false;
};


std::string F(double v, const char* spec = "{:.3g}") { return std::isnan(v) ? "-" : fmt::format(fmt::runtime(spec), v); }
std::string I(int64_t v) { return v < 0 ? "-" : std::to_string(v); }

void PrintHeader() {
  fmt::print("{:<14} {:>5} {:>9} {:>7} {:>8} {:>8} {:>7} {:>6} {:>9} {:>6} {:>7} {:>9} {:>9} {:>7}\n", "method", "frame",
             "ms", "tris", "rms[h]", "max[h]", "closed", "selfX", "vol", "pop", "flip", "to-gt[h]", "gt-to[h]",
             "cracks");
}
void PrintRow(const FrameRow& r) {
  const std::string vol = std::isnan(r.volume_ratio_min) ? "-" : fmt::format("{:.3f}", r.volume_ratio_min);
  const std::string cracks = r.cracks < 0 ? "-" : fmt::format("{}/{}", r.cracks_open, r.cracks);
  fmt::print("{:<14} {:>5} {:>9.3f} {:>7} {:>8} {:>8} {:>7} {:>6} {:>9} {:>6} {:>7} {:>9} {:>9} {:>7}\n", r.method,
             r.frame < 0 ? std::string("all") : std::to_string(r.frame), r.ms, r.triangles, F(r.vertex_rms),
             F(r.vertex_max), F(r.closure, "{:.4f}"), I(r.self_intersections), vol, F(r.jump_ratio), I(r.flipped_normals),
             F(r.to_truth_mean), F(r.from_truth_mean), cracks);
}

void Run(const EvalArgs& a) {
  SyntheticScene scene;
  if (!a.cache.empty()) {
    scene = OrDie(SceneFromFrames(a.cache, a.break_stretch, a.max_edge));
  } else if (a.scene == "fragments") {
    scene = OrDie(FragmentedBlock(a.cells, a.fragments, a.frames, 7));
  } else if (a.scene == "hinge") {
    scene = OrDie(HingedScene(a.cells, a.frames, a.angle));
  } else {
    throw CliError("--scene must be fragments or hinge (or give --cache)");
  }
  std::vector<EvalMethod> methods;
  std::stringstream ss(a.methods);
  for (std::string m; std::getline(ss, m, ',');)
    if (!m.empty()) methods.push_back(OrDie(ParseEvalMethod(m)));
  if (methods.empty()) throw CliError("--methods is empty");
  EvalOptions o;
  o.self_intersections = !a.no_self_intersections;
  o.distances = !a.no_distances;
  o.noise_h = a.noise;
  const RestMesh& m = *scene.mesh;
  fmt::print("shardmesh eval: {}: {} particles, {} tets, {} frames; h (mean rest edge) = {:.4g}\n", scene.name,
             m.num_particles(), m.num_tets(), scene.num_frames, m.MeanEdgeLength());
  fmt::print("columns: ms per frame; vertex error rms/max and surface distances in h; closed = share of edges "
             "matched; selfX = self-intersecting pairs; vol = smallest piece volume / rest volume; pop = largest "
             "vertex jump / largest particle jump; flip = flipped normals; cracks = open / ground-truth cracks\n");
  const bool truth = std::any_of(scene.piece.begin(), scene.piece.end(), [](int32_t p) { return p >= 0; });
  if (!truth)
    fmt::print("no ground truth: to-gt / gt-to are distances to the per-particle surface, cracks = crack sites (broken "
               "edges opened by >= {} h) whose midpoint lies outside the surface's solid\n",
               o.crack_width_h);
  fmt::print("\n");
  if (!a.quiet) PrintHeader();
  std::ofstream csv;
  if (!a.csv.empty()) {
    csv.open(a.csv);
    if (!csv) throw CliError("cannot write " + a.csv);
    csv << CsvHeader() << "\n";
  }
  auto rows = OrDie(Evaluate(scene, methods, o, [&](const FrameRow& r) {
    if (!a.quiet) PrintRow(r);
    if (csv.is_open()) csv << CsvLine(r) << "\n";
  }));
  fmt::print("\ntotals (ms: mean per frame; errors: worst frame; selfX, flip, cracks: summed over frames)\n");
  PrintHeader();
  for (const FrameRow& t : Totals(rows)) {
    PrintRow(t);
    if (csv.is_open()) csv << CsvLine(t) << "\n";
  }
}

void Setup(CLI::App& app) {
  auto* cmd = app.add_subcommand("eval", "Speed against accuracy: methods side by side on the same frames");
  auto a = std::make_shared<EvalArgs>();
  cmd->add_option("--scene", a->scene, "Built-in ground-truth scene: fragments|hinge")->capture_default_str();
  cmd->add_option("--cache,--input", a->cache,
                  "Evaluate a recorded run instead (no ground truth): a cache, LAMMPS dump file(s), glob or "
                  "folder, or a folder of particles_<frame>.bin");
  AddRestOptions(cmd, &a->break_stretch, &a->max_edge);
  cmd->add_option("--methods", a->methods,
                  "Comma list: particle|component|translation|truth|vdb:VOXEL:RADIUS (in h), '+three' for F3 set 2")
      ->capture_default_str();
  cmd->add_option("--csv", a->csv, "Write every row (and the totals, frame -1) as CSV");
  cmd->add_option("--cells", a->cells, "Scene size: lattice cells a side")->capture_default_str();
  cmd->add_option("--fragments", a->fragments, "fragments: Voronoi fragments")->capture_default_str();
  cmd->add_option("--frames", a->frames, "Frames")->capture_default_str();
  cmd->add_option("--angle", a->angle, "hinge: final swing, radians")->capture_default_str();
  cmd->add_option("--noise", a->noise, "Gaussian position noise, in h")->capture_default_str();
  cmd->add_flag("--no-self-intersections", a->no_self_intersections, "Skip the costliest metric");
  cmd->add_flag("--no-distances", a->no_distances, "Skip surface distances");
  cmd->add_flag("--quiet", a->quiet, "Totals only");
  cmd->callback([a] { Run(*a); });
}
SHARDMESH_CLI_COMMAND(Setup);

}  // namespace
}  // namespace shardmesh::cli
