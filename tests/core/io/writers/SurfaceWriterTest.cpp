#include "core/io/SurfaceWriter.h"
#include "core/io/GltfWriter.h"
#include "core/io/VtkWriter.h"
#include "core/io/PlyWriter.h"
#include "WritersTestUtil.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

namespace shardmesh {
namespace {
using namespace testing_writers;
namespace fs = std::filesystem;

TEST(SurfaceFormat, ParsesTheFourNamesAndRefusesOthers) {
  EXPECT_EQ(*ParseSurfaceFormat("ply"), SurfaceFormat::Ply);
  EXPECT_EQ(*ParseSurfaceFormat("obj"), SurfaceFormat::Obj);
  EXPECT_EQ(*ParseSurfaceFormat("glb"), SurfaceFormat::Glb);
  EXPECT_EQ(*ParseSurfaceFormat(".vtp"), SurfaceFormat::Vtp);
  for (SurfaceFormat f : {SurfaceFormat::Ply, SurfaceFormat::Obj, SurfaceFormat::Glb, SurfaceFormat::Vtp})
    EXPECT_EQ(*ParseSurfaceFormat(SurfaceFormatName(f)), f);
  auto bad = ParseSurfaceFormat("stl");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.status().message(), "surface format 'stl': expected ply, obj, glb or vtp");
  EXPECT_FALSE(ParseSurfaceFormat("").ok());
}

TEST(ValidateSurface, NamesTheBadElement) {
  EXPECT_TRUE(ValidateSurface(TwoTriangles()).ok());
  EXPECT_TRUE(ValidateSurface(Surface()).ok());
  Surface s = TwoTriangles();
  s.indices[4] = 9;
  EXPECT_EQ(ValidateSurface(s).message(), "surface frame 42: triangle 1: vertex 9 out of range [0, 4)");
  s = TwoTriangles();
  s.normals.pop_back();
  EXPECT_EQ(ValidateSurface(s).message(), "surface frame 42: normals has 11 values, expected 12 (4 vertices x 3)");
  s = TwoTriangles();
  s.indices.push_back(0);
  EXPECT_EQ(ValidateSurface(s).message(), "surface frame 42: indices has 7 values, expected 6 (2 triangles x 3)");
  s = TwoTriangles();
  s.owner[1] = -4;
  EXPECT_EQ(ValidateSurface(s).message(), "surface frame 42: vertex 1: owner -4 is negative");
  s = TwoTriangles();
  s.interior[0] = 2;
  EXPECT_EQ(ValidateSurface(s).message(), "surface frame 42: triangle 0: interior flag 2 is not 0 or 1");
  s = TwoTriangles();
  s.rest[7] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(ValidateSurface(s).message(), "surface frame 42: vertex 2: non-finite position, normal or rest");
  EXPECT_EQ(ValidateSurface(s).code(), absl::StatusCode::kInvalidArgument);
}

TEST(WriteSurface, MalformedSurfaceWritesNothing) {
  TempDir dir;
  Surface s = TwoTriangles();
  s.indices[0] = 4;
  const Status st = WriteSurface(s, SurfaceFormat::Ply, dir / "bad.ply");
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(dir / "bad.ply"));
  EXPECT_FALSE(fs::exists(dir / "bad.ply.tmp"));
}

TEST(WriteSurface, UnwritablePathIsNamed) {
  TempDir dir;
  const std::string path = dir / "missing/sub/two.obj";
  const Status st = WriteSurface(TwoTriangles(), SurfaceFormat::Obj, path);
  EXPECT_EQ(st.code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(st.message(), "cannot create '" + path + ".tmp': No such file or directory");
}

TEST(WriteSurface, ReplacesAnExistingFileAndLeavesNoTemporary) {
  TempDir dir;
  const std::string path = dir / "two.obj";
  std::ofstream(path) << "old";
  ASSERT_TRUE(WriteSurface(TwoTriangles(), SurfaceFormat::Obj, path).ok());
  EXPECT_EQ(ReadFile(path).rfind("# shardmesh surface\n", 0), 0u);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

TEST(FrameSequenceWriter, VtpSequenceKeepsThePvdCurrent) {
  TempDir dir;
  const std::string folder = dir / "out/seq";  // created by Create
  auto w = FrameSequenceWriter::Create(folder, SurfaceFormat::Vtp);
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_EQ((*w)->FramePath(42), folder + "/frame_000042.vtp");
  EXPECT_EQ((*w)->SeriesPath(), folder + "/frame.pvd");
  Surface s = TwoTriangles();
  s.frame = 2;
  ASSERT_TRUE((*w)->Write(s).ok());
  const std::string head =
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
      "  <Collection>\n";
  const std::string tail = "  </Collection>\n</VTKFile>\n";
  auto entry = [](int f) {
    return fmt::format("    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"frame_{:06d}.vtp\"/>\n", f, f);
  };
  EXPECT_EQ(ReadFile(folder + "/frame.pvd"), head + entry(2) + tail);
  s.frame = 0;
  ASSERT_TRUE((*w)->Write(s).ok());
  s.frame = 1;
  ASSERT_TRUE((*w)->Write(s).ok());
  s.frame = 2;  // again: replaces, no second entry
  ASSERT_TRUE((*w)->Write(s).ok());
  EXPECT_EQ(ReadFile(folder + "/frame.pvd"), head + entry(0) + entry(1) + entry(2) + tail);
  ASSERT_TRUE((*w)->Finish().ok());
  EXPECT_TRUE((*w)->Finish().ok());
  EXPECT_EQ(ReadFile(folder + "/frame.pvd"), head + entry(0) + entry(1) + entry(2) + tail);
  for (int f = 0; f < 3; ++f) EXPECT_TRUE(fs::is_regular_file(folder + fmt::format("/frame_{:06d}.vtp", f)));
  EXPECT_EQ(std::distance(fs::directory_iterator(folder), fs::directory_iterator()), 4);
  EXPECT_EQ((*w)->frames().size(), 3u);
  const Status after = (*w)->Write(s);
  EXPECT_EQ(after.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(after.message(), "frame sequence '" + folder + "': Write(frame 2) after Finish");
}

TEST(FrameSequenceWriter, OtherFormatsWriteOneFilePerFrameAndNoSeries) {
  TempDir dir;
  FrameSequenceOptions opt;
  opt.prefix = "crack";
  opt.digits = 3;
  auto w = FrameSequenceWriter::Create(dir.path(), SurfaceFormat::Ply, SurfaceSelect::InteriorOnly, opt);
  ASSERT_TRUE(w.ok()) << w.status();
  Surface s = TwoTriangles();
  ASSERT_TRUE((*w)->Write(s).ok());
  s.frame = 1234;
  ASSERT_TRUE((*w)->Write(s).ok());
  ASSERT_TRUE((*w)->Finish().ok());
  EXPECT_TRUE(fs::is_regular_file(dir / "crack_042.ply"));
  EXPECT_TRUE(fs::is_regular_file(dir / "crack_1234.ply"));
  EXPECT_FALSE(fs::exists(dir / "crack.pvd"));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 2);
  // The sequence's select applies: one (interior) face.
  EXPECT_NE(ReadFile(dir / "crack_042.ply").find("element face 1\n"), std::string::npos);
}

// With velocity on, each frame's file carries the vertices' motion since the frame written
// before (per frame): 0 on the first; PLY vx vy vz after rx ry rz, glTF _VELOCITY, VTP velocity.
TEST(FrameSequenceWriter, VelocityIsTheMotionSinceTheFrameBefore) {
  TempDir dir;
  FrameSequenceOptions o;
  o.velocity = true;
  auto w = FrameSequenceWriter::Create(dir / "ply", SurfaceFormat::Ply, SurfaceSelect::Both, o);
  ASSERT_TRUE(w.ok()) << w.status();
  Surface a = TwoTriangles();
  Surface b = a;
  b.frame = a.frame + 2;  // two frames later: the velocity is per frame
  for (size_t v = 0; v < b.num_vertices(); ++v)
    for (int c = 0; c < 3; ++c) b.positions[3 * v + size_t(c)] += float(2 * (c + 1));
  ASSERT_TRUE((*w)->Write(a).ok());
  ASSERT_TRUE((*w)->Write(b).ok());
  auto velocities = [&](int64_t frame) {
    std::ifstream in((*w)->FramePath(frame), std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(bytes.find("property float vx\nproperty float vy\nproperty float vz\n"), std::string::npos);
    const size_t body = bytes.find("end_header\n") + 11;
    std::vector<float> out;
    for (size_t v = 0; v < a.num_vertices(); ++v)
      for (int c = 0; c < 3; ++c) {
        float f;
        std::memcpy(&f, bytes.data() + body + 56 * v + 44 + 4 * size_t(c), 4);
        out.push_back(f);
      }
    return out;
  };
  for (float f : velocities(a.frame)) EXPECT_EQ(f, 0.f);
  const std::vector<float> vb = velocities(b.frame);
  for (size_t v = 0; v < a.num_vertices(); ++v)
    for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(vb[3 * v + size_t(c)], float(c + 1)) << v;
  // The other formats with a place for it.
  Surface with = b;
  SetVelocity(&a, &with);
  const std::string vtp = EncodeVtp(with, SurfaceSelect::Both);
  EXPECT_NE(vtp.find("Name=\"velocity\" NumberOfComponents=\"3\""), std::string::npos);
  auto glb = EncodeGlb(with, SurfaceSelect::Both);
  ASSERT_TRUE(glb.ok());
  EXPECT_NE(glb->find("_VELOCITY"), std::string::npos);
  // Without velocity, none is written.
  EXPECT_EQ(EncodeVtp(b, SurfaceSelect::Both).find("velocity"), std::string::npos);
  EXPECT_EQ(EncodePly(b, SurfaceSelect::Both).find("vx"), std::string::npos);
}

TEST(FrameSequenceWriter, ErrorsNameTheFolderOrFrame) {
  TempDir dir;
  const std::string file = dir / "a_file";
  std::ofstream(file) << "x";
  auto w = FrameSequenceWriter::Create(file + "/sub", SurfaceFormat::Obj);
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(w.status().message().find("cannot create folder '" + file + "/sub'"), std::string::npos)
      << w.status();
  auto not_dir = FrameSequenceWriter::Create(file, SurfaceFormat::Obj);
  ASSERT_FALSE(not_dir.ok());
  EXPECT_EQ(not_dir.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(not_dir.status().message().find(file), std::string::npos) << not_dir.status();

  FrameSequenceOptions opt;
  opt.digits = 0;
  EXPECT_EQ(FrameSequenceWriter::Create(dir.path(), SurfaceFormat::Obj, SurfaceSelect::Both, opt).status().code(),
            absl::StatusCode::kInvalidArgument);
  opt = {};
  opt.prefix = "a/b";
  EXPECT_EQ(FrameSequenceWriter::Create(dir.path(), SurfaceFormat::Obj, SurfaceSelect::Both, opt).status().code(),
            absl::StatusCode::kInvalidArgument);

  auto ok = FrameSequenceWriter::Create(dir / "seq", SurfaceFormat::Vtp);
  ASSERT_TRUE(ok.ok());
  Surface s = TwoTriangles();
  s.frame = -1;
  const Status neg = (*ok)->Write(s);
  EXPECT_EQ(neg.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(neg.message(), "frame sequence '" + dir / "seq" + "': frame -1 is negative");
  EXPECT_TRUE((*ok)->frames().empty());
}

}  // namespace
}  // namespace shardmesh
