// Known behaviour of the peridynamic simulator (sim/Simulator.h): free flight, the critical
// stretch, resting contact, determinism. The physics cases run once per backend (TEST_P over
// cpu and cuda); the cuda instantiation skips, saying why, where the build has no CUDA or the
// machine no GPU. SimBackends.CpuAndCudaAgree compares the two backends on one scene.
#include "sim/Analysis.h"
#include "sim/Bodies.h"
#include "sim/PeridynamicsImpl.h"
#include "sim/Simulator.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <iostream>
#include <memory>
#include <random>

namespace shardmesh::sim {
namespace {

struct BodyDef {
  Shape shape;
  double spacing = 0.02;
  Vec3d position{0, 0, 0}, velocity{0, 0, 0};
  Motion motion = Motion::Dynamic;
  int32_t material = 0;
};

// One Model from bodies filled on the lattice (what BuildModel does, without a scene file).
Model MakeModel(const std::vector<BodyDef>& defs, std::vector<Material> materials) {
  Model m;
  m.materials = std::move(materials);
  for (size_t b = 0; b < defs.size(); ++b) {
    LatticeOptions o;
    o.spacing = defs[b].spacing;
    o.jitter = 0.02;
    o.seed = 7 + b;
    auto lb = FillLattice(defs[b].shape, o);
    EXPECT_TRUE(lb.ok()) << lb.status();
    BodyInfo info;
    info.name = "body" + std::to_string(b);
    info.motion = defs[b].motion;
    info.material = defs[b].material;
    info.first = m.num_particles();
    info.count = int32_t(lb->X.size());
    info.spacing = o.spacing;
    info.horizon = o.horizon * o.spacing;
    const int32_t off = info.first;
    for (auto& x : lb->X) {
      m.X.push_back(defs[b].position + x);
      m.v0.push_back(defs[b].velocity);
      m.body.push_back(int32_t(b));
    }
    for (auto t : lb->tets) m.tets.push_back({t[0] + off, t[1] + off, t[2] + off, t[3] + off});
    for (size_t k = 0; k < lb->bonds.size(); ++k) {
      m.bonds.push_back({lb->bonds[k][0] + off, lb->bonds[k][1] + off});
      m.bond_edge.push_back(lb->bond_edge[k]);
    }
    m.bodies.push_back(info);
  }
  return m;
}

Shape BoxShape(Vec3d size) {
  Shape s;
  s.kind = Shape::Kind::Box;
  s.size = size;
  return s;
}

Shape SphereShape(double radius) {
  Shape s;
  s.kind = Shape::Kind::Sphere;
  s.radius = radius;
  return s;
}

Material Soft(double s0 = 0.01) {
  Material m;
  m.name = "soft";
  m.density = 1000;
  m.bulk_modulus = 2e6;
  m.critical_stretch = s0;
  return m;
}

double Stretch(const Simulator& s, size_t b) {
  const auto& e = s.model().bonds[b];
  const Vec3d d = s.positions()[size_t(e[1])] - s.positions()[size_t(e[0])];
  const double L = Norm(s.model().X[size_t(e[1])] - s.model().X[size_t(e[0])]);
  return (Norm(d) - L) / L;
}

Vec3d Centroid(const std::vector<Vec3d>& x) {
  Vec3d c{0, 0, 0};
  for (auto& p : x) c = c + p;
  return (1.0 / double(x.size())) * c;
}

// The physics cases, once per backend.
class SimPhysics : public ::testing::TestWithParam<BackendChoice> {
 protected:
  void SetUp() override {
    if (GetParam() == BackendChoice::Cuda) {
      std::string why;
      auto d = ChooseDevice(BackendChoice::Cuda, &why);
      if (!d.ok()) GTEST_SKIP() << "cuda backend not available here: " << d.status().message();
    }
  }
  SimParams Params() const {
    SimParams p;
    p.backend = GetParam();
    return p;
  }
  void CheckDevice(const Simulator& s) const {
    EXPECT_EQ(s.device(), GetParam() == BackendChoice::Cuda ? Device::Cuda : Device::Cpu) << s.backend_reason();
  }
  // A simulator of m without gravity, every particle set at rest at (1 + stretch) times its
  // rest position (so every bond has that stretch; the breaks are counted on SetState).
  std::unique_ptr<Simulator> UniformlyStretched(Model m, double stretch) const {
    std::vector<Vec3d> x = m.X, v(m.X.size(), {0, 0, 0});
    for (auto& p : x) p = (1 + stretch) * p;
    SimParams p = Params();
    p.gravity = {0, 0, 0};
    auto sim = Simulator::Create(std::move(m), p);
    EXPECT_TRUE(sim.ok()) << sim.status();
    if (!sim.ok()) return nullptr;
    CheckDevice(**sim);
    const Status set = (*sim)->SetState(x, v);
    EXPECT_TRUE(set.ok()) << set;
    return set.ok() ? std::move(*sim) : nullptr;
  }
};

TEST(SimBodies, LatticeBoxCountsAndBondsMatchABruteForceHorizon) {
  const Shape s = BoxShape({0.1, 0.1, 0.1});
  LatticeOptions o;
  o.spacing = 0.025;
  o.jitter = 0.05;
  auto lb = FillLattice(s, o);
  ASSERT_TRUE(lb.ok()) << lb.status();
  // 5 x 5 x 5 nodes, 4 x 4 x 4 cubes of 6 tets.
  ASSERT_EQ(lb->X.size(), 125u);
  ASSERT_EQ(lb->tets.size(), 384u);
  for (auto& t : lb->tets) EXPECT_GT(Det(lb->X[size_t(t[0])], lb->X[size_t(t[1])], lb->X[size_t(t[2])], lb->X[size_t(t[3])]), 0);
  // Bonds: every pair whose unjittered lattice distance is within 3.015 h (a convex shape has
  // no gaps), found here by brute force over the lattice indices.
  std::vector<std::array<int32_t, 2>> expect;
  auto ijk = [](int32_t p) { return std::array<int, 3>{p % 5, (p / 5) % 5, p / 25}; };
  for (int32_t a = 0; a < 125; ++a)
    for (int32_t b = a + 1; b < 125; ++b) {
      auto u = ijk(a), v = ijk(b);
      int d2 = (u[0] - v[0]) * (u[0] - v[0]) + (u[1] - v[1]) * (u[1] - v[1]) + (u[2] - v[2]) * (u[2] - v[2]);
      if (d2 <= 9) expect.push_back({a, b});
    }
  EXPECT_EQ(lb->bonds, expect);
  // Tet edges: 5x5x4 x 3 axis edges + 3 x 5x4x4 face diagonals + 4^3 body diagonals.
  int64_t edges = 0;
  for (auto e : lb->bond_edge) edges += e;
  EXPECT_EQ(edges, 300 + 240 + 64);
}

// Jitter >= 0.1: an irregular body. Particles at least min_gap h apart, every tet keeps its
// lattice orientation with det >= 0.1 h^3, and the bonds are exactly the pairs within the
// horizon by their jittered distance, plus the tet edges.
TEST(SimBodies, LargeJitterMakesAnIrregularBodyBondedByDistance) {
  const Shape s = BoxShape({0.2, 0.1, 0.1});
  LatticeOptions o;
  o.spacing = 0.02;
  o.jitter = 0.49;
  o.min_gap = 0.65;
  auto lb = FillLattice(s, o);
  ASSERT_TRUE(lb.ok()) << lb.status();
  const double h = o.spacing, delta = o.horizon * h;
  ASSERT_EQ(lb->X.size(), 11u * 6u * 6u);
  ASSERT_EQ(lb->tets.size(), 10u * 5u * 5u * 6u);
  for (auto& t : lb->tets)
    EXPECT_GE(Det(lb->X[size_t(t[0])], lb->X[size_t(t[1])], lb->X[size_t(t[2])], lb->X[size_t(t[3])]), 0.1 * h * h * h * (1 - 1e-9));
  double off = 0, least = 1e300;
  const size_t n = lb->X.size();
  std::vector<std::array<int32_t, 2>> expect;
  std::vector<std::array<int32_t, 2>> edges;
  for (size_t k = 0; k < lb->bonds.size(); ++k)
    if (lb->bond_edge[k]) edges.push_back(lb->bonds[k]);
  for (int32_t a = 0; a < int32_t(n); ++a)
    for (int32_t b = a + 1; b < int32_t(n); ++b) {
      const double d = Norm(lb->X[size_t(b)] - lb->X[size_t(a)]);
      least = std::min(least, d);
      if (d <= delta * (1 + 1e-12) || std::binary_search(edges.begin(), edges.end(), std::array<int32_t, 2>{a, b}))
        expect.push_back({a, b});
    }
  EXPECT_GE(least, o.min_gap * h * (1 - 1e-6));
  EXPECT_EQ(lb->bonds, expect);
  // Irregular: offsets from the lattice nodes spread over most of a cell.
  for (auto& x : lb->X) off = std::max(off, std::abs(x.x - (-0.1 + h * std::round((x.x + 0.1) / h))));
  EXPECT_GT(off, 0.3 * h);
  // Same options, same body.
  auto again = FillLattice(s, o);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->X.size(), lb->X.size());
  for (size_t i = 0; i < n; ++i) EXPECT_EQ(Norm(again->X[i] - lb->X[i]), 0.0);
}

TEST(SimBodies, BondsDoNotCrossAGap) {
  // Two slabs 3 spacings apart in one box-shaped lattice would be joined by horizon bonds;
  // a vase handle near its wall is the real case. Here: a plate with a 1-layer slot.
  Shape s;
  s.kind = Shape::Kind::Vase;
  s.profile = {{0.0, 0.1}, {0.3, 0.1}};
  s.wall = 0.03;
  s.bottom = 0.03;
  Shape::Handle h;
  h.y_top = 0.25;
  h.y_bottom = 0.05;
  h.reach = 0.06;
  h.thickness = 0.03;
  s.handles.push_back(h);
  LatticeOptions o;
  o.spacing = 0.01;
  auto lb = FillLattice(s, o);
  ASSERT_TRUE(lb.ok()) << lb.status();
  // No bond's midpoint lies in the empty space between handle and wall.
  for (auto& b : lb->bonds) {
    Vec3d mid = 0.5 * (lb->X[size_t(b[0])] + lb->X[size_t(b[1])]);
    double rho = std::sqrt(mid.x * mid.x + mid.z * mid.z);
    bool in_gap = mid.y > 0.12 && mid.y < 0.18 && rho > 0.112 && rho < 0.13 && std::abs(mid.z) < 0.005;
    ASSERT_FALSE(in_gap) << "bond " << b[0] << "-" << b[1];
  }
}

TEST_P(SimPhysics, FreeFlightKeepsShapeAndMomentum) {
  const Shape s = SphereShape(0.08);
  BodyDef d{s, 0.02, {0, 1, 0}, {3, -1, 2}};
  SimParams p = Params();
  p.fps = 100;
  p.gravity = {0, 0, 0};
  auto sim = Simulator::Create(MakeModel({d}, {Soft()}), p);
  ASSERT_TRUE(sim.ok()) << sim.status();
  CheckDevice(**sim);

  const Vec3d P0 = (*sim)->Momentum();
  const Vec3d c0 = Centroid((*sim)->positions());
  for (int f = 0; f < 10; ++f) ASSERT_TRUE((*sim)->StepFrame().ok());
  EXPECT_EQ((*sim)->num_broken(), 0);
  const Vec3d P1 = (*sim)->Momentum();
  EXPECT_LT(Norm(P1 - P0), 1e-12 * Norm(P0));
  double smax = 0;
  for (size_t b = 0; b < (*sim)->model().bonds.size(); ++b) smax = std::max(smax, std::abs(Stretch(**sim, b)));
  EXPECT_LT(smax, 1e-12);
  const Vec3d moved = Centroid((*sim)->positions()) - c0;
  EXPECT_NEAR(moved.x, 0.3, 1e-9);
  EXPECT_NEAR(moved.y, -0.1, 1e-9);
  EXPECT_NEAR(moved.z, 0.2, 1e-9);
  EXPECT_EQ((*sim)->Fragments(), 1);
}

TEST_P(SimPhysics, SpinningBodyConservesMomentumAndStaysWhole) {
  const Shape s = BoxShape({0.12, 0.08, 0.08});
  BodyDef d{s, 0.02};
  Model m = MakeModel({d}, {Soft()});
  const Vec3d c = Centroid(m.X), w{0, 0, 6};
  for (size_t i = 0; i < m.X.size(); ++i) m.v0[i] = Vec3d{1, 0, 0} + Cross(w, m.X[i] - c);
  SimParams p = Params();
  p.fps = 100;
  p.gravity = {0, 0, 0};
  auto sim = Simulator::Create(std::move(m), p);
  ASSERT_TRUE(sim.ok()) << sim.status();
  CheckDevice(**sim);
  const Vec3d P0 = (*sim)->Momentum();
  for (int f = 0; f < 10; ++f) ASSERT_TRUE((*sim)->StepFrame().ok());
  EXPECT_LT(Norm((*sim)->Momentum() - P0), 1e-10 * Norm(P0));
  EXPECT_EQ((*sim)->num_broken(), 0);
  double smax = 0;
  for (size_t b = 0; b < (*sim)->model().bonds.size(); ++b) smax = std::max(smax, std::abs(Stretch(**sim, b)));
  EXPECT_LT(smax, 2e-3);  // centrifugal strain only
}

TEST_P(SimPhysics, UniformStretchBreaksExactlyPastTheCriticalStretch) {
  const Shape s = BoxShape({0.2, 0.04, 0.04});
  const double s0 = 0.01;
  for (double factor : {1 - 1e-6, 1 + 1e-6}) {
    auto sim = UniformlyStretched(MakeModel({BodyDef{s, 0.01}}, {Soft(s0)}), factor * s0);
    ASSERT_TRUE(sim);
    if (factor < 1) {
      EXPECT_EQ(sim->num_broken(), 0);
    } else {
      EXPECT_EQ(sim->num_broken(), sim->model().num_bonds());
      EXPECT_EQ(sim->Fragments(), sim->model().num_particles());
    }
  }
}

// A skin (Material::skin_factor, tempered glass): stretched uniformly between s0 and
// skin_factor s0, exactly the bonds with neither end in the skin break (the skin: the rest
// surface, plus skin_depth); past skin_factor s0 every bond does.
TEST_P(SimPhysics, SkinBondsBreakAtTheSkinFactorTimesTheCriticalStretch) {
  const Shape s = BoxShape({0.12, 0.08, 0.08});
  const double s0 = 0.01;
  for (double depth : {0.0, 0.015})
    for (double factor : {1.5, 2 + 1e-6}) {
      SCOPED_TRACE(::testing::Message() << "skin depth " << depth << ", stretch " << factor << " s0");
      Material mat = Soft(s0);
      mat.skin_factor = 2;
      mat.skin_depth = depth;
      Model m = MakeModel({BodyDef{s, 0.01}}, {mat});
      // The skin as the simulator should find it: surface particles and those within depth.
      std::vector<uint8_t> skin = RestSurfaceParticles(m);
      const std::vector<uint8_t> surface = skin;
      for (size_t i = 0; i < m.X.size(); ++i)
        for (size_t j = 0; j < m.X.size() && !skin[i]; ++j)
          skin[i] = surface[j] && Norm(m.X[j] - m.X[i]) <= depth;
      int64_t core = 0, in_skin = 0;
      for (const auto& e : m.bonds) (skin[size_t(e[0])] || skin[size_t(e[1])] ? in_skin : core)++;
      ASSERT_GT(core, 0);
      ASSERT_GT(in_skin, 0);
      auto sim = UniformlyStretched(std::move(m), factor * s0);
      ASSERT_TRUE(sim);
      EXPECT_EQ(sim->num_broken(), factor < 2 ? core : core + in_skin);
    }
}

// The two halves of a bar fly apart at +-v: the strain at the middle is about v / c with
// c = sqrt(E / rho) the bar's wave speed. Below s0 c it holds, well above it breaks; and no
// intact bond is ever left stretched past s0.
TEST_P(SimPhysics, BarPulledApartBreaksAtTheCriticalStretchAndNotBefore) {
  const Shape s = BoxShape({0.3, 0.04, 0.04});
  const double s0 = 0.01;
  const Material mat = Soft(s0);
  const double E = 1.5 * mat.bulk_modulus, c = std::sqrt(E / mat.density);
  for (double ratio : {0.1, 3.0}) {
    Model m = MakeModel({BodyDef{s, 0.01}}, {mat});
    const double v = ratio * s0 * c;
    for (size_t i = 0; i < m.X.size(); ++i) m.v0[i] = {m.X[i].x < 0 ? -v : v, 0, 0};
    SimParams p = Params();
    p.fps = 1000;
    p.gravity = {0, 0, 0};
    auto sim = Simulator::Create(std::move(m), p);
    ASSERT_TRUE(sim.ok()) << sim.status();
    CheckDevice(**sim);
    // A bond breaks in the step whose positions first stretch it past s0: after every step
    // the intact bonds are at most s0 and the bonds broken in it are past s0.
    std::vector<uint8_t> before = (*sim)->broken();
    for (int k = 0; k < 5 * (*sim)->substeps(); ++k) {
      (*sim)->Step();
      const auto& now = (*sim)->broken();
      for (size_t b = 0; b < now.size(); ++b) {
        if (!now[b]) {
          ASSERT_LE(Stretch(**sim, b), s0) << "bond " << b;
        } else if (!before[b]) {
          ASSERT_GT(Stretch(**sim, b), s0) << "bond " << b;
        }
      }
      before = now;
    }
    if (ratio < 1) {
      EXPECT_EQ((*sim)->num_broken(), 0);
      EXPECT_EQ((*sim)->Fragments(), 1);
    } else {
      EXPECT_GT((*sim)->num_broken(), 0);
      EXPECT_GE((*sim)->Fragments(), 2);
    }
  }
}

TEST_P(SimPhysics, BodyRestingOnTheGroundSettlesWithoutGainingEnergy) {
  const Shape s = BoxShape({0.1, 0.06, 0.1});
  const double h = 0.02;
  SimParams p = Params();
  p.fps = 100;
  p.damping = 5;
  p.contact_damping = 0.3;
  p.colliders.push_back(Collider{});  // ground y = 0
  // Lowest particles at y = 0.5 * 0.9 h above the ground: touching, not pressed.
  BodyDef d{s, h, {0, 0.03 + 0.45 * h, 0}};
  auto sim = Simulator::Create(MakeModel({d}, {Soft(0.05)}), p);
  ASSERT_TRUE(sim.ok()) << sim.status();
  CheckDevice(**sim);
  const Energy e0 = (*sim)->ComputeEnergy();
  double mass = 0;
  for (int32_t i = 0; i < (*sim)->model().num_particles(); ++i) mass += 1000 * h * h * h;
  const double scale = mass * 9.81 * h;  // lowering the body by one spacing
  double emax = e0.total();
  for (int f = 0; f < 40; ++f) {
    ASSERT_TRUE((*sim)->StepFrame().ok());
    emax = std::max(emax, (*sim)->ComputeEnergy().total());
  }
  EXPECT_LE(emax, e0.total() + 1e-3 * scale);
  const Energy e1 = (*sim)->ComputeEnergy();
  EXPECT_LT(e1.kinetic, 1e-4 * scale);
  EXPECT_EQ((*sim)->num_broken(), 0);
  double ymin = 1e9;
  for (auto& x : (*sim)->positions()) ymin = std::min(ymin, x.y);
  EXPECT_GT(ymin, 0.0);
  EXPECT_LT(ymin, 0.45 * h);
}

// A rigid ball thrown into a brittle slab: some bonds break; two runs, one on 1 thread and
// one on 2, give the same bits and the same fragments.
TEST_P(SimPhysics, SameFragmentsOnEveryRun) {
  const Shape slab = BoxShape({0.16, 0.04, 0.16});
  const Shape ball = SphereShape(0.03);
  Material stone = Soft(0.003);
  Material steel = Soft(1);
  steel.name = "steel";
  steel.density = 8000;
  auto run = [&](int threads, std::vector<int32_t>* labels, std::vector<Vec3d>* x, std::vector<int32_t>* edges) {
    omp_set_num_threads(threads);
    BodyDef a{slab, 0.01};
    BodyDef b{ball, 0.01, {0, 0.06, 0}, {0, -20, 0}, Motion::Rigid, 1};
    SimParams p = Params();
    p.fps = 500;
    p.gravity = {0, 0, 0};
    auto sim = Simulator::Create(MakeModel({a, b}, {stone, steel}), p);
    ASSERT_TRUE(sim.ok()) << sim.status();
    CheckDevice(**sim);
    for (int f = 0; f < 6; ++f) {
      ASSERT_TRUE((*sim)->StepFrame().ok());
      for (auto e : (*sim)->broken_edges_last_frame()) {
        ASSERT_EQ((*sim)->break_frame()[size_t(e)], f + 1);
        ASSERT_EQ((*sim)->model().bond_edge[size_t(e)], 1);
        edges->push_back(e);
      }
    }
    int64_t broken_edges = 0;
    for (size_t b2 = 0; b2 < (*sim)->broken().size(); ++b2) broken_edges += (*sim)->broken()[b2] && (*sim)->model().bond_edge[b2];
    EXPECT_EQ(broken_edges, int64_t(edges->size()));
    EXPECT_GT((*sim)->num_broken(), 0);
    (*sim)->Fragments(labels);
    *x = (*sim)->positions();
  };
  std::vector<int32_t> l1, l2, e1, e2;
  std::vector<Vec3d> x1, x2;
  run(1, &l1, &x1, &e1);
  run(2, &l2, &x2, &e2);
  omp_set_num_threads(2);
  EXPECT_EQ(l1, l2);
  EXPECT_EQ(e1, e2);
  ASSERT_EQ(x1.size(), x2.size());
  for (size_t i = 0; i < x1.size(); ++i) {
    ASSERT_EQ(x1[i].x, x2[i].x) << i;
    ASSERT_EQ(x1[i].y, x2[i].y) << i;
    ASSERT_EQ(x1[i].z, x2[i].z) << i;
  }
}

TEST_P(SimPhysics, WarnsWhenTheStepIsTooLarge) {
  const Shape s = SphereShape(0.05);
  SimParams p = Params();
  p.fps = 10;
  p.substeps = 1;
  auto sim = Simulator::Create(MakeModel({BodyDef{s, 0.02}}, {Soft()}), p);
  ASSERT_TRUE(sim.ok());
  CheckDevice(**sim);
  int warnings = 0;
  for (const auto& n : (*sim)->notes()) warnings += n.find("exceeds the stable step") != std::string::npos;
  EXPECT_EQ(warnings, 1);
  p.substeps = 0;
  auto sim2 = Simulator::Create(MakeModel({BodyDef{s, 0.02}}, {Soft()}), p);
  ASSERT_TRUE(sim2.ok());
  EXPECT_LE((*sim2)->dt(), 0.5 * (*sim2)->stable_dt() * (1 + 1e-9));
}

INSTANTIATE_TEST_SUITE_P(Backends, SimPhysics, ::testing::Values(BackendChoice::Cpu, BackendChoice::Cuda),
                         [](const ::testing::TestParamInfo<BackendChoice>& i) {
                           return std::string(i.param == BackendChoice::Cuda ? "cuda" : "cpu");
                         });

// Every motion and force at once: a brittle slab on the ground, a rigid ball thrown into it, a
// kinematic pusher sliding along it, a box collider, gravity and damping.
Model ComparisonModel() {
  const Shape slab = BoxShape({0.16, 0.04, 0.16});
  const Shape ball = SphereShape(0.03);
  const Shape pusher = BoxShape({0.03, 0.03, 0.03});
  Material stone = Soft(0.02);
  Material steel = Soft(1);
  steel.name = "steel";
  steel.density = 8000;
  BodyDef a{slab, 0.01, {0, 0.025, 0}};
  BodyDef b{ball, 0.01, {0.02, 0.085, 0}, {0, -8, 0}, Motion::Rigid, 1};
  BodyDef c{pusher, 0.01, {-0.1, 0.03, 0}, {0, 0, 0}, Motion::Kinematic, 1};
  Model m = MakeModel({a, b, c}, {stone, steel});
  Keyframe k0, k1;
  k1.t = 0.02;
  k1.offset = {0.04, 0, 0};
  k1.rotation_deg = {0, 20, 0};
  m.bodies[2].path = {k0, k1};
  return m;
}

// The same scene on both backends: the same bonds break in the same frames, and positions and
// velocities agree. Both use double and add in the same fixed order (kLanes, kRigidChunks),
// without FMA contraction on the device, so they are expected to agree to the last bit; the
// test allows 1e-9 m / 1e-6 m/s and prints how many values differ at all. Twice: with the
// automatic contact list capacity, and with 2 slots a particle (most lists overflow: the
// candidates past the capacity are enumerated again, KForcesOverflow on the device); both
// backends rebuild the lists in the same steps.
TEST(SimBackends, CpuAndCudaAgree) {
  std::string why;
  if (!ChooseDevice(BackendChoice::Cuda, &why).ok()) GTEST_SKIP() << "cuda backend not available here: no device to compare with the cpu";
  for (int32_t capacity : {0, 2}) {
    SCOPED_TRACE("contact list capacity " + std::to_string(capacity));
    SimParams p;
    p.fps = 500;
    p.damping = 2;
    p.contact_list_capacity = capacity;
    p.colliders.push_back(Collider{});  // ground y = 0
    Collider box;
    box.kind = Collider::Kind::Box;
    box.point = {0.12, 0.02, 0};
    box.size = {0.04, 0.04, 0.2};
    p.colliders.push_back(box);
    std::unique_ptr<Simulator> sims[2];
    for (int k = 0; k < 2; ++k) {
      p.backend = k == 0 ? BackendChoice::Cpu : BackendChoice::Cuda;
      auto s = Simulator::Create(ComparisonModel(), p);
      ASSERT_TRUE(s.ok()) << s.status();
      sims[k] = std::move(s).value();
    }
    ASSERT_EQ(sims[1]->device(), Device::Cuda);
    const double dt = sims[0]->dt();
    double ex = 0, ev = 0;
    int64_t differ = 0;
    const int frames = 4;
    for (int f = 0; f < frames; ++f) {
      for (auto& s : sims) ASSERT_TRUE(s->StepFrame().ok());
      EXPECT_EQ(sims[0]->broken_bonds_last_frame(), sims[1]->broken_bonds_last_frame()) << "frame " << f + 1;
      EXPECT_EQ(sims[0]->broken_edges_last_frame(), sims[1]->broken_edges_last_frame()) << "frame " << f + 1;
      EXPECT_EQ(sims[0]->contact_list_builds(), sims[1]->contact_list_builds()) << "frame " << f + 1;
      const auto &x0 = sims[0]->positions(), &x1 = sims[1]->positions();
      const auto &v0 = sims[0]->velocities(), &v1 = sims[1]->velocities();
      for (size_t i = 0; i < x0.size(); ++i) {
        ex = std::max(ex, Norm(x0[i] - x1[i]));
        ev = std::max(ev, Norm(v0[i] - v1[i]));
        differ += std::memcmp(&x0[i], &x1[i], sizeof(Vec3d)) != 0;
      }
    }
    EXPECT_GT(sims[0]->num_broken(), 0);
    EXPECT_EQ(sims[0]->num_broken(), sims[1]->num_broken());
    EXPECT_EQ(sims[0]->break_frame(), sims[1]->break_frame());
    EXPECT_EQ(sims[0]->bond_updates(), sims[1]->bond_updates());
    EXPECT_EQ(sims[0]->Fragments(), sims[1]->Fragments());
    EXPECT_GT(sims[0]->contact_list_builds(), 1);
    if (capacity > 0) {
      EXPECT_EQ(sims[1]->contact_list_capacity(), capacity);
    }
    EXPECT_LE(ex, 1e-9);
    EXPECT_LE(ev, 1e-6);
    std::cout << "cpu vs cuda, contact list capacity " << capacity << " (cuda now " << sims[1]->contact_list_capacity()
              << "), over " << frames << " frames (" << sims[0]->substeps() << " steps of " << dt << " s each): "
              << sims[0]->num_broken() << " bonds broken on both; " << sims[0]->contact_list_builds()
              << " list builds on the cpu, " << sims[1]->contact_list_builds() << " on cuda; max |dx| " << ex
              << " m, max |dv| " << ev << " m/s; positions not bit-identical: " << differ << " of "
              << 8 * sims[0]->positions().size() << "; device memory " << sims[1]->device_bytes() << " bytes\n";
    RecordProperty(capacity == 0 ? "positions_not_bit_identical" : "positions_not_bit_identical_capacity_2",
                   std::to_string(differ));
  }
}

TEST(SimBackends, ChoiceIsReportedAndCudaWithoutADeviceIsAnError) {
  const Shape s = SphereShape(0.05);
  SimParams p;
  p.backend = BackendChoice::Auto;
  auto a = Simulator::Create(MakeModel({BodyDef{s, 0.02}}, {Soft()}), p);
  ASSERT_TRUE(a.ok()) << a.status();
  std::string why;
  EXPECT_EQ((*a)->device(), *ChooseDevice(BackendChoice::Auto, &why));
  EXPECT_EQ((*a)->backend_reason(), why);
  ASSERT_FALSE((*a)->notes().empty());
  EXPECT_EQ((*a)->notes()[0], why);
  p.backend = BackendChoice::Cuda;
  auto c = Simulator::Create(MakeModel({BodyDef{s, 0.02}}, {Soft()}), p);
  if (CudaDeviceCount() > 0) {
    ASSERT_TRUE(c.ok()) << c.status();
    EXPECT_EQ((*c)->device(), Device::Cuda);
    // At least the bond CSR (2 slots per bond: neighbour, bond id, rest length).
    EXPECT_GT((*c)->device_bytes(), size_t((*c)->model().num_bonds()) * 2 * 16);
  } else {
    EXPECT_EQ(c.status().code(), absl::StatusCode::kFailedPrecondition) << c.status();
    EXPECT_NE(std::string(c.status().message()).find("cuda"), std::string::npos) << c.status();
  }
}

// A hand-made kernel scene (no Simulator): a jittered, randomly displaced dynamic block with
// random broken bonds (so non-bonded neighbours are in contact: fragments) and a second, rigid
// block pressed into its side (two bodies colliding), with the bond CSR, a one-bucket grid
// (every cell lookup scans all particles and filters by cell key) and the contact candidate
// lists of `cap` slots built from it, as the simulator builds them.
struct KernelScene {
  int32_t N = 0;
  int64_t B = 0;
  std::vector<Vec3d> x, v;
  std::vector<uint8_t> broken, slot_broken, new1, new2;  // broken: per bond; slot_broken: the same per slot
  std::vector<int32_t> off, nbr, bond, body, start, items, count, list;
  std::vector<double> len;
  std::vector<int64_t> key;
  std::vector<BodyParams> bodies;
  ContactParams cp{0.9, 15, 0.2, 0.3};
  double inv_cell = 0;

  explicit KernelScene(int32_t cap) {
    const Shape s = BoxShape({0.06, 0.06, 0.06});
    Shape t = s;
    t.size = {0.03, 0.06, 0.06};
    // The rigid block's face 0.6 spacings inside the dynamic block's: overlapping contacts.
    Model m = MakeModel({BodyDef{s, 0.01}, BodyDef{t, 0.01, {0.0455 - 0.006, 0, 0}, {0, 0, 0}, Motion::Rigid}},
                        {Soft(0.02)});
    N = m.num_particles();
    B = m.num_bonds();
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-1, 1);
    x = m.X;
    v.assign(size_t(N), {0, 0, 0});
    for (int32_t i = 0; i < m.bodies[0].count; ++i) x[size_t(i)] = x[size_t(i)] + 0.002 * Vec3d{u(rng), u(rng), u(rng)};
    broken.assign(size_t(B), 0);
    for (auto& b : broken) b = u(rng) > 0.6;
    // CSR over both directions, neighbours ascending (as Simulator::Create builds it).
    off.assign(size_t(N) + 1, 0);
    nbr.resize(size_t(2 * B));
    bond.resize(size_t(2 * B));
    len.resize(size_t(2 * B));
    for (auto e : m.bonds) off[size_t(e[0]) + 1]++, off[size_t(e[1]) + 1]++;
    for (int32_t i = 0; i < N; ++i) off[size_t(i) + 1] += off[size_t(i)];
    std::vector<int32_t> fill(off.begin(), off.end() - 1);
    for (int64_t b = 0; b < B; ++b)
      for (int side = 0; side < 2; ++side) {
        const int32_t a = m.bonds[size_t(b)][size_t(side)], o = m.bonds[size_t(b)][size_t(1 - side)];
        const int32_t k = fill[size_t(a)]++;
        nbr[size_t(k)] = o;
        bond[size_t(k)] = int32_t(b);
        len[size_t(k)] = Norm(m.X[size_t(o)] - m.X[size_t(a)]);
      }
    slot_broken.resize(size_t(2 * B));
    for (size_t k = 0; k < slot_broken.size(); ++k) slot_broken[k] = broken[size_t(bond[k])];
    // Cells as large as the lists' reach, (radius + skin) h.
    inv_cell = 1.0 / ((cp.radius + cp.skin) * 0.01);
    start = {0, N};
    items.resize(size_t(N));
    key.resize(size_t(N));
    for (int32_t i = 0; i < N; ++i) {
      items[size_t(i)] = i;
      uint32_t h = 0;
      GridCell(x[size_t(i)], inv_cell, 0, &key[size_t(i)], &h);
    }
    BodyParams bp;
    bp.c = 18.0 * 2e6 / (3.14159265358979323846 * std::pow(0.03015, 4));
    bp.s0 = 0.02;
    bp.volume = 1e-6;
    bp.mass = 1e-3;
    bp.spacing = 0.01;
    bp.delta = 0.03015;
    BodyParams rigid = bp;
    rigid.s0 = 0;
    rigid.motion = 1;
    bodies = {bp, rigid};
    body = m.body;
    new1.assign(size_t(B), 0);
    new2.assign(size_t(B), 0);
    count.resize(size_t(N));
    list.resize(size_t(N) * size_t(cap));
    for (int32_t i = 0; i < N; ++i)
      count[size_t(i)] = BuildContactList(i, x.data(), body.data(), bodies.data(), Grid(), cp, cap, list.data());
    cap_ = cap;
  }
  GridView Grid() const { return GridView{inv_cell, 0, start.data(), items.data(), key.data()}; }
  ForceArgs Args() {
    return ForceArgs{x.data(),     v.data(),     body.data(),
                     bodies.data(), BondCsr{off.data(), nbr.data(), bond.data(), len.data(), slot_broken.data()},
                     new1.data(),  Grid(),
                     ContactLists{cap_, count.data(), list.data(), x.data()},
                     cp,           nullptr,      0,
                     {0, -9.81, 0}, 0,           1e-6};
  }
  int32_t cap_ = 0;
};

// The CPU's one-pass lane order (ForceLanesInOrder) gives, bit for bit, what each CUDA lane
// computes (ForceLane), breaks and counts included, whether every candidate is stored or most
// are past the capacity (enumerated again from the grid); and both capacities give the same
// bits.
TEST(SimKernels, LanesInOrderEqualTheStridedLanes) {
  KernelScene full(64), tight(2);
  int32_t most = 0;
  for (auto c : full.count) most = std::max(most, c);
  ASSERT_LE(most, 64);
  ASSERT_GT(most, 2);  // the tight lists overflow
  ASSERT_EQ(full.count, tight.count);
  int64_t breaks = 0, contacts = 0;
  std::vector<Vec3d> sums;
  for (KernelScene* k : {&full, &tight}) {
    ForceArgs a = k->Args();
    for (int32_t i = 0; i < k->N; ++i) {
      Vec3d lanes[kLanes];
      int32_t nb = 0, ni = 0;
      a.broken_new = k->new1.data();
      ForceLanesInOrder(i, a, lanes, &nb, &ni);
      a.broken_new = k->new2.data();
      int32_t nb2 = 0, ni2 = 0;
      for (int32_t l = 0; l < kLanes; ++l) {
        int32_t b1 = 0, n1 = 0;
        const Vec3d f = ForceLane(i, l, a, &b1, &n1);
        ASSERT_EQ(std::memcmp(&f, &lanes[l], sizeof f), 0) << "particle " << i << " lane " << l << " cap " << k->cap_;
        nb2 += b1;
        ni2 += n1;
      }
      EXPECT_EQ(nb, nb2) << i;
      EXPECT_EQ(ni, ni2) << i;
      breaks += nb;
      const Vec3d f = LaneTreeSum(lanes);
      if (k == &full) {
        sums.push_back(f);
        for (int32_t c = 0; c < 27; ++c) {
          const Vec3d cf = ContactForceCell(i, c, a.x, a.body, a.bodies, a.csr, a.grid, a.cp);
          contacts += Dot(cf, cf) > 0;
        }
      } else {
        ASSERT_EQ(std::memcmp(&f, &sums[size_t(i)], sizeof f), 0) << "particle " << i;
      }
    }
    EXPECT_EQ(k->new1, k->new2);
  }
  EXPECT_GT(breaks, 0);    // some bonds were past s0
  EXPECT_GT(contacts, 0);  // and some contacts were active
}

// The candidate lists' contact force equals the direct 27-cell search's (ContactForceCell, the
// search the lists replace) on fragments and two bodies in contact: the same pairs in contact
// for every particle and the same force up to the summation order.
TEST(SimKernels, CandidateListContactsEqualTheCellSearch) {
  KernelScene k(8);
  ForceArgs a = k.Args();
  int64_t pairs = 0, cross = 0;
  for (int32_t i = 0; i < k.N; ++i) {
    const int32_t bi = k.body[size_t(i)];
    const BodyParams pi = k.bodies[size_t(bi)];
    if (pi.motion == 2) continue;
    // Pairs in contact (a non-zero term) and the force: through the lists, then cell by cell.
    std::vector<int32_t> by_list, by_cell;
    Vec3d fl{0, 0, 0}, fc{0, 0, 0};
    double scale = 0;
    ForEachListedContact(i, a, [&](int32_t j) {
      Vec3d t{0, 0, 0};
      AddContact(i, j, k.x[size_t(i)], bi, pi, a.x, a.body, a.bodies, a.csr, a.cp, &t);
      if (Dot(t, t) > 0) by_list.push_back(j);
      fl = fl + t;
      scale += Norm(t);
    });
    for (int32_t c = 0; c < 27; ++c) {
      fc = fc + ContactForceCell(i, c, a.x, a.body, a.bodies, a.csr, a.grid, a.cp);
      ForEachContactInCell(i, c, a.x, a.body, a.bodies, a.grid, a.cp.radius, [&](int32_t j) {
        Vec3d t{0, 0, 0};
        AddContact(i, j, k.x[size_t(i)], bi, pi, a.x, a.body, a.bodies, a.csr, a.cp, &t);
        if (Dot(t, t) > 0) by_cell.push_back(j);
      });
    }
    std::sort(by_list.begin(), by_list.end());
    std::sort(by_cell.begin(), by_cell.end());
    ASSERT_EQ(by_list, by_cell) << "particle " << i;
    EXPECT_LE(Norm(fl - fc), 1e-12 * scale) << "particle " << i;
    pairs += int64_t(by_list.size());
    for (int32_t j : by_list) cross += k.body[size_t(j)] != bi;
  }
  EXPECT_GT(pairs, 100);  // fragments in contact
  EXPECT_GT(cross, 10);   // and the two bodies
}

// Every pair closer than the contact distance that the force must see (not the same rigid
// body, not joined by an intact bond) is among the candidates of the last list build, after
// every step of a rigid ball breaking a slab (brute force over all pairs); the lists were
// rebuilt on the way, but not every step (the default skin).
TEST(SimContactLists, ListsHoldEveryContactPairThroughAnImpact) {
  const Shape slab = BoxShape({0.1, 0.03, 0.1});
  const Shape ball = SphereShape(0.025);
  Material steel = Soft(1);
  steel.density = 8000;
  BodyDef a{slab, 0.01};
  BodyDef b{ball, 0.01, {0, 0.045, 0}, {0, -10, 0}, Motion::Rigid, 1};
  SimParams p;
  p.backend = BackendChoice::Cpu;
  p.fps = 500;
  p.gravity = {0, 0, 0};
  auto sim = Simulator::Create(MakeModel({a, b}, {Soft(0.003), steel}), p);
  ASSERT_TRUE(sim.ok()) << sim.status();
  Simulator& s = **sim;
  const Model& m = s.model();
  const int32_t N = m.num_particles();
  // Intact-bond lookup: bonds are sorted (lo, hi).
  auto intact = [&](int32_t i, int32_t j) {
    const std::array<int32_t, 2> e{std::min(i, j), std::max(i, j)};
    auto it = std::lower_bound(m.bonds.begin(), m.bonds.end(), e);
    return it != m.bonds.end() && *it == e && !s.broken()[size_t(it - m.bonds.begin())];
  };
  const double rc = p.contact_radius * 0.01;
  int64_t checked = 0, cross = 0;
  const int steps = 4 * s.substeps();
  for (int k = 0; k < steps; ++k) {
    s.Step();
    const auto& x = s.positions();
    std::vector<std::vector<int32_t>> cand(static_cast<size_t>(N));
    for (int32_t i = 0; i < N; ++i) {
      cand[size_t(i)] = s.ContactCandidates(i);
      std::sort(cand[size_t(i)].begin(), cand[size_t(i)].end());
    }
    for (int32_t i = 0; i < N; ++i)
      for (int32_t j = i + 1; j < N; ++j) {
        const Vec3d d = x[size_t(i)] - x[size_t(j)];
        if (Dot(d, d) >= rc * rc) continue;
        const bool same = m.body[size_t(i)] == m.body[size_t(j)];
        if (same && (m.body[size_t(i)] == 1 || intact(i, j))) continue;
        ++checked;
        cross += !same;
        ASSERT_TRUE(std::binary_search(cand[size_t(i)].begin(), cand[size_t(i)].end(), j))
            << "step " << k + 1 << ": pair " << i << "-" << j << " in contact but not a candidate of " << i;
        ASSERT_TRUE(std::binary_search(cand[size_t(j)].begin(), cand[size_t(j)].end(), i))
            << "step " << k + 1 << ": pair " << i << "-" << j << " in contact but not a candidate of " << j;
      }
  }
  std::cout << steps << " steps: " << s.contact_list_builds() << " list builds, " << checked << " contact pairs checked ("
            << cross << " ball-slab), " << s.num_broken() << " bonds broken\n";
  EXPECT_GT(s.num_broken(), 0);
  EXPECT_GT(cross, 0);  // the ball touched the slab
  EXPECT_GT(checked, cross);  // and fragments touched each other
  EXPECT_GT(s.contact_list_builds(), 2);
  EXPECT_LT(s.contact_list_builds(), steps / 2);
}

// Two lone particles 1.25 h apart (beyond the lists' reach with a skin of 0.3 h,
// (0.9 + 0.3) h) on the x axis, at velocities va and vb along it, stepped at dt = 0.1 ms on
// the CPU.
std::unique_ptr<Simulator> TwoParticles(double va, double vb) {
  const double h = 0.01;
  Model m;
  m.materials = {Soft()};
  for (int b = 0; b < 2; ++b) {
    BodyInfo info;
    info.name = b == 0 ? "a" : "b";
    info.first = b;
    info.count = 1;
    info.spacing = h;
    info.horizon = 3.015 * h;
    m.bodies.push_back(info);
  }
  m.X = {{0, 0, 0}, {1.25 * h, 0, 0}};
  m.v0 = {{va, 0, 0}, {vb, 0, 0}};
  m.body = {0, 1};
  SimParams p;
  p.backend = BackendChoice::Cpu;
  p.fps = 1e4;
  p.substeps = 1;
  p.gravity = {0, 0, 0};
  p.contact_skin = 0.3;
  auto sim = Simulator::Create(std::move(m), p);
  EXPECT_TRUE(sim.ok()) << sim.status();
  return sim.ok() ? std::move(sim).value() : nullptr;
}

// a moves towards b at 0.7 m/s. The lists are rebuilt exactly in the first step a has moved
// past half the skin, 0.15 h (not before, not later); that build lists b for a (now within
// contact distance + skin), and the contact that follows pushes b.
TEST(SimContactLists, RebuiltOnceAParticleMovesPastHalfTheSkin) {
  auto sim = TwoParticles(0.7, 0);
  ASSERT_TRUE(sim);
  Simulator& s = *sim;
  ASSERT_EQ(s.params().contact_skin, 0.3);
  ASSERT_EQ(s.contact_list_builds(), 1);  // at creation
  EXPECT_TRUE(s.ContactCandidates(0).empty());
  const double half_skin = 0.5 * 0.3 * 0.01;
  int first_build = -1;
  for (int k = 1; k <= 80; ++k) {
    const int64_t before = s.contact_list_builds();
    const double x_before = s.positions()[0].x;  // a moves freely until it touches b
    s.Step();
    if (first_build >= 0) continue;
    const bool past = s.positions()[0].x > half_skin;
    EXPECT_EQ(s.contact_list_builds(), before + (past ? 1 : 0)) << "step " << k << ", a at " << s.positions()[0].x;
    if (past) {
      first_build = k;
      EXPECT_LE(x_before, half_skin);
      EXPECT_EQ(s.ContactCandidates(0), std::vector<int32_t>{1});
      EXPECT_EQ(s.ContactCandidates(1), std::vector<int32_t>{0});
    } else {
      EXPECT_TRUE(s.ContactCandidates(0).empty()) << "step " << k;
    }
  }
  EXPECT_EQ(first_build, 22);  // 22 x 0.07 mm > 1.5 mm > 21 x 0.07 mm
  // b was pushed (the contact starts once a is within 0.9 h, about step 51), and the lists
  // were rebuilt about every 21 steps of a's travel, not every step.
  EXPECT_GT(s.velocities()[1].x, 0);
  EXPECT_GE(s.contact_list_builds(), 4);
  EXPECT_LE(s.contact_list_builds(), 8);
}

// a and b close head on at 0.7 m/s each, so their distance shrinks by the whole skin between
// two builds: whenever they are within the contact distance, each lists the other (a rebuild
// only once a particle has moved a whole skin would miss them), and they bounce apart.
TEST(SimContactLists, HeadOnPairIsListedWheneverInContact) {
  auto sim = TwoParticles(0.7, -0.7);
  ASSERT_TRUE(sim);
  Simulator& s = *sim;
  const double rc = 0.9 * 0.01;
  int in_contact = 0;
  for (int k = 1; k <= 60; ++k) {
    s.Step();
    if (s.positions()[1].x - s.positions()[0].x >= rc) continue;
    ++in_contact;
    ASSERT_EQ(s.ContactCandidates(0), std::vector<int32_t>{1}) << "step " << k;
    ASSERT_EQ(s.ContactCandidates(1), std::vector<int32_t>{0}) << "step " << k;
  }
  EXPECT_GT(in_contact, 0);
  EXPECT_LT(s.velocities()[0].x, 0);  // bounced
  EXPECT_GT(s.velocities()[1].x, 0);
}

// The capacity of the lists changes nothing: a tiny one (most candidates past it, enumerated
// again from the grid every step) gives the automatic one's bits.
TEST(SimContactLists, CapacityDoesNotChangeTheResult) {
  std::vector<Vec3d> x[2];
  int64_t builds[2] = {0, 0};
  std::vector<int32_t> broken[2];
  for (int k = 0; k < 2; ++k) {
    SimParams p;
    p.backend = BackendChoice::Cpu;
    p.fps = 500;
    p.damping = 2;
    p.colliders.push_back(Collider{});
    p.contact_list_capacity = k == 0 ? 0 : 1;
    auto sim = Simulator::Create(ComparisonModel(), p);
    ASSERT_TRUE(sim.ok()) << sim.status();
    for (int f = 0; f < 2; ++f) {
      ASSERT_TRUE((*sim)->StepFrame().ok());
      broken[k].insert(broken[k].end(), (*sim)->broken_bonds_last_frame().begin(),
                       (*sim)->broken_bonds_last_frame().end());
    }
    if (k == 0) {
      EXPECT_GT((*sim)->contact_list_capacity(), 1);
    } else {
      EXPECT_EQ((*sim)->contact_list_capacity(), 1);
    }
    x[k] = (*sim)->positions();
    builds[k] = (*sim)->contact_list_builds();
  }
  EXPECT_GT(broken[0].size(), 0u);
  EXPECT_EQ(broken[0], broken[1]);
  EXPECT_EQ(builds[0], builds[1]);
  ASSERT_EQ(x[0].size(), x[1].size());
  EXPECT_EQ(std::memcmp(x[0].data(), x[1].data(), x[0].size() * sizeof(Vec3d)), 0);
}

}  // namespace
}  // namespace shardmesh::sim
