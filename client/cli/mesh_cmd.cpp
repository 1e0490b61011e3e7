// shardmesh CLI: `shardmesh mesh build` (a rest-mesh file from a surface, a tet mesh or
// particles) and `shardmesh mesh info` (what a rest-mesh file holds, and its quality).
#include "client/cli/Command.h"
#include "core/io/RestMeshFile.h"
#include "core/mesh/Build.h"
#include "core/mesh/Quality.h"
#include "core/mesh/Readers.h"

#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>

namespace shardmesh::cli {
namespace {

std::atomic<bool> g_interrupted{false};
extern "C" void OnSigint(int) { g_interrupted = true; }


// Ctrl-C stops a long build cleanly; progress goes to the log, at most every 10 %.
BuildControl MakeControl() {
  std::signal(SIGINT, OnSigint);
  BuildControl c;
  c.should_stop = [] { return g_interrupted.load(); };
  auto last = std::make_shared<std::pair<std::string, int>>("", -1);
  c.progress = [last](const std::string& stage, double f) {
    const int tenth = int(f * 10);
    if (stage == last->first && tenth == last->second) return;
    *last = {stage, tenth};
    spdlog::info("{}: {:3d}%", stage, int(f * 100));
  };
  return c;
}

std::vector<Edge> ReadBondFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw CliError(path + ": cannot open");
  std::vector<Edge> bonds;
  std::string line;
  int no = 0;
  while (std::getline(in, line)) {
    ++no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    long long a, b;
    if (!(ss >> a >> b)) throw CliError(fmt::format("{}:{}: expected two particle ids", path, no));
    bonds.push_back({int32_t(a), int32_t(b)});
  }
  return bonds;
}

struct BuildOpts {
  std::string input, output, carve, surface, bonds;
  double spacing = 0, max_edge = 0, jitter = 0.2;
  uint64_t seed = 1;
};

void Build(const BuildOpts& o) {
  const auto t0 = std::chrono::steady_clock::now();
  const BuildControl control = MakeControl();
  MeshReport rep;
  RestMesh mesh;
  RestMeshFileInfo info;
  info.spacing = o.spacing;
  if (IsSurfacePath(o.input)) {
    if (!(o.spacing > 0)) throw CliError("--spacing H is required to fill a surface");
    if (!o.carve.empty() && o.carve != "surface")
      throw CliError("--carve " + o.carve + ": a surface input is always carved to the surface");
    ClosedSurface s = OrDie(ReadClosedSurface(o.input));
    spdlog::info("{}: {} vertices, {} triangles, volume {:.6g}", o.input, s.V.size(), s.F.size(), SurfaceVolume(s));
    LatticeOptions lo;
    lo.spacing = o.spacing;
    lo.seed = o.seed;
    lo.jitter = o.jitter;
    lo.max_edge = o.max_edge;
    mesh = OrDie(BuildFromSurface(s, lo, &rep, control));
    info.source = fmt::format("{} filled: spacing {}, seed {}, jitter {}", o.input, o.spacing, o.seed, o.jitter);
  } else if (IsTetMeshPath(o.input)) {
    if (!o.carve.empty()) throw CliError("--carve applies to surfaces and point files, not to a tet mesh");
    TetMeshData d = OrDie(ReadTetMesh(o.input));
    std::vector<Edge> bonds = o.bonds.empty() ? std::vector<Edge>{} : ReadBondFile(o.bonds);
    auto m = FinalizeRestMesh(std::move(d.X), std::move(d.tets), std::move(bonds), &rep);
    if (!m.ok()) throw CliError(o.input + ": " + std::string(m.status().message()));
    mesh = std::move(m).value();
    info.source = o.input;
  } else if (IsPointsPath(o.input)) {
    CarveOptions c;
    ClosedSurface s;
    const std::string rule = o.carve.empty() ? "length" : o.carve;
    if (rule == "none") {
      c.rule = CarveRule::None;
    } else if (rule == "length") {
      c.rule = CarveRule::Length;
      c.max_edge = o.max_edge > 0 ? o.max_edge : 2 * o.spacing;
      if (!(c.max_edge > 0)) throw CliError("--carve length needs --max-edge L (or --spacing H for L = 2H)");
    } else if (rule == "surface") {
      if (o.surface.empty()) throw CliError("--carve surface needs --surface FILE (.off/.obj/.ply)");
      s = OrDie(ReadClosedSurface(o.surface));
      c.rule = CarveRule::Surface;
      c.surface = &s;
      c.max_edge = o.max_edge;
    } else if (rule == "bonds") {
      if (o.bonds.empty()) throw CliError("--carve bonds needs --bonds FILE (lines 'i j')");
      c.rule = CarveRule::Bonds;
      c.bonds = ReadBondFile(o.bonds);
    } else {
      throw CliError("--carve " + rule + ": expected surface, bonds, length or none");
    }
    std::vector<Vec3d> X = OrDie(ReadPoints(o.input));
    spdlog::info("{}: {} particles", o.input, X.size());
    mesh = OrDie(BuildFromParticles(std::move(X), c, &rep, control));
    info.source = fmt::format("{} Delaunay, carve {}", o.input, rule);
  } else {
    throw CliError(o.input + ": unknown input type (surface .off/.obj/.ply, tet mesh .node/.ele/.msh/.mesh, "
                             "points .xyz/.pts/.txt/.csv)");
  }
  for (const auto& n : rep.notes) spdlog::info("{}", n);
  OrDie(WriteRestMesh(o.output, mesh, info));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("%s: %d particles, %d tets, %d bonds (%.2f s)\n", o.output.c_str(), mesh.num_particles(),
              mesh.num_tets(), mesh.num_bonds(), secs);
}

void Info(const std::string& path, double sliver_deg) {
  MeshReport rep;
  RestMeshFileInfo info;
  RestMesh m = OrDie(ReadRestMesh(path, &rep, &info));
  const MeshQuality q = ComputeQuality(m, sliver_deg);
  std::printf("file             %s (format %s v%lld)\n", path.c_str(), kRestMeshFormat, (long long)info.version);
  if (!info.source.empty()) std::printf("source           %s\n", info.source.c_str());
  if (info.spacing > 0) std::printf("spacing          %.6g\n", info.spacing);
  std::printf("particles        %lld (%lld in no tet)\n", (long long)q.particles, (long long)q.unreferenced_particles);
  std::printf("tets             %lld (%lld stored inverted)\n", (long long)q.tets, (long long)rep.inverted_fixed);
  std::printf("edges            %lld\n", (long long)q.edges);
  std::printf("bonds            %lld%s\n", (long long)q.bonds, q.bonds == q.edges ? " (the mesh edges)" : "");
  std::printf("faces            %lld (%lld on the boundary)\n", (long long)q.faces, (long long)q.boundary_faces);
  std::printf("volume           %.6g\n", q.volume);
  std::printf("tet volume       %.4g .. %.4g\n", q.min_tet_volume, q.max_tet_volume);
  std::printf("dihedral angle   %.3f .. %.3f deg\n", q.min_dihedral_deg, q.max_dihedral_deg);
  std::printf("slivers          %lld (min dihedral < %g deg)\n", (long long)q.slivers, q.sliver_degrees);
  std::printf("edge length      mean %.4g, %.4g .. %.4g\n", q.mean_edge, q.min_edge, q.max_edge);
  std::printf("bounding box     (%.6g, %.6g, %.6g) .. (%.6g, %.6g, %.6g)\n", q.lo.x, q.lo.y, q.lo.z, q.hi.x, q.hi.y,
              q.hi.z);
}

void Setup(CLI::App& app) {
  auto* mesh = app.add_subcommand("mesh", "Build or inspect rest-mesh files (HDF5)");
  mesh->require_subcommand(1);

  auto o = std::make_shared<BuildOpts>();
  auto* build = mesh->add_subcommand("build", "Build a rest mesh from a surface, a tet mesh or a point file");
  build->add_option("input", o->input, "Surface (.off/.obj/.ply) to fill, tet mesh (.node/.ele/.msh/.mesh) or points (.xyz/.pts/.txt/.csv)")
      ->required();
  build->add_option("-o,--output", o->output, "Rest-mesh file to write (.h5)")->required();
  build->add_option("--spacing", o->spacing, "Particle spacing h (lattice fill of a surface)");
  build->add_option("--seed", o->seed, "Jitter seed of the lattice (same seed, same particles)");
  build->add_option("--jitter", o->jitter, "Lattice jitter as a fraction of h, in [0, 0.5)");
  build->add_option("--carve", o->carve, "Carving of Delaunay tets: surface, bonds, length or none")
      ->check(CLI::IsMember({"surface", "bonds", "length", "none"}));
  build->add_option("--max-edge", o->max_edge, "Edge-length bound L (carve length; extra bound with surface)");
  build->add_option("--surface", o->surface, "Closed surface for --carve surface on a point file");
  build->add_option("--bonds", o->bonds, "Bond list, lines 'i j' (carve bonds, or the bonds of a tet mesh)");
  build->callback([o] { Build(*o); });

  auto path = std::make_shared<std::string>();
  auto sliver = std::make_shared<double>(5.0);
  auto* info = mesh->add_subcommand("info", "Print what a rest-mesh file holds and its quality");
  info->add_option("file", *path, "Rest-mesh file (.h5)")->required();
  info->add_option("--sliver-degrees", *sliver, "Min dihedral angle below which a tet counts as a sliver");
  info->callback([path, sliver] { Info(*path, *sliver); });
}

SHARDMESH_CLI_COMMAND(Setup);

}  // namespace
}  // namespace shardmesh::cli
