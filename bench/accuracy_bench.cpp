// accuracy_bench: the numbers behind the speed-against-accuracy charts (issue 7). Prints CSV
// on stdout; bench/charts/make-all runs every mode and plots the results.
//
//   accuracy_bench speed      totals per method and scene resolution (fragments, hinge)
//   accuracy_bench scale [N..] fragments at N cells a side (default 16 32 58: 4913 to 205379
//                             particles), shardmesh's methods against the peer, with a
//                             threads column (run it once per SHARDMESH_BENCH_THREADS)
//   accuracy_bench glass [SCENE.json]  the simulated glass plate (default
//                             scenes/glass-plate.json, CPU simulator), no ground truth:
//                             distances and cracks against the per-particle surface
//   accuracy_bench frames     per-frame rows of the fragments scene (active set, popping)
//   accuracy_bench noise      rotation and vertex error against position noise
//   accuracy_bench split      vertex jumps around a component split (hinge bridge breaks)
//   accuracy_bench ductile    self-intersections and stretch against non-rigid twist
//   accuracy_bench particles  crack-geometry error and time against particle count
//   accuracy_bench f3         triangles and enclosed volume, F3 set 1 against set 2
//
// Timings are wall clock on whatever machine runs it (see docs/results.md for which), with
// SHARDMESH_BENCH_THREADS threads (default 1) for both OpenMP (shardmesh) and TBB (OpenVDB):
// on a shared 2-core machine a second thread mostly measures the neighbours' load. Each run's
// totals also go to stderr as issue 7's target: every OpenVDB setting's CPU time a frame over
// per particle's, and whether that is 25x or more with every crack site open.
#include "bench/BenchCommon.h"
#include "core/extract/Extractor.h"
#include "core/metrics/Evaluate.h"
#include "core/metrics/Metrics.h"
#include "core/scenes/Synthetic.h"
#include "sim/Scene.h"
#include "sim/Simulator.h"
#include "sim/Stream.h"

#include <fmt/format.h>
#include <omp.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

using namespace shardmesh;

namespace {

template <class T>
T OrDie(StatusOr<T> v) {
  return bench::OrDie(std::move(v), "accuracy_bench");
}

std::vector<EvalMethod> Methods(std::initializer_list<const char*> names) {
  std::vector<EvalMethod> v;
  for (const char* n : names) v.push_back(OrDie(ParseEvalMethod(n)));
  return v;
}

// Issue 7's target on stderr, one line for each OpenVDB setting of a run: its CPU time a frame
// over per particle's (at least 25), with every crack site open in per particle's surface.
void PrintPeerRatios(const std::string& prefix, const std::vector<FrameRow>& totals) {
  const auto p = std::find_if(totals.begin(), totals.end(), [](const FrameRow& t) { return t.method == "particle"; });
  if (p == totals.end() || !(p->cpu_ms > 0)) return;
  const bool all_open = p->cracks < 0 || p->cracks_open == p->cracks;
  const std::string cracks = p->cracks < 0 ? std::string("no crack test")
                                           : fmt::format("per particle opens {} of {} crack sites", p->cracks_open, p->cracks);
  for (const FrameRow& t : totals) {
    if (t.method.rfind("vdb:", 0) != 0) continue;
    const double x = t.cpu_ms / p->cpu_ms;
    fmt::print(stderr, "{} {}: {} {:.2f} ms / per particle {:.3f} ms a frame (CPU) = {:.1f}x, {}: {}\n",
               t.scene, prefix, t.method, t.cpu_ms, p->cpu_ms, x, cracks,
               x >= 25 && all_open ? "25x met" : "25x NOT met");
  }
}

void PrintTotals(const std::string& prefix, const std::vector<FrameRow>& rows) {
  const std::vector<FrameRow> totals = Totals(rows);
  for (const FrameRow& t : totals) fmt::print("{},{}\n", prefix, CsvLine(t));
  PrintPeerRatios(prefix, totals);
}


void Speed() {
  fmt::print("n,particles,{}\n", CsvHeader());
  const auto all = DefaultEvalMethods();
  for (int n : {8, 12, 16}) {
    auto s = OrDie(FragmentedBlock(n, 8, 6, 7));
    EvalOptions o;
    o.first_frame = 2;  // after the break, pieces moving
    PrintTotals(fmt::format("{},{}", n, s.mesh->num_particles()), OrDie(Evaluate(s, all, o)));
    std::fflush(stdout);
  }
  for (int n : {6, 8}) {
    auto s = OrDie(HingedScene(n, 6, 1.2));
    EvalOptions o;
    o.first_frame = 2;
    o.cracks = false;  // the hinge has no crack
    PrintTotals(fmt::format("{},{}", n, s.mesh->num_particles()), OrDie(Evaluate(s, all, o)));
    std::fflush(stdout);
  }
}

// The fragments at realistic sizes (the issue author measured 200k particles): per-frame cost
// of each method against the peer's cheapest closed setting (h/2) and the one that opens
// cracks (h/4). Self-intersections are left out (the speed mode has them).
void Scale(const std::vector<int>& sizes) {
  fmt::print("threads,n,particles,{}\n", CsvHeader());
  for (int n : sizes) {
    auto s = OrDie(FragmentedBlock(n, 8, 5, 7));
    EvalOptions o;
    o.first_frame = 2;
    o.self_intersections = false;
    PrintTotals(fmt::format("{},{},{}", bench::BenchThreads(), n, s.mesh->num_particles()),
                OrDie(Evaluate(s, Methods({"particle", "component", "translation", "vdb:0.5:1.0", "vdb:0.25:0.6"}), o)));
    std::fflush(stdout);
  }
}

// The glass plate simulated on the CPU (sim/), every frame kept in memory, then judged like a
// cache: no ground truth, so against the per-particle surface. Every bond the simulator broke
// is fed (not only the mesh edges), so the per-particle fit uses exactly the intact bonds.
void Glass(const std::string& path) {
  auto scene = OrDie(sim::LoadScene(path));
  auto model = OrDie(sim::BuildModel(scene));
  scene.sim.backend = BackendChoice::Cpu;
  auto mesh = OrDie(sim::MakeRestMesh(model));
  auto simulator = OrDie(sim::Simulator::Create(std::move(model), scene.sim));
  struct Frames {
    std::vector<std::vector<float>> x;
    std::vector<std::vector<int32_t>> broken;
  };
  auto frames = std::make_shared<Frames>();
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t k = 0; k < scene.frames; ++k) {
    if (k > 0) {
      const Status st = simulator->StepFrame();
      if (!st.ok()) {
        fmt::print(stderr, "accuracy_bench glass: frame {}: {}\n", k, std::string(st.message()));
        std::exit(1);
      }
    }
    frames->x.emplace_back();
    simulator->PositionsFloat(&frames->x.back());
    frames->broken.push_back(k > 0 ? simulator->broken_bonds_last_frame() : std::vector<int32_t>{});
  }
  fmt::print(stderr, "glass: {} particles, {} frames simulated in {:.1f} s, {} bonds broken, {} fragments\n",
             mesh->num_particles(), scene.frames,
             std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), simulator->num_broken(),
             simulator->Fragments());
  SyntheticScene s;
  s.name = scene.name;
  s.mesh = std::const_pointer_cast<RestMesh>(mesh);
  s.num_frames = int(scene.frames);
  s.piece.assign(mesh->num_particles(), -1);
  s.frame = [frames](int k, std::vector<float>& x, std::vector<int32_t>& broken) {
    x = frames->x[k];
    broken = frames->broken[k];
  };
  EvalOptions o;
  o.first_frame = 1;
  fmt::print("particles,{}\n", CsvHeader());
  const std::string prefix = std::to_string(mesh->num_particles());
  const auto rows = OrDie(Evaluate(s, DefaultEvalMethods(), o, [&](const FrameRow& r) {
    fmt::print("{},{}\n", prefix, CsvLine(r));
    std::fflush(stdout);
  }));
  PrintTotals(prefix, rows);
}

void Frames() {
  fmt::print("{}\n", CsvHeader());
  auto s = OrDie(FragmentedBlock(16, 8, 16, 7, 4));
  EvalOptions o;
  o.self_intersections = false;
  o.distances = false;
  for (const auto& r : OrDie(Evaluate(s, Methods({"particle", "component"}), o))) fmt::print("{}\n", CsvLine(r));
}

void Noise() {
  fmt::print("noise_h,{}\n", CsvHeader());
  auto s = OrDie(FragmentedBlock(10, 6, 6, 7));
  for (double sigma : {0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2}) {
    EvalOptions o;
    o.first_frame = 2;
    o.noise_h = sigma;
    o.self_intersections = false;
    o.distances = false;
    o.cracks = false;
    PrintTotals(fmt::format("{}", sigma), OrDie(Evaluate(s, Methods({"particle", "component", "translation"}), o)));
  }
}

// The hinge whose bridge breaks off block 1 at frame `split`: one component becomes two.
SyntheticScene HingeSplit(int n, int frames, int split) {
  auto s = OrDie(HingedScene(n, frames, 1.2));
  const RestMesh* m = s.mesh.get();
  std::vector<int32_t> cut;
  for (int32_t b = 0; b < m->num_bonds(); ++b) {
    const int32_t pa = s.piece[m->bonds[b][0]], pb = s.piece[m->bonds[b][1]];
    if ((pa == 1) != (pb == 1)) cut.push_back(b);
  }
  auto base = s.frame;
  s.frame = [=](int k, std::vector<float>& x, std::vector<int32_t>& broken) {
    base(k, x, broken);
    if (k == split) broken.insert(broken.end(), cut.begin(), cut.end());
  };
  s.name = "hinge-split";
  return s;
}

void Split() {
  fmt::print("{}\n", CsvHeader());
  auto s = HingeSplit(8, 16, 8);
  EvalOptions o;
  o.self_intersections = false;
  o.distances = false;
  o.cracks = false;
  for (const auto& r : OrDie(Evaluate(s, Methods({"particle", "component", "translation"}), o))) fmt::print("{}\n", CsvLine(r));
}

void Ductile() {
  fmt::print("twist_rad,{}\n", CsvHeader());
  for (double a : {0.0, 0.1, 0.2, 0.4, 0.8, 1.6}) {
    auto s = OrDie(FragmentedBlock(8, 6, 3, 7));
    auto base = s.frame;
    // Twist about the block's vertical axis by a * (z - 1/2): non-rigid, the same for all pieces.
    s.frame = [=](int k, std::vector<float>& x, std::vector<int32_t>& broken) {
      base(k, x, broken);
      if (k == 0) return;
      for (size_t i = 0; i < x.size(); i += 3) {
        const double ang = a * (x[i + 2] - 0.5), c = std::cos(ang), si = std::sin(ang);
        const double px = x[i] - 0.5, py = x[i + 1] - 0.5;
        x[i] = float(0.5 + c * px - si * py);
        x[i + 1] = float(0.5 + si * px + c * py);
      }
    };
    s.piece.assign(s.piece.size(), -1);  // no rigid truth any more
    EvalOptions o;
    o.first_frame = 2;
    PrintTotals(fmt::format("{}", a), OrDie(Evaluate(s, Methods({"particle", "component", "translation"}), o)));
  }
}

void Particles() {
  fmt::print("n,particles,tets,ms_per_frame,crack_rms,crack_max,triangles\n");
  // A block cut by the plane n.X = d into two pieces that part rigidly: the true crack is the
  // plane, so the rest-space distance of the fracture vertices to it is the model's error.
  const Vec3d nrm{0.3, 0.2, 0.933};
  const double nn = Norm(nrm), d = 0.5 * (nrm.x + nrm.y + nrm.z) / nn;
  for (int n : {4, 6, 8, 12, 16, 24}) {
    auto mesh = std::make_shared<RestMesh>(OrDie(BlockLattice(n, n, n, 1.0 / n, 0.25, 3)));
    std::vector<int32_t> piece(mesh->X.size());
    for (size_t i = 0; i < mesh->X.size(); ++i) piece[i] = Dot(mesh->X[i], nrm) / nn > d ? 1 : 0;
    std::vector<int32_t> cut;
    for (int32_t b = 0; b < mesh->num_bonds(); ++b)
      if (piece[mesh->bonds[b][0]] != piece[mesh->bonds[b][1]]) cut.push_back(b);
    ExtractOptions eo;
    eo.backend = BackendChoice::Cpu;
    auto ex = OrDie(Extractor::Create(mesh, eo));
    const int frames = 8;
    double ms = 0;
    std::vector<float> x(3 * mesh->X.size());
    for (int k = 0; k < frames; ++k) {
      const Rigid R = RigidAbout({0.5, 0.5, 0.5}, {1, 0, 0}, 0.05 * k, {0, 0, 0.05 * k});
      for (size_t i = 0; i < mesh->X.size(); ++i) {
        const Vec3d w = piece[i] ? R.Apply(mesh->X[i]) : mesh->X[i];
        x[3 * i] = float(w.x), x[3 * i + 1] = float(w.y), x[3 * i + 2] = float(w.z);
      }
      const auto t0 = std::chrono::steady_clock::now();
      if (!ex->Feed(x.data(), x.size(), k == 0 ? cut : std::vector<int32_t>{}).ok()) std::exit(1);
      if (k > 0) ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    }
    const Surface& s = ex->surface();
    double sum = 0, mx = 0;
    int64_t cnt = 0;
    // Fracture vertices: those of interior triangles.
    std::vector<uint8_t> frac(s.num_vertices(), 0);
    for (size_t t = 0; t < s.num_triangles(); ++t)
      if (s.interior[t])
        for (int k = 0; k < 3; ++k) frac[s.indices[3 * t + k]] = 1;
    for (size_t v = 0; v < s.num_vertices(); ++v) {
      if (!frac[v]) continue;
      const double e = std::abs(Dot(Vec3d{s.rest[3 * v], s.rest[3 * v + 1], s.rest[3 * v + 2]}, nrm) / nn - d);
      sum += e * e, mx = std::max(mx, e), ++cnt;
    }
    fmt::print("{},{},{},{:.4f},{:.6g},{:.6g},{}\n", n, mesh->num_particles(), mesh->num_tets(), ms / (frames - 1),
               cnt ? std::sqrt(sum / cnt) : 0.0, mx, s.num_triangles());
    std::fflush(stdout);
  }
}

void F3() {
  fmt::print("f3,frame,triangles,interior,enclosed_rest_volume,mesh_volume\n");
  for (F3Set set : {F3Set::Six, F3Set::Three}) {
    auto s = OrDie(FragmentedBlock(12, 40, 4, 7));
    ExtractOptions eo;
    eo.backend = BackendChoice::Cpu;
    eo.f3 = set;
    auto ex = OrDie(Extractor::Create(s.mesh, eo));
    std::vector<float> x;
    std::vector<int32_t> broken;
    for (int k = 0; k < s.num_frames; ++k) {
      s.frame(k, x, broken);
      if (!ex->Feed(x.data(), x.size(), broken).ok()) std::exit(1);
      const Surface& f = ex->surface();
      int64_t interior = 0;
      for (uint8_t i : f.interior) interior += i;
      fmt::print("{},{},{},{},{:.6g},{:.6g}\n", set == F3Set::Six ? "set1" : "set2", k, f.num_triangles(), interior,
                 SignedVolume(f.rest, f.indices), s.mesh->Volume());
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "speed";
  const int threads = bench::BenchThreads();
  omp_set_num_threads(threads);
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
  if (mode == "speed") {
    Speed();
  } else if (mode == "scale") {
    std::vector<int> sizes;
    for (int i = 2; i < argc; ++i) {
      sizes.push_back(std::atoi(argv[i]));
      if (sizes.back() < 2) {
        fmt::print(stderr, "accuracy_bench scale: size '{}' must be an integer >= 2\n", argv[i]);
        return 2;
      }
    }
    if (sizes.empty()) sizes = {16, 32, 58};
    Scale(sizes);
  } else if (mode == "glass") {
    Glass(argc > 2 ? argv[2] : "scenes/glass-plate.json");
  } else if (mode == "frames") {
    Frames();
  } else if (mode == "noise") {
    Noise();
  } else if (mode == "split") {
    Split();
  } else if (mode == "ductile") {
    Ductile();
  } else if (mode == "particles") {
    Particles();
  } else if (mode == "f3") {
    F3();
  } else {
    fmt::print(stderr, "accuracy_bench: unknown mode '{}' (speed|scale|glass|frames|noise|split|ductile|particles|f3)\n", mode);
    return 2;
  }
  return 0;
}
