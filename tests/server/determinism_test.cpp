// Same input, same bytes (docs/design.md, "Determinism"). A positions-only LAMMPS dump of a
// perfect lattice (every cube's eight corners cospherical: the most degenerate Delaunay
// input) whose three pieces part, turn and slide, replayed with breaks inferred:
// - `shardmesh replay` with 1, 2 and 16 threads (OpenMP and TBB) writes files with the same
//   SHA-256, in every format;
// - through the service, the CPU and the CUDA backends serve the same arrays bit for bit and
//   `shardmesh replay --backend cuda` writes the CPU's bytes (where a GPU is present);
// - a session restored from its state dir goes on with the bytes of an uninterrupted run.
#include "ReplayTestUtil.h"
#include "core/extract/Backend.h"
#include "core/io/FrameSource.h"
#include "core/io/lammps_dump/LammpsTestUtil.h"
#include "tests/common/TempDir.h"

#include <gmock/gmock.h>
#include <openssl/evp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace shardmesh::testing {
namespace {

namespace fs = std::filesystem;
constexpr double kStretch = 0.05;

// 24 x 14 x 12 lattice nodes (spacing 1, no jitter), ids scattered. Pieces: x < 8 drifts
// away along -x; x >= 16 turns about z and rises; the middle slides along y (shear across
// both cuts) from frame 2 on.
std::string LatticeDumpText() {
  std::vector<Vec3d> X;
  for (int k = 0; k < 12; ++k)
    for (int j = 0; j < 14; ++j)
      for (int i = 0; i < 24; ++i) X.push_back(Vec3d{double(i), double(j), double(k)});
  std::vector<int64_t> ids;
  for (size_t p = 0; p < X.size(); ++p) ids.push_back(int64_t((p * 7919) % X.size()) * 3 + 1);
  std::vector<DumpFrame> frames;
  for (int f = 0; f < 7; ++f) {
    DumpFrame fr;
    fr.timestep = 100 * f;
    const double s = std::max(0, f - 1);  // motion starts at frame 2
    const double a = 0.08 * s, c = std::cos(a), sn = std::sin(a);
    for (const Vec3d& p : X) {
      Vec3d x = p;
      if (p.x < 8) {
        x.x -= 0.4 * s;
      } else if (p.x >= 16) {
        const double dx = p.x - 20, dy = p.y - 6.5;
        x = Vec3d{20 + c * dx - sn * dy + 0.3 * s, 6.5 + sn * dx + c * dy, p.z + 0.2 * s};
      } else {
        x.y += 0.35 * s;
      }
      fr.x.push_back(x);
    }
    frames.push_back(fr);
  }
  return DumpText(frames, ids, {"id", "type", "x", "y", "z"}, 6);
}

std::string Sha256(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string data = ss.str();
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EXPECT_EQ(EVP_Digest(data.data(), data.size(), md, &len, EVP_sha256(), nullptr), 1);
  std::string hex;
  char b[3];
  for (unsigned i = 0; i < len; ++i) {
    std::snprintf(b, sizeof b, "%02x", md[i]);
    hex += b;
  }
  return hex;
}

// File name (relative to dir) -> SHA-256, for every file under dir.
std::map<std::string, std::string> HashTree(const std::string& dir) {
  std::map<std::string, std::string> h;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) h[fs::relative(e.path(), dir).string()] = Sha256(e.path().string());
  return h;
}

bool HaveGpu() { return CudaDeviceCount() > 0; }

TEST(Determinism, ReplayWritesTheSameBytesForAnyThreadCount) {
  TempDir t("determinism_threads");
  WriteText(t / "lattice.dump", LatticeDumpText());
  for (const char* format : {"ply", "obj", "glb", "vtp"}) {
    std::map<std::string, std::string> first;
    for (int threads : {1, 2, 16}) {
      const std::string out = t / (std::string(format) + std::to_string(threads));
      std::string log;
      ASSERT_EQ(RunCli("--threads " + std::to_string(threads) + " replay " + t / "lattice.dump" +
                           " --in-process --backend cpu -q --break-stretch " + std::to_string(kStretch) +
                           " --format " + format + " --out " + out,
                       &log),
                0)
          << log;
      const auto h = HashTree(out);
      ASSERT_GE(h.size(), 7u) << format << ": a file a frame";
      if (threads == 1)
        first = h;
      else
        EXPECT_EQ(h, first) << format << " with " << threads << " threads differs from 1 thread";
    }
  }
}

// Streams the dump's frames [first, last) through `session` (opened here), returns the surfaces.
std::vector<Surface> Stream(client::Session& session, const FrameSource& src, int64_t first, int64_t last) {
  auto next = session.OpenStream();
  EXPECT_TRUE(next.ok()) << next.status();
  if (!next.ok()) return {};
  EXPECT_EQ(*next, first);
  std::vector<Surface> out;
  std::vector<float> x;
  std::vector<int32_t> broken;
  for (int64_t f = first; f < last; ++f) {
    EXPECT_TRUE(src.ReadFrame(f, &x, &broken).ok());
    EXPECT_TRUE(session.SendFrame(f, x.data(), x.size(), broken).ok());
    Surface got;
    const Status st = session.ReceiveSurface(&got);
    EXPECT_TRUE(st.ok()) << st;
    out.push_back(std::move(got));
  }
  EXPECT_TRUE(session.CloseStream().ok());
  return out;
}

client::SessionSpec DumpSpec(const FrameSource& src, v1::TransformMethod method = v1::TRANSFORM_PER_PARTICLE) {
  client::SessionSpec spec;
  spec.X = src.rest().X;
  spec.max_edge = src.rest().max_edge;
  spec.options.set_break_stretch(kStretch);
  spec.options.set_send_rest(true);
  spec.options.set_method(method);
  return spec;
}

std::unique_ptr<server::Server> ServerOn(BackendChoice backend, const std::string& state_dir = "") {
  server::ServerOptions o;
  o.listen = "";
  o.backend = backend;
  o.state_dir = state_dir;
  auto s = server::Server::Start(o);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? std::move(s).value() : nullptr;
}

std::vector<Surface> ReplayOn(BackendChoice backend, const FrameSource& src,
                              v1::TransformMethod method = v1::TRANSFORM_PER_PARTICLE) {
  auto srv = ServerOn(backend);
  if (!srv) return {};
  client::Client c(srv->InProcessChannel());
  auto s = c.CreateSession(DumpSpec(src, method));
  EXPECT_TRUE(s.ok()) << s.status();
  if (!s.ok()) return {};
  return Stream(**s, src, 0, src.num_frames());
}

// Every served array bit for bit; the message names the first array that differs.
void ExpectSameBits(const Surface& want, const Surface& got, const std::string& what) {
  EXPECT_EQ(want.topology_version, got.topology_version) << what;
  EXPECT_EQ(want.indices, got.indices) << what << ": indices";
  EXPECT_EQ(want.interior, got.interior) << what << ": interior flags";
  EXPECT_EQ(want.owner, got.owner) << what << ": owners";
  EXPECT_EQ(want.piece, got.piece) << what << ": pieces";
  EXPECT_EQ(want.rest, got.rest) << what << ": rest points";
  EXPECT_EQ(want.normals, got.normals) << what << ": normals";
  EXPECT_EQ(want.positions, got.positions) << what << ": positions";
}

TEST(Determinism, CpuAndCudaServeTheSameArrays) {
  if (!HaveGpu()) GTEST_SKIP() << "no CUDA device: the CPU/CUDA comparison runs on a GPU machine";
  TempDir t("determinism_cuda");
  WriteText(t / "lattice.dump", LatticeDumpText());
  auto src = OpenFrameSource({t / "lattice.dump"});
  ASSERT_TRUE(src.ok()) << src.status();
  const std::vector<Surface> cpu = ReplayOn(BackendChoice::Cpu, **src);
  const std::vector<Surface> gpu = ReplayOn(BackendChoice::Cuda, **src);
  ASSERT_EQ(cpu.size(), gpu.size());
  for (size_t k = 0; k < cpu.size(); ++k) ExpectSameBits(cpu[k], gpu[k], "frame " + std::to_string(k));
  // Per component, the one documented exception (docs/design.md): CUB sums each component in
  // an order of its own, so positions and normals agree to float rounding; the rest is exact.
  const std::vector<Surface> cpu_c = ReplayOn(BackendChoice::Cpu, **src, v1::TRANSFORM_PER_COMPONENT);
  const std::vector<Surface> gpu_c = ReplayOn(BackendChoice::Cuda, **src, v1::TRANSFORM_PER_COMPONENT);
  ASSERT_EQ(cpu_c.size(), gpu_c.size());
  for (size_t k = 0; k < cpu_c.size(); ++k) {
    const std::string what = "per component, frame " + std::to_string(k);
    EXPECT_EQ(cpu_c[k].indices, gpu_c[k].indices) << what;
    EXPECT_EQ(cpu_c[k].owner, gpu_c[k].owner) << what;
    EXPECT_EQ(cpu_c[k].interior, gpu_c[k].interior) << what;
    EXPECT_EQ(cpu_c[k].rest, gpu_c[k].rest) << what;
    ASSERT_EQ(cpu_c[k].positions.size(), gpu_c[k].positions.size()) << what;
    double dp = 0, dn = 0;
    for (size_t i = 0; i < cpu_c[k].positions.size(); ++i) {
      dp = std::max(dp, double(std::abs(cpu_c[k].positions[i] - gpu_c[k].positions[i])));
      dn = std::max(dn, double(std::abs(cpu_c[k].normals[i] - gpu_c[k].normals[i])));
    }
    EXPECT_LE(dp, 1e-4) << what << ": positions (lattice spacing 1, extent 30)";
    EXPECT_LE(dn, 1e-5) << what << ": normals";
  }
  // and the files the command line writes
  for (const char* format : {"ply", "glb", "vtp"}) {
    std::map<std::string, std::string> h[2];
    int i = 0;
    for (const char* backend : {"cpu", "cuda"}) {
      const std::string out = t / (std::string(format) + "_" + backend);
      std::string log;
      ASSERT_EQ(RunCli("replay " + t / "lattice.dump" + " --in-process -q --break-stretch " + std::to_string(kStretch) +
                           " --backend " + backend + " --format " + format + " --out " + out,
                       &log),
                0)
          << log;
      h[i++] = HashTree(out);
    }
    EXPECT_EQ(h[0], h[1]) << format << ": CUDA files differ from the CPU's";
  }
}

TEST(Determinism, RestoredSessionGoesOnWithTheSameBytes) {
  TempDir t("determinism_restore");
  WriteText(t / "lattice.dump", LatticeDumpText());
  auto src = OpenFrameSource({t / "lattice.dump"});
  ASSERT_TRUE(src.ok()) << src.status();
  const int64_t n = (*src)->num_frames(), half = 3;
  const std::vector<Surface> whole = ReplayOn(BackendChoice::Auto, **src);
  ASSERT_EQ(int64_t(whole.size()), n);
  const std::string dir = t / "state";
  std::string id, token;
  {
    auto srv = ServerOn(BackendChoice::Auto, dir);
    ASSERT_TRUE(srv);
    client::Client c(srv->InProcessChannel());
    auto s = c.CreateSession(DumpSpec(**src));
    ASSERT_TRUE(s.ok()) << s.status();
    id = (*s)->id();
    token = (*s)->token();
    const std::vector<Surface> before = Stream(**s, **src, 0, half);
    for (int64_t k = 0; k < half; ++k) ExpectSameBits(whole[size_t(k)], before[size_t(k)], "frame " + std::to_string(k));
    srv->Shutdown();
  }
  auto srv = ServerOn(BackendChoice::Auto, dir);
  ASSERT_TRUE(srv);
  client::Client c(srv->InProcessChannel());
  auto s = c.Attach(id, token);
  ASSERT_TRUE(s);
  const std::vector<Surface> after = Stream(*s, **src, half, n);
  ASSERT_EQ(int64_t(after.size()), n - half);
  for (int64_t k = half; k < n; ++k)
    ExpectSameBits(whole[size_t(k)], after[size_t(k - half)], "restored, frame " + std::to_string(k));
  // the restored session's surfaces are not a special case: the last frame has cracks
  EXPECT_GT(std::count(whole.back().interior.begin(), whole.back().interior.end(), uint8_t(1)), 100);
}

}  // namespace
}  // namespace shardmesh::testing
