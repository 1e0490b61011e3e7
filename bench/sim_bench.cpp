// Bond updates per second of the peridynamic simulator on the CPU (sim/Simulator.h): a
// brittle-free elastic cube in free flight, so every bond stays intact and is evaluated each
// step. One bond update = one intact bond's stretch and force, applied to both ends.
#include "sim/Bodies.h"
#include "sim/Simulator.h"

#include <benchmark/benchmark.h>

namespace shardmesh::sim {
namespace {

std::unique_ptr<Simulator> MakeCube(int n) {
  Shape s;
  s.kind = Shape::Kind::Box;
  const double h = 0.01;
  s.size = {h * (n - 1), h * (n - 1), h * (n - 1)};
  LatticeOptions o;
  o.spacing = h;
  o.jitter = 0.02;
  auto lb = FillLattice(s, o);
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
  b.horizon = o.horizon * h;
  m.bodies = {b};
  m.X = lb->X;
  m.v0.assign(m.X.size(), {1, 0, 0});
  m.body.assign(m.X.size(), 0);
  m.tets = lb->tets;
  m.bonds = lb->bonds;
  m.bond_edge = lb->bond_edge;
  SimParams p;
  p.gravity = {0, 0, 0};
  p.substeps = 10;
  p.fps = 1e6;
  return std::move(Simulator::Create(std::move(m), p)).value();
}

void BM_SimStep(benchmark::State& state, int n) {
  auto sim = MakeCube(n);
  const int64_t before = sim->bond_updates();
  for (auto _ : state) sim->Step();
  const int64_t updates = sim->bond_updates() - before;
  state.counters["particles"] = double(sim->model().num_particles());
  state.counters["bonds"] = double(sim->model().num_bonds());
  state.counters["bond_updates_per_s"] = benchmark::Counter(double(updates), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_SimStep, CPU_cube16, 16)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_SimStep, CPU_cube32, 32)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace shardmesh::sim

BENCHMARK_MAIN();
