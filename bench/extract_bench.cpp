// shardmesh: extraction benchmarks, CPU vs CUDA on the same scenes in the same run (issue 4).
//   BM_Roofline        device-to-device cudaMemcpy and a float4 streaming kernel (GB/s, read+write)
//   BM_FullTopology    every emitter re-derived; G tets/s
//   BM_IncrTopology    frames breaking 0.1% of the edges each (fresh edges every iteration),
//                      on a scene with 1% already broken; 50 frames (1% -> 6% broken)
//   BM_Transform       rotations (per particle) + vertex positions; GB/s over a minimal byte count
//   BM_Frame           a whole Feed (host positions in, host surface out) with its split
// Sizes: lattice of n^3 cells, 6 tets a cell: n=55 ~ 1.0M tets, n=110 ~ 8.0M tets (CUDA only;
// the CPU runs n=55 and n=30 to keep a 2-core machine's run short). CUDA cases skip themselves
// when no GPU is present. Every timed iteration ends with a synchronisation.
#include "core/extract/Backend.h"
#include "core/extract/CudaSession.h"
#include "core/extract/Extractor.h"
#include "core/extract/ExtractorCUDA.h"
#include "core/extract/Topology.h"
#include "core/scenes/Synthetic.h"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <numeric>
#include <random>

namespace shardmesh {
namespace {

enum Dev { kCpu = 0, kCuda = 1 };

std::shared_ptr<RestMesh> Lattice(int n) {
  static std::map<int, std::shared_ptr<RestMesh>> cache;
  auto& m = cache[n];
  if (!m) m = std::make_shared<RestMesh>(BlockLattice(n, n, n, 1.0 / n, 0.2, 1).value());
  return m;
}
std::vector<int32_t> RandomEdges(const RestMesh& m, double frac, uint32_t seed) {
  std::vector<int32_t> e(m.num_edges());
  std::iota(e.begin(), e.end(), 0);
  std::shuffle(e.begin(), e.end(), std::mt19937(seed));
  e.resize(size_t(frac * m.num_edges()));
  return e;
}
std::vector<int32_t> BondsOf(const RestMesh& m, const std::vector<int32_t>& edges) {
  std::vector<int32_t> b;
  for (int32_t e : edges) b.push_back(m.edge_bond[e]);
  return b;
}
std::vector<float> Rest(const RestMesh& m) {
  std::vector<float> x(3 * m.X.size());
  for (size_t i = 0; i < m.X.size(); ++i)
    for (int k = 0; k < 3; ++k) x[3 * i + k] = float(m.X[i][k]);
  return x;
}
bool NeedGpu(benchmark::State& st, Dev d) {
  if (d == kCuda && CudaDeviceCount() == 0) {
    st.SkipWithError("no CUDA device");
    return false;
  }
  return true;
}
std::unique_ptr<Extractor> Make(std::shared_ptr<RestMesh> m, Dev d, TransformMethod method = TransformMethod::PerParticle) {
  ExtractOptions o;
  o.method = method;
  o.backend = d == kCuda ? BackendChoice::Cuda : BackendChoice::Cpu;
  return std::move(Extractor::Create(m, o)).value();
}

void BM_Roofline(benchmark::State& st) {
  if (!NeedGpu(st, kCuda)) return;
#ifdef SHARDMESH_HAVE_CUDA
  double a = 0, b = 0;
  for (auto _ : st) {
    std::string err;
    if (cuda::MeasureCopyBandwidth(size_t(1) << 30, 20, &a, &b, &err) != cuda::kOk) {
      st.SkipWithError(err.c_str());
      return;
    }
  }
  st.counters["memcpy_GBs"] = a;
  st.counters["kernel_GBs"] = b;
  st.SetLabel(cuda::DeviceName());
#endif
}
BENCHMARK(BM_Roofline)->Iterations(1)->Unit(benchmark::kMillisecond);

// Bytes the full step must move at least: per tet its edges (24 B) + edge flags (6 B) +
// pattern (1 B), per output triangle 12 B of indices + 1 B flag + its keys (24 B, written and
// read), per emitter the old/new offsets (16 B).
double FullBytes(const RestMesh& m, int64_t tris) {
  return double(m.num_tets()) * (24 + 6 + 1 + 16) + double(tris) * (12 + 1 + 48);
}

void BM_FullTopology(benchmark::State& st, Dev d) {
  if (!NeedGpu(st, d)) return;
  auto m = Lattice(int(st.range(0)));
  const double frac = double(st.range(1)) / 100.0;
  const auto edges = RandomEdges(*m, frac, 3);
  int64_t tris = 0;
  if (d == kCpu) {
    Topology topo(*m, F3Set::Six, {});
    topo.BreakEdges(edges);
    for (auto _ : st) topo.RederiveAll();
    tris = topo.num_triangles();
  } else {
#ifdef SHARDMESH_HAVE_CUDA
    auto ex = Make(m, d);
    std::vector<float> x = Rest(*m);
    (void)ex->Feed(x.data(), x.size(), BondsOf(*m, edges));
    cuda::Session* s = CudaSessionOf(*ex);
    double ms = 0;
    for (auto _ : st) {
      int64_t r = 0;
      s->RederiveAll(&r);
      ms += s->times().topology_ms;
    }
    tris = s->num_triangles();
    st.counters["device_ms"] = ms / double(st.iterations());
    st.counters["device_bytes"] = double(s->DeviceBytes());
#endif
  }
  st.counters["tets"] = m->num_tets();
  st.counters["Gtets_per_s"] = benchmark::Counter(double(m->num_tets()) * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  st.counters["GB_per_s_min"] = benchmark::Counter(FullBytes(*m, tris) * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK_CAPTURE(BM_FullTopology, CPU, kCpu)->Args({30, 1})->Args({30, 10})->Args({55, 0})->Args({55, 1})->Args({55, 10})
    ->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(0.5);
BENCHMARK_CAPTURE(BM_FullTopology, CUDA, kCuda)->Args({55, 1})->Args({55, 10})->Args({110, 1})->Args({110, 10})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_IncrTopology(benchmark::State& st, Dev d) {
  if (!NeedGpu(st, d)) return;
  auto m = Lattice(int(st.range(0)));
  // A fractured scene (1% of the edges broken), then frames each breaking a fresh 0.1%.
  const auto pool = RandomEdges(*m, 0.2, 4);
  const size_t batch = size_t(0.001 * m->num_edges()), pre = size_t(0.01 * m->num_edges());
  const std::vector<int32_t> first(pool.begin(), pool.begin() + int64_t(pre));
  size_t next = pre;
  auto take = [&]() {
    std::vector<int32_t> b(pool.begin() + int64_t(next), pool.begin() + int64_t(std::min(pool.size(), next + batch)));
    next += batch;
    return b;
  };
  double tris = 0;
  if (d == kCpu) {
    Topology topo(*m, F3Set::Six, {});
    topo.BreakEdges(first);
    for (auto _ : st) {
      if (next + batch > pool.size()) break;
      topo.BreakEdges(take());
    }
    tris = double(topo.num_triangles());
  } else {
#ifdef SHARDMESH_HAVE_CUDA
    auto ex = Make(m, d);
    cuda::Session* s = CudaSessionOf(*ex);
    int64_t r = 0;
    s->BreakEdges(first.data(), int64_t(first.size()), &r);
    s->Order();
    // device_ms: the step; order_ms: then putting the device's triangles in the documented
    // order (what a download of the surface, every frame in the Extractor, does first).
    std::vector<double> ms, order, dev_bytes;
    for (auto _ : st) {
      if (next + batch > pool.size()) break;
      const auto b = take();
      s->BreakEdges(b.data(), int64_t(b.size()), &r);
      ms.push_back(s->times().topology_ms);
      dev_bytes.push_back(double(s->DeviceBytes()));
      s->Order();
      order.push_back(s->times().order_ms);
    }
    auto mean = [](const std::vector<double>& v) {
      return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / double(v.size());
    };
    auto median = [](std::vector<double> v) {
      if (v.empty()) return 0.0;
      std::nth_element(v.begin(), v.begin() + int64_t(v.size() / 2), v.end());
      return v[v.size() / 2];
    };
    if (std::getenv("SHARDMESH_BENCH_SERIES"))  // each frame's step and order times
      for (size_t k = 0; k < ms.size(); ++k)
        std::fprintf(stderr, "incr[%lld tets] frame %zu: step %.4f ms, order %.4f ms, %.0f MB\n", (long long)m->num_tets(),
                     k, ms[k], order[k], dev_bytes[k] * 1e-6);
    st.counters["device_ms"] = mean(ms);
    st.counters["device_ms_median"] = median(ms);
    st.counters["device_ms_max"] = ms.empty() ? 0.0 : *std::max_element(ms.begin(), ms.end());
    st.counters["order_ms"] = mean(order);
    tris = double(s->num_triangles());
#endif
  }
  st.counters["edges_per_frame"] = double(batch);
  st.counters["tets"] = m->num_tets();
  st.counters["triangles_after"] = tris;
}
BENCHMARK_CAPTURE(BM_IncrTopology, CPU, kCpu)->Arg(55)->Iterations(50)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_IncrTopology, CUDA, kCuda)->Arg(55)->Arg(110)->Iterations(50)->Unit(benchmark::kMillisecond)->UseRealTime();

// Transform step: scene n^3 cells with range(1) % of edges broken (many vertices; 20% of n=99
// gives the 1M particles and about 4M output vertices). Minimal bytes, each input read
// once and each output written once: per particle x (12) + rest row (16, RestRows) + CSR offset
// (4) + rotation read and written (32); per bond slot (each bond is in two particles' lists)
// neighbour + bond id (8); per bond its broken flag (1); per vertex owner (4) + offset (12) +
// rest normal (12) + position and normal written (24). Not counted, so the rate is a lower
// bound: the gathers of neighbours' positions and rest rows, and the owners' rotations and
// anchors read by the vertex transform.
void BM_Transform(benchmark::State& st, Dev d) {
  if (!NeedGpu(st, d)) return;
  auto m = Lattice(int(st.range(0)));
  auto ex = Make(m, d);
  std::vector<float> x = Rest(*m);
  (void)ex->Feed(x.data(), x.size(), BondsOf(*m, RandomEdges(*m, 0.01 * double(st.range(1)), 5)));
  const double V = double(ex->surface().num_vertices());
  const double bytes = double(m->num_particles()) * (12 + 16 + 4 + 32) + double(m->bond_adj.size()) * 8 +
                       double(m->num_bonds()) + V * 52;
  double rot_ms = 0, pos_ms = 0;
  for (auto _ : st) {
    (void)ex->Feed(x.data(), x.size(), {});
    const FeedStats& f = ex->last_stats();
    rot_ms += f.rotations_ms;
    pos_ms += f.positions_ms;
  }
  rot_ms /= double(st.iterations());
  pos_ms /= double(st.iterations());
  const double ms = rot_ms + pos_ms;
  st.counters["rotations_ms"] = rot_ms;
  st.counters["positions_ms"] = pos_ms;
  st.counters["particles"] = m->num_particles();
  st.counters["vertices"] = V;
  st.counters["xform_ms"] = ms;
  st.counters["xform_GBs"] = bytes * 1e-9 / (ms * 1e-3);
}
BENCHMARK_CAPTURE(BM_Transform, CPU, kCpu)->Args({55, 10})->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(0.5);
BENCHMARK_CAPTURE(BM_Transform, CUDA, kCuda)
    ->Args({55, 10})
    ->Args({99, 10})
    ->Args({99, 20})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// A whole frame: host positions in, host surface out, breaking 0.1% of the edges.
void BM_Frame(benchmark::State& st, Dev d) {
  if (!NeedGpu(st, d)) return;
  auto m = Lattice(int(st.range(0)));
  auto ex = Make(m, d);
  std::vector<float> x = Rest(*m);
  (void)ex->Feed(x.data(), x.size(), BondsOf(*m, RandomEdges(*m, 0.05, 6)));
  const auto pool = RandomEdges(*m, 0.5, 7);
  const size_t batch = size_t(0.001 * m->num_edges());
  size_t next = 0;
  FeedStats sum;
  for (auto _ : st) {
    std::vector<int32_t> e(pool.begin() + int64_t(next), pool.begin() + int64_t(std::min(pool.size(), next + batch)));
    next = next + batch > pool.size() ? 0 : next + batch;
    (void)ex->Feed(x.data(), x.size(), BondsOf(*m, e));
    const FeedStats& f = ex->last_stats();
    sum.upload_ms += f.upload_ms;
    sum.rotations_ms += f.rotations_ms;
    sum.topology_ms += f.topology_ms;
    sum.positions_ms += f.positions_ms;
    sum.download_ms += f.download_ms;
  }
  const double n = double(st.iterations());
  st.counters["tets"] = m->num_tets();
  st.counters["vertices"] = double(ex->surface().num_vertices());
  st.counters["upload_ms"] = sum.upload_ms / n;
  st.counters["rotations_ms"] = sum.rotations_ms / n;
  st.counters["topology_ms"] = sum.topology_ms / n;
  st.counters["positions_ms"] = sum.positions_ms / n;
  st.counters["download_ms"] = sum.download_ms / n;
}
BENCHMARK_CAPTURE(BM_Frame, CPU, kCpu)->Arg(55)->Iterations(5)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Frame, CUDA, kCuda)->Arg(110)->Iterations(20)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace shardmesh

BENCHMARK_MAIN();
