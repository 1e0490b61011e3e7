// shardmesh: how well break inference (core/extract/BreakInference.h) finds the true breaks,
// by threshold and noise level, on scenes with known pieces (issue 23). Prints CSV:
//   scene,method,threshold,noise_h,particles,true_breaks,inferred,true_positives,precision,recall,
//   recall_first
// True breaks (synthetic scenes): the bonds whose two particles belong to different pieces; inferred: the bonds
// broken after the last frame (positions only, nothing listed); recall_first: the recall right
// after frame 1, the first frame in which the pieces have moved apart (a bond found later has
// blended its particles' fits in the frames between). Methods: `residual` (InferBreaks:
// two-sided strain and the residual against each end's rigid fit) and `stretch` (the earlier
// rule, for comparison: a bond breaks where |x_i - x_j| / L - 1 > S).
// Scenes (20^3 cells, h = 1/20, 8 frames; the pieces part at frame 1):
//   fragmented  FragmentedBlock: 12 Voronoi fragments flying apart from the centre, spinning
//   tumbling    the same fragments, each drifting in its own random direction (0.5 h a frame)
//               and spinning: neighbours pull apart, push into each other and slide past
//   sliding     two halves of the block sliding past each other along the cut (y), by 0.1 h a
//               frame: shear alone
// Noise: uniform in [-a, a] on every coordinate of every frame, a = noise_h spacings.
// Simulated runs: each CACHE argument (a cache that lists its breaks, e.g. `shardmesh sim
// scenes/glass-plate.json --no-mesh --cache glass-plate.h5`) adds a scene named after the file:
// the true breaks are the simulator's (peridynamic bonds broken at the material's critical
// stretch, which positions show only once the pieces move apart), the noise unit is the rest
// mesh's mean edge length, recall_first is over the bonds broken by frame 1.
//   infer_accuracy_bench [CACHE...] > bench/results/inference.csv
#include "BenchCommon.h"
#include "core/extract/BreakInference.h"
#include "core/io/Cache.h"
#include "core/scenes/Synthetic.h"

#include <fmt/format.h>
#include <omp.h>

#include <cmath>
#include <filesystem>
#include <random>

namespace shardmesh {
namespace {

constexpr int kN = 20, kFragments = 12, kFrames = 8;
constexpr double kH = 1.0 / kN;

struct Truth {
  std::shared_ptr<RestMesh> mesh;
  std::vector<int32_t> piece;
  std::function<Rigid(int f, int q)> motion;
};

std::vector<float> Positions(const Truth& t, int f) {
  std::vector<float> x(3 * t.mesh->X.size());
  for (size_t i = 0; i < t.mesh->X.size(); ++i) {
    const Vec3d p = t.motion(f, t.piece[i]).Apply(t.mesh->X[i]);
    for (int k = 0; k < 3; ++k) x[3 * i + size_t(k)] = float(p[k]);
  }
  return x;
}

Truth Fragmented() {
  SyntheticScene s = bench::OrDie(FragmentedBlock(kN, kFragments, kFrames, 7), "infer_accuracy_bench");
  return {s.mesh, s.piece, s.motion};
}

Truth Tumbling() {
  Truth t = Fragmented();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Vec3d> centre(kFragments, Vec3d{0, 0, 0}), axis, drift;
  std::vector<int> count(kFragments, 0);
  for (size_t i = 0; i < t.mesh->X.size(); ++i) {
    centre[size_t(t.piece[i])] = centre[size_t(t.piece[i])] + t.mesh->X[i];
    ++count[size_t(t.piece[i])];
  }
  std::vector<double> spin;
  for (int q = 0; q < kFragments; ++q) {
    centre[size_t(q)] = (1.0 / std::max(1, count[size_t(q)])) * centre[size_t(q)];
    Vec3d v;
    do v = Vec3d{u(rng), u(rng), u(rng)};
    while (!(Norm(v) > 0.2 && Norm(v) <= 1));
    drift.push_back((0.5 * kH / Norm(v)) * v);
    axis.push_back(Vec3d{u(rng), u(rng), u(rng)});
    spin.push_back(0.01 + 0.02 * (u(rng) + 1));
  }
  t.motion = [=](int f, int q) {
    return RigidAbout(centre[size_t(q)], axis[size_t(q)], spin[size_t(q)] * f, double(f) * drift[size_t(q)]);
  };
  return t;
}

Truth Sliding() {
  Truth t;
  t.mesh = std::make_shared<RestMesh>(bench::OrDie(BlockLattice(kN, kN, kN, kH, 0.25, 5), "infer_accuracy_bench"));
  const double cut = (kN / 2 + 0.5) * kH;
  for (const Vec3d& p : t.mesh->X) t.piece.push_back(p.x > cut ? 1 : 0);
  t.motion = [](int f, int q) {
    Rigid r;
    r.t[1] = q == 1 ? 0.1 * kH * f : 0.0;
    return r;
  };
  return t;
}

/// The earlier rule: strain above S (tension only).
void StretchOnly(const RestMesh& m, const std::vector<float>& x, double s, std::vector<uint8_t>& broken) {
  for (size_t b = 0; b < m.bonds.size(); ++b) {
    const int32_t i = m.bonds[b][0], j = m.bonds[b][1];
    const double L = Norm(m.X[size_t(i)] - m.X[size_t(j)]);
    const Vec3d d{x[3 * size_t(j)] - double(x[3 * size_t(i)]), x[3 * size_t(j) + 1] - double(x[3 * size_t(i) + 1]),
                  x[3 * size_t(j) + 2] - double(x[3 * size_t(i) + 2])};
    if (L > 0 && Norm(d) / L - 1 > s) broken[b] = 1;
  }
}

/// A run to score: positions per frame, the true breaks after frame 1 and after the last.
struct Case {
  std::string name;
  std::shared_ptr<const RestMesh> mesh;
  std::vector<std::vector<float>> x;
  std::vector<uint8_t> truth_first, truth;  // per bond
  double h = kH;                            // the noise unit
};

Case FromTruth(const char* name, const Truth& t) {
  Case c{name, t.mesh, {}, {}, {}, kH};
  for (int f = 0; f < kFrames; ++f) c.x.push_back(Positions(t, f));
  for (const Edge& e : t.mesh->bonds) c.truth.push_back(t.piece[size_t(e[0])] != t.piece[size_t(e[1])]);
  c.truth_first = c.truth;  // the pieces part at frame 1
  return c;
}

/// A cache that lists its breaks (a simulated run, `shardmesh sim SCENE --no-mesh --cache F`):
/// the true breaks are the listed ones; the noise unit is the rest mesh's mean edge length.
Case FromCache(const std::string& path) {
  auto r = bench::OrDie(CacheReader::Open(path), "infer_accuracy_bench");
  Case c;
  c.name = std::filesystem::path(path).stem().string();
  c.mesh = std::make_shared<RestMesh>(bench::OrDie(BuildRestMesh(r->rest()), "infer_accuracy_bench"));
  c.truth.assign(size_t(c.mesh->num_bonds()), 0);
  c.h = c.mesh->MeanEdgeLength();
  std::vector<int32_t> broken;
  for (int64_t f = 0; f < r->num_frames(); ++f) {
    std::vector<float> x;
    const Status st = r->ReadFrame(f, &x, &broken);
    if (!st.ok()) {
      fmt::print(stderr, "infer_accuracy_bench: {}\n", std::string(st.message()));
      std::exit(1);
    }
    for (int32_t b : broken) c.truth[size_t(b)] = 1;
    if (f == 1) c.truth_first = c.truth;
    c.x.push_back(std::move(x));
  }
  if (c.truth_first.empty()) c.truth_first = c.truth;
  return c;
}

void Run(const Case& c) {
  const RestMesh& m = *c.mesh;
  int64_t truth = 0, truth_first = 0;
  for (size_t b = 0; b < c.truth.size(); ++b) {
    truth += c.truth[b];
    truth_first += c.truth_first[b];
  }
  for (const char* method : {"residual", "stretch"})
    for (double noise : {0.0, 0.002, 0.005, 0.01, 0.02})
      for (double s : {0.01, 0.02, 0.05, 0.1, 0.2, 0.4}) {
        std::mt19937 rng(3);
        std::uniform_real_distribution<double> u(-noise * c.h, noise * c.h);
        std::vector<uint8_t> broken(size_t(m.num_bonds()), 0);
        BreakInferenceScratch scratch;
        std::vector<int32_t> newly;
        int64_t tp_first = 0;
        for (size_t f = 0; f < c.x.size(); ++f) {
          std::vector<float> x = c.x[f];
          if (noise > 0)
            for (float& v : x) v += float(u(rng));
          if (method[0] == 'r') {
            const Status st = InferBreaks(m, x.data(), x.size(), s, broken, &newly, &scratch);
            if (!st.ok()) {
              fmt::print(stderr, "infer_accuracy_bench: {}\n", std::string(st.message()));
              std::exit(1);
            }
          } else {
            StretchOnly(m, x, s, broken);
          }
          if (f == 1)
            for (size_t b = 0; b < broken.size(); ++b) tp_first += broken[b] && c.truth_first[b];
        }
        int64_t inferred = 0, tp = 0;
        for (size_t b = 0; b < broken.size(); ++b) {
          inferred += broken[b];
          tp += broken[b] && c.truth[b];
        }
        const double precision = inferred > 0 ? double(tp) / double(inferred) : 1.0;
        const double recall = truth > 0 ? double(tp) / double(truth) : 1.0;
        fmt::print("{},{},{:g},{:g},{},{},{},{},{:.5f},{:.5f},{:.5f}\n", c.name, method, s, noise, m.num_particles(),
                   truth, inferred, tp, precision, recall,
                   truth_first > 0 ? double(tp_first) / double(truth_first) : 1.0);
      }
}

}  // namespace
}  // namespace shardmesh

int main(int argc, char** argv) {
  omp_set_num_threads(shardmesh::bench::BenchThreads());
  fmt::print("scene,method,threshold,noise_h,particles,true_breaks,inferred,true_positives,precision,recall,"
             "recall_first\n");
  shardmesh::Run(shardmesh::FromTruth("fragmented", shardmesh::Fragmented()));
  shardmesh::Run(shardmesh::FromTruth("tumbling", shardmesh::Tumbling()));
  shardmesh::Run(shardmesh::FromTruth("sliding", shardmesh::Sliding()));
  for (int k = 1; k < argc; ++k) shardmesh::Run(shardmesh::FromCache(argv[k]));
  return 0;
}
