// shardmesh record INPUT... -o OUT.h5 [--break-stretch S] [--max-edge L] [--bake] [--deflate N]
// Writes a cache (docs/cache-format.md) from another source (core/io/FrameSource.h): a LAMMPS
// text dump, a folder of particles_<frame>.bin files, or another cache (re-written).
//
// Without --bake the cache keeps what the source has: positions-only sources get no tets
// and no breaks, and the `break_stretch` / `max_edge` attributes tell the replay to build
// the Delaunay rest mesh and infer the breaks (what replaying the source directly does).
// With --bake the rest mesh is built now (BuildRestMesh, core/io/Cache.h) and stored as
// /rest/tets, and the breaks are inferred now (InferBreaks, core/extract/BreakInference.h)
// and stored as per-frame deltas, so the cache is self-contained (break_stretch = 0).
#include "client/cli/Command.h"
#include "core/extract/BreakInference.h"
#include "core/io/FrameSource.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

namespace shardmesh::cli {
namespace {

struct RecordArgs {
  std::vector<std::string> inputs;
  std::string out;
  double break_stretch = -1, max_edge = 0;
  bool bake = false;
  int deflate = 1;
};

void Run(const RecordArgs& a) {
  auto src = OrDie(OpenFrameSource(a.inputs));
  for (const std::string& w : src->warnings()) std::fprintf(stderr, "shardmesh: warning: %s\n", w.c_str());
  CacheRest rest = OrDie(ResolveRest(*src, a.break_stretch, a.max_edge, a.inputs[0]));
  std::shared_ptr<const RestMesh> mesh;
  std::vector<uint8_t> broken_bits;
  if (a.bake) {
    MeshReport report;
    double used = 0;
    mesh = std::make_shared<const RestMesh>(OrDie(BuildRestMesh(rest, &report, &used)));
    rest.tets = mesh->tets;  // bonds stay as given (empty = the mesh edges, the same ids)
    if (used > 0) rest.max_edge = used;
    broken_bits.assign(size_t(mesh->num_bonds()), 0);
    std::printf("rest mesh: %d particles, %d tets, %d bonds%s\n", mesh->num_particles(), mesh->num_tets(),
                mesh->num_bonds(), used > 0 ? fmt::format(" (Delaunay carved at max edge {:g})", used).c_str() : "");
    for (const auto& n : report.notes) std::printf("rest mesh: %s\n", n.c_str());
  }
  const double stretch = rest.break_stretch;
  if (a.bake) rest.break_stretch = 0;  // the breaks are listed now
  CacheWriteOptions wo;
  wo.deflate = a.deflate;
  auto w = OrDie(CacheWriter::Create(a.out, rest, wo));
  std::vector<float> x;
  std::vector<int32_t> broken, newly;
  BreakInferenceScratch scratch;
  int64_t total_broken = 0;
  for (int64_t f = 0; f < src->num_frames(); ++f) {
    double t = 0;
    OrDie(src->ReadFrame(f, &x, &broken, &t));
    if (a.bake) {
      newly.clear();
      for (int32_t b : broken) {
        if (b < 0 || b >= mesh->num_bonds())
          throw CliError(fmt::format("frame {}: broken bond {} out of range [0, {})", f, b, mesh->num_bonds()));
        if (!broken_bits[size_t(b)]) newly.push_back(b);
        broken_bits[size_t(b)] = 1;
      }
      if (stretch > 0) OrDie(InferBreaks(*mesh, x.data(), x.size(), stretch, broken_bits, &newly, &scratch));
      std::sort(newly.begin(), newly.end());
      broken.swap(newly);
    }
    total_broken += int64_t(broken.size());
    OrDie(w->AppendFrame(x.data(), x.size(), broken, t));
  }
  OrDie(w->Close());
  std::printf("recorded %lld frames of %lld particles from %s (%s) into %s; %s\n", (long long)src->num_frames(),
              (long long)rest.X.size(), a.inputs[0].c_str(), src->kind(), a.out.c_str(),
              a.bake ? fmt::format("rest mesh and {} breaks stored", total_broken).c_str()
              : stretch > 0 ? fmt::format("breaks to be inferred at stretch {:g}", stretch).c_str()
                            : fmt::format("{} breaks listed", total_broken).c_str());
}

void Setup(CLI::App& app) {
  auto a = std::make_shared<RecordArgs>();
  CLI::App* cmd = app.add_subcommand("record", "Write a cache (docs/cache-format.md) from a LAMMPS dump or particle files");
  cmd->add_option("input", a->inputs,
                  "LAMMPS dump file(s), glob or folder; a folder of particles_<frame>.bin files; or a cache")
      ->required();
  cmd->add_option("-o,--out", a->out, "Cache file to write (HDF5)")->required();
  AddRestOptions(cmd, &a->break_stretch, &a->max_edge);
  cmd->add_flag("--bake", a->bake, "Build the rest mesh and infer the breaks now; store both in the cache");
  cmd->add_option("--deflate", a->deflate, "zlib level 0..9 for the frame positions")->capture_default_str()->check(CLI::Range(0, 9));
  cmd->callback([a] { Run(*a); });
}
SHARDMESH_CLI_COMMAND(Setup);

}  // namespace
}  // namespace shardmesh::cli
