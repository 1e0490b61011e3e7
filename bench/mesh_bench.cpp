// Rest-mesh building: Delaunay, carving and FinalizeRestMesh at 100k and 1M particles.
//   BM_Delaunay/<points>/<n>          CGAL parallel Delaunay only
//   BM_BuildFromParticles/<points>/<n> Delaunay + carve (edge length) + clean-up + finalize
//   BM_Finalize/<points>/<n>          FinalizeRestMesh on the Delaunay tets
// Points: "ball" (uniform random in the unit ball), "lattice" (jittered cubic lattice in a
// box, jitter 0.2 h). Results: docs/benchmarks/mesh.md.
#include "core/mesh/Build.h"

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

namespace shardmesh {
namespace {

std::vector<Vec3d> Ball(int64_t n) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Vec3d> X;
  X.reserve(size_t(n));
  while (int64_t(X.size()) < n) {
    Vec3d p = {u(rng), u(rng), u(rng)};
    if (Dot(p, p) <= 1) X.push_back(p);
  }
  return X;
}

std::vector<Vec3d> Lattice(int64_t n) {
  const int64_t k = int64_t(std::llround(std::cbrt(double(n))));
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  std::vector<Vec3d> X;
  X.reserve(size_t(k * k * k));
  for (int64_t z = 0; z < k; ++z)
    for (int64_t y = 0; y < k; ++y)
      for (int64_t x = 0; x < k; ++x) X.push_back({x + u(rng), y + u(rng), z + u(rng)});
  return X;
}

// Typical spacing of the point set: cube root of volume per point.
double Spacing(bool ball, int64_t n) { return ball ? std::cbrt(4.18879 / double(n)) : 1.0; }

void BM_Delaunay(benchmark::State& st, bool ball) {
  const auto X = ball ? Ball(st.range(0)) : Lattice(st.range(0));
  int64_t tets = 0;
  for (auto _ : st) {
    auto t = DelaunayTets(X, true);
    if (!t.ok()) st.SkipWithError(std::string(t.status().message()).c_str());
    tets = int64_t(t->size());
    benchmark::DoNotOptimize(t->data());
  }
  st.counters["particles"] = double(X.size());
  st.counters["tets"] = double(tets);
  st.counters["particles/s"] = benchmark::Counter(double(X.size()), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_BuildFromParticles(benchmark::State& st, bool ball) {
  const auto X = ball ? Ball(st.range(0)) : Lattice(st.range(0));
  CarveOptions c;
  c.rule = CarveRule::Length;
  c.max_edge = 2.5 * Spacing(ball, int64_t(X.size()));
  int64_t tets = 0, removed = 0;
  for (auto _ : st) {
    MeshReport rep;
    auto m = BuildFromParticles(X, c, &rep);
    if (!m.ok()) st.SkipWithError(std::string(m.status().message()).c_str());
    tets = m->num_tets();
    removed = rep.removed_by_carving;
  }
  st.counters["particles"] = double(X.size());
  st.counters["tets"] = double(tets);
  st.counters["removed"] = double(removed);
}

void BM_Finalize(benchmark::State& st, bool ball) {
  const auto X = ball ? Ball(st.range(0)) : Lattice(st.range(0));
  const auto tets = DelaunayTets(X, true).value();
  for (auto _ : st) {
    auto m = FinalizeRestMesh(X, tets);
    if (!m.ok()) st.SkipWithError(std::string(m.status().message()).c_str());
    benchmark::DoNotOptimize(m->edges.data());
  }
  st.counters["tets"] = double(tets.size());
  st.counters["tets/s"] = benchmark::Counter(double(tets.size()), benchmark::Counter::kIsIterationInvariantRate);
}

#define MESH_BENCH(fn)                                                                                   \
  BENCHMARK_CAPTURE(fn, ball, true)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond)->UseRealTime(); \
  BENCHMARK_CAPTURE(fn, lattice, false)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond)->UseRealTime()
MESH_BENCH(BM_Delaunay);
MESH_BENCH(BM_BuildFromParticles);
MESH_BENCH(BM_Finalize);

}  // namespace
}  // namespace shardmesh

BENCHMARK_MAIN();
