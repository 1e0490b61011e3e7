// Every backend gives the CPU's answer (issue 4): the same triangles over the same vertex ids
// (documented order), the same owners, and positions / normals within 1e-5 of the scene size.
// TEST_P over the devices present: the CPU instantiation always runs (it checks the harness:
// two independent CPU sessions agree, and Extractor::Create's backend choice); the CUDA one
// only where a GPU is present.
#include "ExtractTestUtil.h"
#include "core/extract/Backend.h"
#include "core/extract/CudaSession.h"
#include "core/extract/ExtractorCUDA.h"
#include "core/mesh/Build.h"
#include "tests/common/TestPaths.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

namespace shardmesh::testing {
namespace {

std::vector<Device> DevicesPresent() {
  std::vector<Device> d{Device::Cpu};
  if (CudaDeviceCount() > 0) d.push_back(Device::Cuda);
  return d;
}

std::unique_ptr<Extractor> Make(std::shared_ptr<const RestMesh> m, TransformMethod method, F3Set set, Device d) {
  ExtractOptions o;
  o.method = method;
  o.f3 = set;
  o.backend = d == Device::Cuda ? BackendChoice::Cuda : BackendChoice::Cpu;
  auto ex = Extractor::Create(std::move(m), o);
  EXPECT_TRUE(ex.ok()) << ex.status();
  if (!ex.ok()) return nullptr;
  EXPECT_EQ((*ex)->device(), d);
  return std::move(ex).value();
}

double SceneSize(const RestMesh& m) {
  Vec3d lo = m.X[0], hi = m.X[0];
  for (const Vec3d& p : m.X)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p[k]);
      hi[k] = std::max(hi[k], p[k]);
    }
  return Norm(hi - lo);
}

// Compares two surfaces: exact topology, positions and normals within tol.
void ExpectSame(const Surface& ref, const Surface& got, double tol, const std::string& what) {
  ASSERT_EQ(ref.num_vertices(), got.num_vertices()) << what;
  ASSERT_EQ(ref.num_triangles(), got.num_triangles()) << what;
  EXPECT_EQ(ref.topology_version == 0, got.topology_version == 0) << what;
  EXPECT_TRUE(ref.indices == got.indices) << what << ": triangles differ";
  EXPECT_TRUE(ref.interior == got.interior) << what << ": interior flags differ";
  EXPECT_TRUE(ref.owner == got.owner) << what << ": owners differ";
  EXPECT_TRUE(ref.piece == got.piece) << what << ": pieces differ";
  double ep = 0, en = 0, er = 0;
  for (size_t k = 0; k < ref.positions.size(); ++k) {
    ep = std::max(ep, double(std::abs(ref.positions[k] - got.positions[k])));
    en = std::max(en, double(std::abs(ref.normals[k] - got.normals[k])));
    er = std::max(er, double(std::abs(ref.rest[k] - got.rest[k])));
  }
  EXPECT_LE(ep, tol) << what << ": positions";
  EXPECT_LE(er, tol) << what << ": rest points";
  EXPECT_LE(en, 1e-4) << what << ": normals";
}

// Feeds one frame to both and compares their surfaces.
void FeedBoth(Extractor& ref, Extractor& dev, const std::vector<float>& x, const std::vector<int32_t>& broken,
              double tol, const std::string& what) {
  ASSERT_TRUE(ref.Feed(x.data(), x.size(), broken).ok()) << what;
  ASSERT_TRUE(dev.Feed(x.data(), x.size(), broken).ok()) << what;
  ExpectSame(ref.surface(), dev.surface(), tol, what);
}

// Runs body(method, cpu, device) for the per-particle and per-component methods, each on a
// fresh CPU extractor and a fresh one on device d.
template <class Body>
void ForBothMethods(const std::shared_ptr<RestMesh>& mesh, Device d, Body body) {
  for (TransformMethod method : {TransformMethod::PerParticle, TransformMethod::PerComponent}) {
    auto ref = Make(mesh, method, F3Set::Six, Device::Cpu);
    auto dev = Make(mesh, method, F3Set::Six, d);
    ASSERT_TRUE(ref && dev);
    body(method, *ref, *dev);
  }
}


struct Case {
  TransformMethod method;
  F3Set set;
};
const Case kCases[] = {{TransformMethod::PerParticle, F3Set::Six},   {TransformMethod::PerParticle, F3Set::Three},
                       {TransformMethod::PerComponent, F3Set::Six},  {TransformMethod::PerComponent, F3Set::Three},
                       {TransformMethod::TranslationOnly, F3Set::Six}, {TransformMethod::TranslationOnly, F3Set::Three}};

std::string Name(const Case& c) {
  return std::string(TransformMethodName(c.method)) + (c.set == F3Set::Six ? "/F3-six" : "/F3-three");
}

class DeviceTest : public ::testing::TestWithParam<Device> {};

// Runs a scene through the CPU reference and the device under test, frame by frame.
void RunScene(const SyntheticScene& sc, Device d, int max_frames) {
  const double tol = 1e-5 * SceneSize(*sc.mesh);
  for (const Case& c : kCases) {
    auto ref = Make(sc.mesh, c.method, c.set, Device::Cpu);
    auto dev = Make(sc.mesh, c.method, c.set, d);
    ASSERT_TRUE(ref && dev);
    ExpectSame(ref->surface(), dev->surface(), tol, sc.name + " " + Name(c) + " before frame 0");
    std::vector<float> x;
    std::vector<int32_t> broken;
    for (int k = 0; k < std::min(sc.num_frames, max_frames); ++k) {
      sc.frame(k, x, broken);
      ASSERT_TRUE(ref->Feed(x.data(), x.size(), broken).ok());
      ASSERT_TRUE(dev->Feed(x.data(), x.size(), broken).ok());
      EXPECT_EQ(ref->last_stats().tets_rederived, dev->last_stats().tets_rederived) << "frame " << k;
      ExpectSame(ref->surface(), dev->surface(), tol, sc.name + " " + Name(c) + " frame " + std::to_string(k));
    }
  }
}

TEST_P(DeviceTest, FragmentedBlockMatchesCpu) {
  auto sc = FragmentedBlock(6, 5, 4, 3);
  ASSERT_TRUE(sc.ok()) << sc.status();
  RunScene(*sc, GetParam(), 4);
}

// Break inference on the device (FeedInference) finds the CPU's bonds in every frame, and
// per particle the surfaces are the CPU's bit for bit (the same criterion, the same body, no
// FMA contraction; docs/design.md, "Determinism"). The fragments' bonds are never listed:
// the inference alone must find them.
TEST_P(DeviceTest, BreakInferenceMatchesCpu) {
  auto sc = FragmentedBlock(8, 6, 6, 5);
  ASSERT_TRUE(sc.ok()) << sc.status();
  auto ref = Make(sc->mesh, TransformMethod::PerParticle, F3Set::Six, Device::Cpu);
  auto dev = Make(sc->mesh, TransformMethod::PerParticle, F3Set::Six, GetParam());
  ASSERT_TRUE(ref && dev);
  std::vector<float> x;
  std::vector<int32_t> listed;
  int64_t found_total = 0;
  for (int k = 0; k < sc->num_frames; ++k) {
    sc->frame(k, x, listed);
    std::vector<int32_t> a, b;
    ASSERT_TRUE(ref->Feed(x.data(), x.size(), {}, {0.05, &a}).ok());
    ASSERT_TRUE(dev->Feed(x.data(), x.size(), {}, {0.05, &b}).ok());
    EXPECT_EQ(a, b) << "frame " << k << ": inferred bonds";
    EXPECT_TRUE(std::is_sorted(b.begin(), b.end()));
    found_total += int64_t(b.size());
    const Surface &r = ref->surface(), &g = dev->surface();
    const std::string what = "frame " + std::to_string(k);
    EXPECT_EQ(r.indices, g.indices) << what;
    EXPECT_EQ(r.owner, g.owner) << what;
    EXPECT_EQ(r.rest, g.rest) << what;
    EXPECT_EQ(r.normals, g.normals) << what;
    EXPECT_EQ(r.positions, g.positions) << what;
  }
  EXPECT_GT(found_total, 100) << "the fragments part: the inference has bonds to find";
  std::vector<int32_t> none;
  EXPECT_EQ(dev->Feed(x.data(), x.size(), {}, {-1, &none}).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(dev->Feed(x.data(), x.size(), {}, {NAN, &none}).code(), absl::StatusCode::kInvalidArgument);
}

TEST_P(DeviceTest, HingedSceneMatchesCpu) {
  auto sc = HingedScene(4, 4, 1.0);
  ASSERT_TRUE(sc.ok()) << sc.status();
  RunScene(*sc, GetParam(), 4);
}

// Random lattices, random breaks over several frames, random rigid-ish motion.
TEST_P(DeviceTest, RandomMeshesRandomBreaksMatchCpu) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    auto m = BlockLattice(5, 4, 3, 0.2, 0.25, seed);
    ASSERT_TRUE(m.ok()) << m.status();
    auto mesh = std::make_shared<RestMesh>(std::move(m).value());
    const double tol = 1e-5 * SceneSize(*mesh);
    std::mt19937 rng(seed);
    std::normal_distribution<float> noise(0.f, 0.01f);
    for (const Case& c : kCases) {
      auto ref = Make(mesh, c.method, c.set, Device::Cpu);
      auto dev = Make(mesh, c.method, c.set, GetParam());
      ASSERT_TRUE(ref && dev);
      for (int k = 0; k < 4; ++k) {
        std::vector<float> x = RestPositions(*mesh);
        for (float& v : x) v += noise(rng);
        const auto broken = RandomBonds(*mesh, 0.05 * (k + 1), seed * 31 + uint32_t(k));
        ASSERT_TRUE(ref->Feed(x.data(), x.size(), broken).ok());
        ASSERT_TRUE(dev->Feed(x.data(), x.size(), broken).ok());
        ExpectSame(ref->surface(), dev->surface(), tol, "seed " + std::to_string(seed) + " " + Name(c) + " frame " + std::to_string(k));
      }
    }
  }
}

// A bigger block (stand-in for the armadillo) with a planar fracture pattern plus scatter.
TEST_P(DeviceTest, BigBlockWithFracturePatternMatchesCpu) {
  auto m = BlockLattice(16, 16, 16, 1.0 / 16, 0.2, 9);
  ASSERT_TRUE(m.ok()) << m.status();
  auto mesh = std::make_shared<RestMesh>(std::move(m).value());
  std::vector<int32_t> cut;
  for (int32_t b = 0; b < mesh->num_bonds(); ++b) {
    const Vec3d a = mesh->X[mesh->bonds[b][0]], c = mesh->X[mesh->bonds[b][1]];
    if ((a.x - 0.5) * (c.x - 0.5) < 0 || (a.y + a.z - 1.0) * (c.y + c.z - 1.0) < 0) cut.push_back(b);
  }
  const auto scatter = RandomBonds(*mesh, 0.02, 5);
  const double tol = 1e-5 * SceneSize(*mesh);
  ForBothMethods(mesh, GetParam(), [&](TransformMethod method, Extractor& ref, Extractor& dev) {
    std::vector<float> x = RestPositions(*mesh);
    for (size_t i = 0; i < x.size(); i += 3) x[i] += x[i] > 0.5f ? 0.1f : 0.f;  // open the cut
    FeedBoth(ref, dev, x, cut, tol, std::string("big block cut ") + TransformMethodName(method));
    FeedBoth(ref, dev, x, scatter, tol, std::string("big block scatter ") + TransformMethodName(method));
    EXPECT_GT(dev.surface().num_triangles(), 0u);
  });
}

// The armadillo (CGAL's sample, extracted at configure time) filled with about 12k particles,
// with a fracture pattern: two cuts (the head off, the body split front to back) plus 3% of
// the bonds broken at random; the cut-off parts move rigidly, then everything rotates.
TEST_P(DeviceTest, ArmadilloWithAFracturePatternMatchesCpu) {
  auto surf = ReadClosedSurface(TestAsset("armadillo.off"));
  ASSERT_TRUE(surf.ok()) << "the armadillo asset (libcgal-demo, see README): " << surf.status();
  LatticeOptions lo;
  lo.spacing = std::cbrt(SurfaceVolume(*surf) / 12000.0);
  auto m = BuildFromSurface(*surf, lo);
  ASSERT_TRUE(m.ok()) << m.status();
  auto mesh = std::make_shared<RestMesh>(std::move(m).value());
  Vec3d lo_b = mesh->X[0], hi_b = mesh->X[0];
  for (const Vec3d& p : mesh->X)
    for (int k = 0; k < 3; ++k) lo_b[k] = std::min(lo_b[k], p[k]), hi_b[k] = std::max(hi_b[k], p[k]);
  const Vec3d c = 0.5 * (lo_b + hi_b), ext = hi_b - lo_b;
  const double head_y = lo_b.y + 0.75 * ext.y;  // the tallest axis of the sample is y
  auto side = [&](const Vec3d& p) { return (p.y > head_y ? 2 : 0) + (p.z > c.z ? 1 : 0); };
  std::vector<int32_t> cut;
  for (int32_t b = 0; b < mesh->num_bonds(); ++b)
    if (side(mesh->X[mesh->bonds[b][0]]) != side(mesh->X[mesh->bonds[b][1]])) cut.push_back(b);
  ASSERT_FALSE(cut.empty());
  const auto scatter = RandomBonds(*mesh, 0.03, 11);
  const double tol = 1e-5 * SceneSize(*mesh);
  ForBothMethods(mesh, GetParam(), [&](TransformMethod method, Extractor& ref, Extractor& dev) {
    for (int k = 0; k < 3; ++k) {
      std::vector<float> x = RestPositions(*mesh);
      const double a = 0.3 * k;
      for (int32_t i = 0; i < mesh->num_particles(); ++i) {
        const int sd = side(mesh->X[i]);
        Vec3d p = mesh->X[i] - c;
        p = p + double(k) * 0.05 * ext.y * Vec3d{0, (sd & 2) ? 1.0 : 0.0, (sd & 1) ? 1.0 : -1.0};
        const Vec3d q{std::cos(a) * p.x - std::sin(a) * p.z, p.y, std::sin(a) * p.x + std::cos(a) * p.z};
        for (int d = 0; d < 3; ++d) x[3 * size_t(i) + d] = float(q[d] + c[d]);
      }
      const std::vector<int32_t> broken = k == 0 ? std::vector<int32_t>{} : (k == 1 ? cut : scatter);
      FeedBoth(ref, dev, x, broken, tol,
               std::string("armadillo frame ") + std::to_string(k) + " " + TransformMethodName(method));
    }
    const auto& in = ref.surface().interior;
    EXPECT_GT(std::count(in.begin(), in.end(), uint8_t(1)), 1000) << "the cuts make crack surfaces";
  });
}

// Save on the device, restore into a fresh session: the same numbering as the CPU.
TEST_P(DeviceTest, SaveRestoreKeepsNumbering) {
  auto m = BlockLattice(4, 4, 4, 0.25, 0.2, 4);
  ASSERT_TRUE(m.ok());
  auto mesh = std::make_shared<RestMesh>(std::move(m).value());
  auto dev = Make(mesh, TransformMethod::PerParticle, F3Set::Six, GetParam());
  auto ref = Make(mesh, TransformMethod::PerParticle, F3Set::Six, Device::Cpu);
  std::vector<float> x = RestPositions(*mesh);
  const auto broken = RandomBonds(*mesh, 0.2, 8);
  ASSERT_TRUE(dev->Feed(x.data(), x.size(), broken).ok());
  ASSERT_TRUE(ref->Feed(x.data(), x.size(), broken).ok());
  const Extractor::State s = dev->SaveState();
  EXPECT_EQ(s.vertex_keys, ref->SaveState().vertex_keys);
  auto dev2 = Make(mesh, TransformMethod::PerParticle, F3Set::Six, GetParam());
  ASSERT_TRUE(dev2->RestoreState(s).ok());
  ASSERT_TRUE(dev2->Feed(x.data(), x.size(), {}).ok());
  ExpectSame(ref->surface(), dev2->surface(), 1e-5, "restored");
}

TEST_P(DeviceTest, BadFrameIsRejectedAndChangesNothing) {
  auto m = BlockLattice(3, 3, 3, 0.3, 0.2, 2);
  ASSERT_TRUE(m.ok());
  auto mesh = std::make_shared<RestMesh>(std::move(m).value());
  auto dev = Make(mesh, TransformMethod::PerParticle, F3Set::Six, GetParam());
  std::vector<float> x = RestPositions(*mesh);
  x[7] = std::nanf("");
  const Status s = dev->Feed(x.data(), x.size(), {0});
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(s.message()).find("particle 2"), std::string::npos) << s;
  EXPECT_EQ(dev->surface().frame, 0);
  EXPECT_EQ(dev->Feed(x.data(), x.size() - 1, {}).code(), absl::StatusCode::kInvalidArgument);
}

INSTANTIATE_TEST_SUITE_P(Devices, DeviceTest, ::testing::ValuesIn(DevicesPresent()),
                         [](const ::testing::TestParamInfo<Device>& i) { return std::string(DeviceName(i.param)); });

TEST(BackendChoice, AutoAndExplicit) {
  std::string why;
  auto cpu = ChooseDevice(BackendChoice::Cpu, &why);
  ASSERT_TRUE(cpu.ok());
  EXPECT_EQ(*cpu, Device::Cpu);
  auto aut = ChooseDevice(BackendChoice::Auto, &why);
  ASSERT_TRUE(aut.ok());
  EXPECT_EQ(*aut, CudaDeviceCount() > 0 ? Device::Cuda : Device::Cpu) << why;
  auto cu = ChooseDevice(BackendChoice::Cuda, &why);
  if (CudaDeviceCount() > 0) {
    EXPECT_TRUE(cu.ok());
  } else {
    EXPECT_EQ(cu.status().code(), absl::StatusCode::kFailedPrecondition);
    auto m = BlockLattice(2, 2, 2, 0.5, 0.1, 1);
    ASSERT_TRUE(m.ok());
    ExtractOptions o;
    o.backend = BackendChoice::Cuda;
    EXPECT_EQ(Extractor::Create(std::make_shared<RestMesh>(std::move(m).value()), o).status().code(),
              absl::StatusCode::kFailedPrecondition);
  }
}

// A full re-derive on the device (cuda::Session::RederiveAll, which the benchmark times and
// which writes every run in emitter order with no compaction) leaves the surface the
// incremental steps built: the same triangles in the documented order, the normals recomputed
// from scratch; incremental steps after it still match the CPU.
TEST(CudaBackend, FullRederiveKeepsTheSurface) {
#ifndef SHARDMESH_HAVE_CUDA
  GTEST_SKIP() << "this build has no CUDA";  // cuda::Session's members exist only in a CUDA build
#else
  if (CudaDeviceCount() == 0) GTEST_SKIP() << "no CUDA device";
  auto m = BlockLattice(10, 9, 8, 0.1, 0.2, 6);
  ASSERT_TRUE(m.ok()) << m.status();
  auto mesh = std::make_shared<RestMesh>(std::move(m).value());
  auto ref = Make(mesh, TransformMethod::PerParticle, F3Set::Six, Device::Cpu);
  auto dev = Make(mesh, TransformMethod::PerParticle, F3Set::Six, Device::Cuda);
  ASSERT_TRUE(ref && dev);
  const double tol = 1e-5 * SceneSize(*mesh);
  const std::vector<float> x = RestPositions(*mesh);
  std::vector<int32_t> bonds(size_t(mesh->num_bonds()));
  for (size_t b = 0; b < bonds.size(); ++b) bonds[b] = int32_t(b);
  std::shuffle(bonds.begin(), bonds.end(), std::mt19937(7));
  auto slice = [&](double from, double to) {
    return std::vector<int32_t>(bonds.begin() + int64_t(from * double(bonds.size())),
                                bonds.begin() + int64_t(to * double(bonds.size())));
  };
  FeedBoth(*ref, *dev, x, slice(0, 0.10), tol, "10% broken");
  cuda::Session* s = CudaSessionOf(*dev);
  ASSERT_NE(s, nullptr);
  const int64_t nem = std::count(mesh->face_boundary.begin(), mesh->face_boundary.end(), uint8_t(1)) + mesh->num_tets();
  for (int k = 0; k < 2; ++k) {  // twice: the second starts from a pool the first wrote in order
    int64_t r = 0;
    ASSERT_EQ(s->RederiveAll(&r), cuda::kOk) << s->error();
    EXPECT_EQ(r, nem);
    FeedBoth(*ref, *dev, x, {}, tol, "after a full re-derive " + std::to_string(k));
  }
  FeedBoth(*ref, *dev, x, slice(0.10, 0.11), tol, "then 1% more");
  int64_t r = 0;
  ASSERT_EQ(s->RederiveAll(&r), cuda::kOk) << s->error();
  FeedBoth(*ref, *dev, x, slice(0.11, 0.12), tol, "a full re-derive, then 1% more");
#endif
}

TEST(CudaBackend, DeviceMemoryIsReportedAndBounded) {
  if (CudaDeviceCount() == 0) GTEST_SKIP() << "no CUDA device";
  auto m = BlockLattice(6, 6, 6, 1.0 / 6, 0.2, 3);
  ASSERT_TRUE(m.ok());
  auto mesh = std::make_shared<RestMesh>(std::move(m).value());
  ExtractOptions o;
  auto ex = CreateCudaExtractor(mesh, o);
  ASSERT_TRUE(ex.ok()) << ex.status();
  EXPECT_GT(CudaDeviceBytes(**ex), size_t(mesh->num_tets()) * 16);
  auto small = CreateCudaExtractor(mesh, o, 4096);
  EXPECT_EQ(small.status().code(), absl::StatusCode::kResourceExhausted) << small.status();
}

}  // namespace
}  // namespace shardmesh::testing
