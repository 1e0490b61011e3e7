// replay_bench: one recorded run (a cache, docs/cache-format.md) through CPU extractors alone,
// every frame timed by phase: where a frame's time goes without accuracy_bench's metrics and
// peer around it, and what those do to it.
//
//   replay_bench CACHE [--extractors K] [--reps R] [--evict MB] [--between-selfx] [--keep-heap]
//                      [--method particle|component|translation]
//
// K extractors (default 2) are fed each frame in turn, their order rotating from frame to frame,
// so that a machine whose speed drifts slows them alike (what an A/B needs on a shared VM).
// --evict MB reads and writes every cache line of an MB-sized buffer before each extractor's
// frame, evicting the caches the way whatever runs between two frames does. --between-selfx
// runs the self-intersection metric (CGAL, core/metrics/Metrics.h) on the surface after each
// frame, as the eval runs do. --keep-heap keeps freed memory mapped (KeepFreedMemoryMapped,
// core/common/CpuTime.h), as the eval runs do. Prints a CSV row per (rep, extractor, frame),
// with a hash of its surface, then per extractor the means over the frames after the first,
// over the break-up frames (over 1000 tets re-derived) and over the rest.
// SHARDMESH_BENCH_THREADS sets the OpenMP threads (default 1).
#include "bench/BenchCommon.h"
#include "core/common/CpuTime.h"
#include "core/extract/Extractor.h"
#include "core/io/Cache.h"
#include "core/metrics/Metrics.h"

#include <fmt/format.h>
#include <omp.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

using namespace shardmesh;

namespace {

// FNV-1a over the bytes of a frame's surface (positions, normals, indices), so that two builds
// or two extractors can be checked for the same output, bit for bit.
uint64_t SurfaceHash(const Surface& s) {
  uint64_t h = 1469598103934665603ull;
  auto add = [&h](const void* p, size_t n) {
    const unsigned char* b = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  };
  add(s.positions.data(), s.positions.size() * sizeof(float));
  add(s.normals.data(), s.normals.size() * sizeof(float));
  add(s.indices.data(), s.indices.size() * sizeof(uint32_t));
  return h;
}

template <class T>
T OrDie(StatusOr<T> v, const char* what) {
  return bench::OrDie(std::move(v), fmt::format("replay_bench: {}", what).c_str());
}

struct Sums {
  double ms = 0, cpu = 0, topo = 0, rot = 0, pos = 0;
  int frames = 0;
  void Add(double a, double c, const FeedStats& s) {
    ms += a, cpu += c, topo += s.topology_ms, rot += s.rotations_ms, pos += s.positions_ms, ++frames;
  }
  void Print(const char* label, int ex) const {
    if (frames == 0) return;
    fmt::print("# extractor {} {:8s} {:3d} frames: ms/frame {:.3f} (cpu {:.3f}): topology {:.3f}, rotations {:.3f}, positions {:.3f}\n",
               ex, label, frames, ms / frames, cpu / frames, topo / frames, rot / frames, pos / frames);
  }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    fmt::print(stderr, "usage: replay_bench CACHE [--extractors K] [--reps R] [--evict MB] [--between-selfx] "
                       "[--keep-heap] [--method M]\n");
    return 2;
  }
  const std::string path = argv[1];
  int K = 2, reps = 1;
  size_t evict_mb = 0;
  std::string method = "particle";
  bool between_selfx = false, keep_heap = false;
  for (int a = 2; a < argc; ++a) {
    const std::string f = argv[a];
    if (f == "--between-selfx") {
      between_selfx = true;
    } else if (f == "--keep-heap") {
      keep_heap = true;
    } else if (a + 1 < argc && (f == "--extractors" || f == "--reps" || f == "--evict" || f == "--method")) {
      const char* v = argv[++a];
      if (f == "--extractors") K = std::atoi(v);
      else if (f == "--reps") reps = std::atoi(v);
      else if (f == "--evict") evict_mb = size_t(std::atol(v));
      else method = v;
    } else {
      fmt::print(stderr, "replay_bench: unknown option or missing value '{}'\n", f);
      return 2;
    }
  }
  if (K < 1 || reps < 1) {
    fmt::print(stderr, "replay_bench: --extractors and --reps must be at least 1\n");
    return 2;
  }
  if (keep_heap) KeepFreedMemoryMapped();
  omp_set_num_threads(bench::BenchThreads());

  auto reader = OrDie(CacheReader::Open(path), "cache");
  auto mesh = std::make_shared<const RestMesh>(OrDie(BuildRestMesh(reader->rest()), "rest mesh"));
  const int64_t F = reader->num_frames();
  std::vector<std::vector<float>> x(static_cast<size_t>(F));
  std::vector<std::vector<int32_t>> broken(static_cast<size_t>(F));
  for (int64_t f = 0; f < F; ++f) {
    const Status st = reader->ReadFrame(f, &x[size_t(f)], &broken[size_t(f)]);
    if (!st.ok()) {
      fmt::print(stderr, "replay_bench: frame {}: {}\n", f, std::string(st.message()));
      return 1;
    }
  }
  fmt::print(stderr,
             "replay_bench: {}: {} particles, {} tets, {} bonds, {} frames; {} extractors x {} reps, evict {} MB{}{}\n",
             path, mesh->num_particles(), mesh->num_tets(), mesh->num_bonds(), F, K, reps, evict_mb,
             between_selfx ? ", self-intersections between frames" : "", keep_heap ? ", heap kept" : "");

  ExtractOptions opt;
  opt.backend = BackendChoice::Cpu;
  opt.method = OrDie(ParseTransformMethod(method), "method");
  std::vector<char> junk(evict_mb << 20, 1);
  unsigned char salt = 0;
  std::vector<Sums> all(static_cast<size_t>(K)), breakup(all), steady(all);
  fmt::print("rep,extractor,frame,ms,cpu_ms,topology_ms,rotations_ms,positions_ms,tets_rederived,triangles,page_faults,"
             "surface_hash\n");
  for (int rep = 0; rep < reps; ++rep) {
    std::vector<std::unique_ptr<Extractor>> ex;
    for (int k = 0; k < K; ++k) ex.push_back(OrDie(Extractor::Create(mesh, opt), "extractor"));
    for (int64_t f = 0; f < F; ++f) {
      for (int i = 0; i < K; ++i) {
        const int k = int((f + rep + i) % K);
        ++salt;  // a read and a write of every line (memset's streaming stores would bypass the caches)
        for (size_t b = 0; b < junk.size(); b += 64) junk[b] = char(junk[b] + salt);
        const int64_t pf0 = ProcessMinorFaults();
        const auto t0 = std::chrono::steady_clock::now();
        const double c0 = ProcessCpuMs();
        const Status st = ex[size_t(k)]->Feed(x[size_t(f)].data(), x[size_t(f)].size(), broken[size_t(f)]);
        const double cpu = ProcessCpuMs() - c0;
        const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        if (!st.ok()) {
          fmt::print(stderr, "replay_bench: extractor {} frame {}: {}\n", k, f, std::string(st.message()));
          return 1;
        }
        const int64_t faults = ProcessMinorFaults() - pf0;
        const FeedStats& s = ex[size_t(k)]->last_stats();
        fmt::print("{},{},{},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{},{},{},{:016x}\n", rep, k, f, ms, cpu, s.topology_ms,
                   s.rotations_ms, s.positions_ms, s.tets_rederived, ex[size_t(k)]->surface().num_triangles(), faults,
                   SurfaceHash(ex[size_t(k)]->surface()));
        if (between_selfx) {
          const auto si = SelfIntersections(ex[size_t(k)]->surface().positions, ex[size_t(k)]->surface().indices);
          if (!si.ok()) {
            fmt::print(stderr, "replay_bench: self-intersections, frame {}: {}\n", f, std::string(si.status().message()));
            return 1;
          }
        }
        if (f == 0) continue;  // the first frame derives everything (accuracy_bench starts after it too)
        all[size_t(k)].Add(ms, cpu, s);
        (s.tets_rederived > 1000 ? breakup : steady)[size_t(k)].Add(ms, cpu, s);
      }
    }
  }
  for (int k = 0; k < K; ++k) {
    all[size_t(k)].Print("all", k);
    breakup[size_t(k)].Print("break-up", k);
    steady[size_t(k)].Print("steady", k);
  }
  return 0;
}
