// Rest-mesh file: round trips on disk and in memory; a file is validated on read.
#include "core/io/H5.h"
#include "core/io/RestMeshFile.h"

#include <gtest/gtest.h>

namespace shardmesh {
namespace {

std::string Tmp(const std::string& name) { return testing::TempDir() + "/shardmesh_rmf_" + name; }
std::string Message(const Status& s) { return std::string(s.message()); }

std::vector<Vec3d> FivePoints() { return {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1.5}}; }

void ExpectSameMesh(const RestMesh& a, const RestMesh& b) {
  ASSERT_EQ(a.X.size(), b.X.size());
  for (size_t i = 0; i < a.X.size(); ++i) {
    EXPECT_EQ(a.X[i].x, b.X[i].x);
    EXPECT_EQ(a.X[i].y, b.X[i].y);
    EXPECT_EQ(a.X[i].z, b.X[i].z);
  }
  EXPECT_EQ(a.tets, b.tets);
  EXPECT_EQ(a.edges, b.edges);
  EXPECT_EQ(a.faces, b.faces);
  EXPECT_EQ(a.bonds, b.bonds);
  EXPECT_EQ(a.edge_bond, b.edge_bond);
  EXPECT_EQ(a.bond_adj_id, b.bond_adj_id);
}

TEST(RestMeshFile, DiskRoundTripWithBonds) {
  std::vector<Edge> bonds = {{0, 4}, {0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {1, 4}, {2, 3}, {2, 4}, {3, 4}};
  auto m = FinalizeRestMesh(FivePoints(), {{0, 1, 2, 3}, {1, 2, 3, 4}}, bonds);
  ASSERT_TRUE(m.ok()) << m.status();
  RestMeshFileInfo info{0.25, "unit test", kRestMeshVersion};
  ASSERT_TRUE(WriteRestMesh(Tmp("a.h5"), *m, info).ok());
  RestMeshFileInfo back;
  auto r = ReadRestMesh(Tmp("a.h5"), nullptr, &back);
  ASSERT_TRUE(r.ok()) << r.status();
  ExpectSameMesh(*m, *r);
  EXPECT_EQ(back.spacing, 0.25);
  EXPECT_EQ(back.source, "unit test");
  EXPECT_EQ(back.version, 1);
  auto f = h5::File::Open(Tmp("a.h5"));
  ASSERT_TRUE(f.ok());
  EXPECT_TRUE(f->Has("/bonds"));
  EXPECT_EQ(*f->ReadStringAttr("/", "format"), "shardmesh-rest-mesh");
}

TEST(RestMeshFile, BytesRoundTripEdgesAsBonds) {
  auto m = FinalizeRestMesh(FivePoints(), {{0, 1, 2, 3}, {1, 2, 3, 4}});
  ASSERT_TRUE(m.ok());
  auto bytes = RestMeshToBytes(*m);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  EXPECT_EQ(bytes->substr(1, 3), "HDF");
  auto r = RestMeshFromBytes(bytes->data(), bytes->size());
  ASSERT_TRUE(r.ok()) << r.status();
  ExpectSameMesh(*m, *r);
  auto f = h5::File::OpenImage(bytes->data(), bytes->size());
  ASSERT_TRUE(f.ok());
  EXPECT_FALSE(f->Has("/bonds"));  // the default (mesh edges) is not stored
  EXPECT_EQ(Message(RestMeshFromBytes("not hdf5 at all", 15).status()),
            "<rest-mesh bytes>: not an HDF5 file image (15 bytes, no HDF5 signature)");
}

// Writes a file by hand, with whatever is wrong in it.
std::string HandWritten(const std::string& name, const std::vector<int32_t>& tets, int64_t per_tet,
                        const char* format = kRestMeshFormat, int64_t version = 1) {
  auto f = h5::File::Create(Tmp(name));
  const auto X = FivePoints();
  EXPECT_TRUE(f->Write<double>("/particles", &X[0].x, {5, 3}).ok());
  EXPECT_TRUE(f->Write<int32_t>("/tets", tets, {int64_t(tets.size()) / per_tet, per_tet}).ok());
  if (format) {
    EXPECT_TRUE(f->WriteAttr("/", "format", format).ok());
  }
  EXPECT_TRUE(f->WriteAttr("/", "version", version).ok());
  return Tmp(name);
}

TEST(RestMeshFile, ValidatedOnRead) {
  MeshReport rep;
  auto ok = ReadRestMesh(HandWritten("inv.h5", {0, 1, 2, 3, 2, 1, 3, 4}, 4), &rep);
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(rep.inverted_fixed, 1);
  const std::string p = HandWritten("bad.h5", {0, 1, 2, 3, 1, 2, 3, 7}, 4);
  EXPECT_EQ(Message(ReadRestMesh(p).status()), p + ": tet 1: vertex 3 = 7 out of range [0, 5)");
}

TEST(RestMeshFile, WrongContent) {
  const std::string a = HandWritten("shape.h5", {0, 1, 2, 1, 2, 3}, 3);
  EXPECT_EQ(Message(ReadRestMesh(a).status()), a + ": dataset /tets: dimension 1 is 3, expected 4");
  const std::string b = HandWritten("fmt.h5", {0, 1, 2, 3}, 4, "something-else");
  EXPECT_EQ(Message(ReadRestMesh(b).status()), b + ": format is 'something-else', expected 'shardmesh-rest-mesh'");
  const std::string c = HandWritten("nofmt.h5", {0, 1, 2, 3}, 4, nullptr);
  EXPECT_EQ(Message(ReadRestMesh(c).status()), c + ": not a rest-mesh file (no 'format' attribute)");
  const std::string d = HandWritten("ver.h5", {0, 1, 2, 3}, 4, kRestMeshFormat, 2);
  EXPECT_EQ(Message(ReadRestMesh(d).status()), d + ": rest-mesh version 2 not supported (this build reads 1..1)");
  EXPECT_EQ(ReadRestMesh(Tmp("missing.h5")).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace shardmesh
