// Bond updates per second of the peridynamic simulator (sim/Simulator.h) on each backend: an
// elastic cube that never breaks (critical stretch 1) in free flight, so every bond is intact
// and evaluated every step. One bond update = one intact bond's stretch and force, applied to
// both ends (Simulator::bond_updates()). A benchmark iteration is one StepFrame of `substeps`
// steps, so the CUDA numbers include the per-frame download of positions and break list.
//
//   sim_bench [--benchmark_filter=...]        CPU always; CUDA where a GPU is present
//   SHARDMESH_SIM_BENCH_CPU_MAX=N             largest cube edge (particles) run on the CPU
//
// Memory traffic, printed as two models (not hardware counters):
//   logical_GBps     what the force kernel asks for per bond update if nothing were cached:
//                    per slot (both ends) neighbour id 4 B + bond id 4 B + rest length 8 B +
//                    broken flag 1 B + neighbour position 24 B = 41 B, so 82 B per update;
//   compulsory_GBps  what a step must move at least, each array once: the slot arrays
//                    (16 B per slot, 32 B per bond), the broken flags (1 B per bond), and per
//                    particle the state the step kernels read and write (positions,
//                    velocities, forces, grid: kParticleBytes).
// On CUDA one more frame is timed step by step with CUDA events (step_ms, grid_ms, force_ms
// per step) and the force kernel's own rate and compulsory GB/s are printed.
//   SHARDMESH_SIM_BENCH_SKIN=S                contact candidate-list skin, spacings (default:
//                                             SimParams', 0.5)
#include "sim/Bodies.h"
#include "sim/Simulator.h"

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>

namespace shardmesh::sim {
namespace {

constexpr double kLogicalBytesPerUpdate = 2 * (4 + 4 + 8 + 1 + 24);
// Kick/drift (x, v, f read; x, v written), forces (x, v read, f written), closing kick (v, f
// read, v written): 11 x 24 B; grid keys, buckets, sort, items, starts: about 48 B.
constexpr double kParticleBytes = 11 * 24 + 48;

constexpr double kSpacing = 0.01;
constexpr double kHorizon = 3.015;

// The last cube filled, kept for the next benchmark of the same size (filling the largest
// takes longer than benchmarking it).
const LatticeBody* CubeLattice(int n) {
  static int cached = -1;
  static std::unique_ptr<LatticeBody> lattice;
  if (cached == n) return lattice.get();
  lattice.reset();
  cached = -1;
  Shape s;
  s.kind = Shape::Kind::Box;
  s.size = {kSpacing * (n - 1), kSpacing * (n - 1), kSpacing * (n - 1)};
  LatticeOptions o;
  o.spacing = kSpacing;
  o.horizon = kHorizon;
  o.jitter = 0.02;
  o.max_particles = int64_t(n + 1) * (n + 1) * (n + 1);
  auto lb = FillLattice(s, o);
  if (!lb.ok()) {
    std::fprintf(stderr, "cube %d: %s\n", n, std::string(lb.status().message()).c_str());
    return nullptr;
  }
  lattice = std::make_unique<LatticeBody>(std::move(lb).value());
  cached = n;
  return lattice.get();
}

std::unique_ptr<Simulator> MakeCube(int n, BackendChoice backend, int substeps) {
  const LatticeBody* lb = CubeLattice(n);
  if (!lb) return nullptr;
  const double h = kSpacing;
  Model m;
  Material mat;
  mat.name = "cube";
  mat.bulk_modulus = 1e7;
  mat.critical_stretch = 1;
  m.materials = {mat};
  BodyInfo b;
  b.name = "cube";
  b.count = int32_t(lb->X.size());
  b.spacing = h;
  b.horizon = kHorizon * h;
  m.bodies = {b};
  m.X = lb->X;
  m.v0.assign(m.X.size(), {1, 0, 0});
  m.body.assign(m.X.size(), 0);
  m.tets = lb->tets;
  m.bonds = lb->bonds;
  m.bond_edge = lb->bond_edge;
  SimParams p;
  p.gravity = {0, 0, 0};
  p.substeps = substeps;
  p.fps = 1e6 / substeps;  // dt = 1 us, far below the stable step
  p.backend = backend;
  if (const char* e = std::getenv("SHARDMESH_SIM_BENCH_SKIN")) p.contact_skin = std::atof(e);
  auto sim = Simulator::Create(std::move(m), p);
  if (!sim.ok()) {
    std::fprintf(stderr, "cube %d: %s\n", n, std::string(sim.status().message()).c_str());
    return nullptr;
  }
  return std::move(sim).value();
}

void BM_SimFrame(benchmark::State& state, int n, BackendChoice backend, int substeps) {
  auto sim = MakeCube(n, backend, substeps);
  if (!sim) {
    state.SkipWithError("could not build the cube (see stderr)");
    return;
  }
  if (!sim->StepFrame().ok()) {  // warm-up (first launches, allocations)
    state.SkipWithError("warm-up frame failed");
    return;
  }
  const int64_t before = sim->bond_updates(), builds_before = sim->contact_list_builds();
  int64_t steps = 0;
  for (auto _ : state) {
    if (!sim->StepFrame().ok()) {
      state.SkipWithError("StepFrame failed");
      return;
    }
    steps += substeps;
  }
  const double updates = double(sim->bond_updates() - before);
  const double N = double(sim->model().num_particles()), B = double(sim->model().num_bonds());
  state.counters["particles"] = N;
  state.counters["bonds"] = B;
  state.counters["bond_updates_per_s"] = benchmark::Counter(updates, benchmark::Counter::kIsRate);
  state.counters["logical_GBps"] = benchmark::Counter(updates * kLogicalBytesPerUpdate / 1e9, benchmark::Counter::kIsRate);
  state.counters["compulsory_GBps"] =
      benchmark::Counter(double(steps) * (33 * B + kParticleBytes * N) / 1e9, benchmark::Counter::kIsRate);
  state.counters["device_MiB"] = double(sim->device_bytes()) / (1 << 20);
  // Contact candidate list builds per step (the cube flies at 1 m/s: it moves half the default
  // skin, 2.5 mm, in 2500 steps) and the lists' slots per particle.
  if (steps > 0) state.counters["list_builds_per_step"] = double(sim->contact_list_builds() - builds_before) / double(steps);
  state.counters["list_capacity"] = sim->contact_list_capacity();
  if (backend == BackendChoice::Cuda && steps > 0) {
    // One more frame with every step timed by CUDA events: where the step's time goes, and
    // the force kernel alone (it reads the slot arrays once: 33 B per bond, plus positions,
    // velocities and forces, 3 x 24 B per particle).
    sim->ProfileDevice(true);
    if (!sim->StepFrame().ok()) {
      state.SkipWithError("profiled frame failed");
      return;
    }
    const DeviceStepTimes t = sim->device_step_times();
    sim->ProfileDevice(false);
    const double per_step = updates / double(steps);
    state.counters["step_ms"] = t.step_ms;
    state.counters["grid_ms"] = t.begin_grid_ms;
    state.counters["force_ms"] = t.force_ms;
    state.counters["force_kernel_bond_updates_per_s"] = per_step / (t.force_ms * 1e-3);
    state.counters["force_kernel_compulsory_GBps"] = (33 * B + 72 * N) / (t.force_ms * 1e-3) / 1e9;
  }
}

}  // namespace
}  // namespace shardmesh::sim

int main(int argc, char** argv) {
  using namespace shardmesh;
  using namespace shardmesh::sim;
  benchmark::Initialize(&argc, argv);
  // Cube edges (particles): 26^3 ~ 0.9 M bonds, 52^3 ~ 8 M, 102^3 ~ 63 M.
  int cpu_max = 52;
  if (const char* e = std::getenv("SHARDMESH_SIM_BENCH_CPU_MAX")) cpu_max = std::atoi(e);
  for (int n : {26, 32, 52, 102}) {
    if (n > cpu_max) continue;
    benchmark::RegisterBenchmark(("BM_SimFrame/cpu/cube" + std::to_string(n)).c_str(),
                                 [n](benchmark::State& s) { BM_SimFrame(s, n, BackendChoice::Cpu, 5); })
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
  std::string why;
  auto d = ChooseDevice(BackendChoice::Cuda, &why);
  if (d.ok()) {
    std::fprintf(stderr, "cuda: %s\n", why.c_str());
    // The force kernel with ptxas's own register count, then capped for 4 blocks per SM
    // (SHARDMESH_SIM_FORCE_MIN_BLOCKS, read when the simulator is created).
    for (int n : {26, 52, 102, 128})
      for (const char* variant : {"1", "4"})
        benchmark::RegisterBenchmark(
            ("BM_SimFrame/cuda/minblocks" + std::string(variant) + "/cube" + std::to_string(n)).c_str(),
            [n, variant](benchmark::State& s) {
              setenv("SHARDMESH_SIM_FORCE_MIN_BLOCKS", variant, 1);
              BM_SimFrame(s, n, BackendChoice::Cuda, 50);
            })
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime();
  } else {
    std::fprintf(stderr, "cuda benchmarks not run: %s\n", std::string(d.status().message()).c_str());
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
