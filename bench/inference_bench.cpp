// shardmesh: the cost of break inference (core/extract/BreakInference.h) against an extraction
// frame, on the same scene in the same run (issue 23: the inference must stay under 20% of an
// extraction frame).
//   BM_Infer/steady   InferBreaks on a frame after the pieces have parted (nothing new breaks),
//                     with the scratch of the frame before: the rigid pieces are certified
//                     (BreakCertificate.h); counter certified: the particles that skipped
//   BM_Infer/parting  InferBreaks on the frame where the pieces part (every bond across the
//                     cuts found; the particles at the cuts trim their fits), from nothing broken
//   .../steady_full, .../parting_full  the same with the certificate off: every particle
//                     fitted, residuals and strains tested
//   BM_Feed/CPU       a CPU Extractor Feed of a frame after the pieces have parted (topology
//                     unchanged, rotations and vertex positions: the frame the inference rides on)
//   BM_Feed/CPU_infer the same Feed with the inference inside it (FeedInference, as the server
//                     runs it); counter infer_ms: the inference's share (FeedStats::infer_ms)
//   BM_Feed/CUDA, BM_Feed/CUDA_infer  the same on the CUDA backend (skipped without a GPU)
// Scene: FragmentedBlock(58, 8 fragments): 59^3 = 205379 particles, 1.17M tets; the breaks fed
// to the extractor are the inferred ones. Threads: SHARDMESH_BENCH_THREADS (default 1).
//   inference_bench [--backend cpu|cuda] [Google Benchmark flags]
// --backend cpu runs the CPU cases, --backend cuda the CUDA Feeds (as
// scripts/gpu-run does); without it, every case (the CUDA ones skip themselves without a GPU).
#include "BenchCommon.h"
#include "core/extract/Backend.h"
#include "core/extract/BreakInference.h"
#include "core/extract/Extractor.h"
#include "core/scenes/Synthetic.h"

#include <benchmark/benchmark.h>
#include <omp.h>

#include <memory>
#include <string>
#include <vector>

namespace shardmesh {
namespace {

constexpr int kN = 58, kFragments = 8, kFrames = 8;

struct Scene {
  SyntheticScene s;
  std::vector<std::vector<float>> x;     // per frame
  std::vector<std::vector<int32_t>> newly;  // inferred, per frame
  std::vector<uint8_t> broken_after;     // after every frame
};

const Scene& Get() {
  static const Scene sc = [] {
    Scene r;
    r.s = bench::OrDie(FragmentedBlock(kN, kFragments, kFrames, 3), "inference_bench");
    std::vector<uint8_t> broken(size_t(r.s.mesh->num_bonds()), 0);
    for (int f = 0; f < kFrames; ++f) {
      std::vector<float> x;
      std::vector<int32_t> listed, newly;
      r.s.frame(f, x, listed);
      const Status st = InferBreaks(*r.s.mesh, x.data(), x.size(), 0.05, broken, &newly);
      if (!st.ok()) {
        fmt::print(stderr, "inference_bench: {}\n", std::string(st.message()));
        std::exit(1);
      }
      r.x.push_back(std::move(x));
      r.newly.push_back(std::move(newly));
    }
    r.broken_after = broken;
    return r;
  }();
  return sc;
}

void SetThreads(benchmark::State& st) {
  omp_set_num_threads(bench::BenchThreads());
  st.counters["threads"] = bench::BenchThreads();
  st.counters["particles"] = double(Get().s.mesh->num_particles());
}

void BM_Infer(benchmark::State& st, bool parting, bool certify) {
  const Scene& sc = Get();
  SetThreads(st);
  const RestMesh& m = *sc.s.mesh;
  // The frame after the break (frame 1 of FragmentedBlock) for parting, the last for steady.
  const std::vector<float>& x = parting ? sc.x[1] : sc.x.back();
  std::vector<uint8_t> broken(size_t(m.num_bonds()), 0);
  if (!parting) broken = sc.broken_after;
  const std::vector<uint8_t> start = broken;
  // The scratch as a run leaves it on the frame before: warmed on frame 0 (parting) or on the
  // frame before the last (steady).
  BreakInferenceScratch warm;
  warm.certify = certify;
  {
    std::vector<uint8_t> b = start;
    std::vector<int32_t> unused;
    const std::vector<float>& before = parting ? sc.x[0] : sc.x[sc.x.size() - 2];
    if (!InferBreaks(m, before.data(), before.size(), 0.05, b, &unused, &warm).ok()) st.SkipWithError("warm");
  }
  BreakInferenceScratch scratch = warm;
  std::vector<int32_t> newly;
  newly.reserve(size_t(m.num_bonds()));
  int64_t found = 0;
  for (auto _ : st) {
    st.PauseTiming();
    broken = start;
    if (parting) scratch = warm;
    newly.clear();
    st.ResumeTiming();
    Status s = InferBreaks(m, x.data(), x.size(), 0.05, broken, &newly, &scratch);
    if (!s.ok()) st.SkipWithError(std::string(s.message()).c_str());
    found = int64_t(newly.size());
  }
  st.counters["found"] = double(found);
  st.counters["certified"] = double(scratch.certificate.last_certified());
}
BENCHMARK_CAPTURE(BM_Infer, steady, false, true)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(BM_Infer, steady_full, false, false)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(BM_Infer, parting, true, true)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(BM_Infer, parting_full, true, false)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);

void BM_Feed(benchmark::State& st, BackendChoice backend, bool infer) {
  const Scene& sc = Get();
  if (backend == BackendChoice::Cuda && CudaDeviceCount() == 0) {
    st.SkipWithError("no CUDA device");
    return;
  }
  SetThreads(st);
  ExtractOptions o;
  o.backend = backend;
  auto ex = bench::OrDie(Extractor::Create(sc.s.mesh, o), "inference_bench");
  for (int f = 0; f < kFrames; ++f)
    if (!ex->Feed(sc.x[size_t(f)].data(), sc.x[size_t(f)].size(), sc.newly[size_t(f)]).ok()) st.SkipWithError("feed");
  const std::vector<int32_t> none;
  std::vector<int32_t> found;
  const FeedInference inference{infer ? 0.05 : 0.0, &found};
  int f = 2;
  double infer_ms = 0;
  int64_t n = 0;
  for (auto _ : st) {  // frames 2.. again: moving pieces, nothing new broken
    const std::vector<float>& x = sc.x[size_t(f)];
    if (!ex->Feed(x.data(), x.size(), none, inference).ok()) st.SkipWithError("feed");
    infer_ms += ex->last_stats().infer_ms;
    ++n;
    f = f + 1 < kFrames ? f + 1 : 2;
  }
  st.counters["vertices"] = double(ex->surface().num_vertices());
  st.counters["infer_ms"] = n > 0 ? infer_ms / double(n) : 0.0;
}
BENCHMARK_CAPTURE(BM_Feed, CPU, BackendChoice::Cpu, false)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(BM_Feed, CPU_infer, BackendChoice::Cpu, true)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(BM_Feed, CUDA, BackendChoice::Cuda, false)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);
BENCHMARK_CAPTURE(BM_Feed, CUDA_infer, BackendChoice::Cuda, true)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(1.0);

}  // namespace
}  // namespace shardmesh

int main(int argc, char** argv) {
  // --backend cpu|cuda picks the cases (a --benchmark_filter), the rest goes to the library.
  std::vector<char*> args;
  std::string filter;
  for (int k = 0; k < argc; ++k) {
    const std::string a = argv[k];
    if (a == "--backend" && k + 1 < argc) {
      const std::string b = argv[++k];
      if (b != "cpu" && b != "cuda") {
        fmt::print(stderr, "inference_bench: --backend {}: cpu or cuda\n", b);
        return 1;
      }
      filter = b == "cuda" ? "--benchmark_filter=Feed/CUDA" : "--benchmark_filter=Infer|Feed/CPU";
    } else {
      args.push_back(argv[k]);
    }
  }
  if (!filter.empty()) args.push_back(filter.data());
  int n = int(args.size());
  benchmark::Initialize(&n, args.data());
  if (benchmark::ReportUnrecognizedArguments(n, args.data())) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
