// Tet-mesh and point-file readers on small files written here, good and malformed.
#include "core/mesh/Readers.h"

#include <gtest/gtest.h>

#include <fstream>

namespace shardmesh {
namespace {

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = testing::TempDir() + "/shardmesh_readers_" + name;
  std::ofstream(path) << text;
  return path;
}

std::string Message(const Status& s) { return std::string(s.message()); }

// The two tets of RestMeshTest: particles 0..4, tets (0,1,2,3), (1,2,3,4).
void ExpectTwoTets(const StatusOr<TetMeshData>& m) {
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->X.size(), 5u);
  EXPECT_EQ(m->X[4].x, 1.0);
  EXPECT_EQ(m->X[4].y, 1.0);
  EXPECT_EQ(m->X[4].z, 1.0);
  EXPECT_EQ(m->X[3].z, 1.0);
  EXPECT_EQ(m->tets, (std::vector<Tet>{{0, 1, 2, 3}, {1, 2, 3, 4}}));
  EXPECT_TRUE(FinalizeRestMesh(m->X, m->tets).ok());
}

TEST(ReadTetGen, OneBasedWithAttributesAndMarkers) {
  Write("a.node", "# tetgen\n5 3 1 1\n1 0 0 0 7.5 1\n2 1 0 0 7.5 1\n 3 0 1 0 7.5 0\n4 0 0 1 7.5 1\n5 1 1 1 7.5 1\n");
  const std::string ele = Write("a.ele", "2 4 0\n1 1 2 3 4\n2 2 3 4 5  # last\n");
  ExpectTwoTets(ReadTetGen(ele));
  ExpectTwoTets(ReadTetMesh(testing::TempDir() + "/shardmesh_readers_a.node"));
}

TEST(ReadTetGen, ZeroBased) {
  Write("z.node", "5 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 1\n4 1 1 1\n");
  ExpectTwoTets(ReadTetGen(Write("z.ele", "2 4 0\n0 0 1 2 3\n1 1 2 3 4\n")));
}

TEST(ReadTetGen, Malformed) {
  const std::string dir = testing::TempDir() + "/shardmesh_readers_";
  Write("b.node", "5 3 0 0\n0 0 0 0\n1 1 abc 0\n2 0 1 0\n3 0 0 1\n4 1 1 1\n");
  Write("b.ele", "1 4 0\n0 0 1 2 3\n");
  EXPECT_EQ(Message(ReadTetGen(dir + "b.node").status()), dir + "b.node:3: node 1 y: 'abc' is not a valid number");
  Write("c.node", "5 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 1\n4 1 1 1\n");
  Write("c.ele", "2 4 0\n0 0 1 2 3\n1 1 2 3 5\n");
  EXPECT_EQ(Message(ReadTetGen(dir + "c.ele").status()), dir + "c.ele:3: tet 1: node 5 out of range [0, 5)");
  Write("d.node", "5 3 0 0\n0 0 0 0\n1 1 0 0\n");
  EXPECT_EQ(Message(ReadTetGen(dir + "d.node").status()),
            dir + "d.node:3: unexpected end of file, expected a node");
  Write("e.node", "2 3 0 0\n0 0 0 0\n2 1 0 0\n");
  EXPECT_EQ(Message(ReadTetGen(dir + "e.node").status()), dir + "e.node:3: node index 2 out of sequence (expected 1)");
  EXPECT_EQ(ReadTetGen(dir + "nothere.node").status().code(), absl::StatusCode::kNotFound);
}

const char* kGmsh2 =
    "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n"
    "$PhysicalNames\n1\n3 1 \"body\"\n$EndPhysicalNames\n"
    "$Nodes\n5\n10 0 0 0\n20 1 0 0\n30 0 1 0\n40 0 0 1\n50 1 1 1\n$EndNodes\n"
    "$Elements\n4\n1 15 2 0 10 10\n2 2 2 0 1 10 20 30\n3 4 2 1 1 10 20 30 40\n4 4 0 20 30 40 50\n$EndElements\n";

TEST(ReadGmsh, Version2SkipsOtherElements) { ExpectTwoTets(ReadGmsh(Write("a.msh", kGmsh2))); }

TEST(ReadGmsh, Version41) {
  const char* text =
      "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n"
      "$Entities\n0 0 0 1\n1 0 0 0 1 1 1 0 0\n$EndEntities\n"
      "$Nodes\n2 5 1 5\n"
      "0 1 0 2\n1\n2\n0 0 0\n1 0 0\n"
      "3 1 0 3\n3\n4\n5\n0 1 0\n0 0 1\n1 1 1\n$EndNodes\n"
      "$Elements\n2 3 1 3\n"
      "2 1 2 1\n1 1 2 3\n"
      "3 1 4 2\n2 1 2 3 4\n3 2 3 4 5\n$EndElements\n";
  ExpectTwoTets(ReadGmsh(Write("b.msh", text)));
  ExpectTwoTets(ReadTetMesh(testing::TempDir() + "/shardmesh_readers_b.msh"));
}

TEST(ReadGmsh, Malformed) {
  std::string bad = kGmsh2;
  bad.replace(bad.find("4 4 0 20 30 40 50"), 17, "4 4 0 20 30 40 99");
  const std::string p = Write("c.msh", bad);
  EXPECT_EQ(Message(ReadGmsh(p).status()), p + ":21: element 4: node 99 not defined");
  const std::string q = Write("d.msh", "$MeshFormat\n2.2 1 8\n$EndMeshFormat\n");
  EXPECT_EQ(Message(ReadGmsh(q).status()), q + ":2: binary Gmsh files are not supported (save as ASCII)");
  const std::string r = Write("e.msh", "$MeshFormat\n3.0 0 8\n$EndMeshFormat\n");
  EXPECT_EQ(Message(ReadGmsh(r).status()), r + ":2: Gmsh format 3 not supported (2.2 or 4.1)");
  const std::string s = Write("f.msh", "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n3\n1 0 0 0\n");
  EXPECT_EQ(Message(ReadGmsh(s).status()), s + ":6: unexpected end of file, expected a node");
  const std::string t = Write("g.msh", "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n1\n1 0 0 0\n$EndNodes\n"
                                       "$Elements\n1\n1 4 0 1 1 1\n$EndElements\n");
  EXPECT_EQ(Message(ReadGmsh(t).status()), t + ":10: element 1: a 4-node tet with 0 tags needs 7 fields, found 6");
}

TEST(ReadMedit, SkipsTrianglesAndCorners) {
  const char* text =
      "MeshVersionFormatted 2\nDimension\n3\n"
      "Vertices\n5\n0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\n1 1 1 2\n"
      "Triangles\n1\n1 2 3 0\nCorners 2 1 2\n"
      "Tetrahedra\n2\n1 2 3 4 0\n2 3 4 5 0\nEnd\n";
  ExpectTwoTets(ReadMedit(Write("a.mesh", text)));
}

TEST(ReadMedit, Malformed) {
  const std::string p = Write("b.mesh", "MeshVersionFormatted 1\nDimension 3\nVertices\n2\n0 0 0 0\n1 0 0 0\n"
                                        "Tetrahedra\n1\n1 2 3 4 0\nEnd\n");
  EXPECT_EQ(Message(ReadMedit(p).status()), p + ":9: tetrahedron 1: vertex 3 out of range [1, 2]");
  const std::string q = Write("c.mesh", "MeshVersionFormatted 1\nDimension 3\nBogus 3\n");
  EXPECT_EQ(Message(ReadMedit(q).status()), q + ":3: unknown keyword 'Bogus'");
  const std::string r = Write("d.mesh", "MeshVersionFormatted 1\nDimension 2\n");
  EXPECT_EQ(Message(ReadMedit(r).status()), r + ":2: dimension 2 (only 3 is supported)");
}

TEST(ReadPoints, HeaderCommasComments) {
  auto X = ReadPoints(Write("a.csv", "x,y,z\n1,2,3\n# comment\n\n4.5, -6e-1, +7\n"));
  ASSERT_TRUE(X.ok()) << X.status();
  ASSERT_EQ(X->size(), 2u);
  EXPECT_EQ((*X)[1].x, 4.5);
  EXPECT_EQ((*X)[1].y, -0.6);
  EXPECT_EQ((*X)[1].z, 7.0);
  const std::string p = Write("b.xyz", "1 2 3\n4 5\n");
  EXPECT_EQ(Message(ReadPoints(p).status()), p + ":2: particle 1: expected 3 coordinates, found 2");
}

// What a file announces is not trusted beyond what it holds: counts far past the file's lines
// reserve nothing big (they end at the end of the file as before), and indices at the ends of
// int64 are refused without overflowing (found by tests/fuzz).
TEST(ReadTetMesh, HugeCountsAndIndicesInShortFiles) {
  const std::string dir = testing::TempDir() + "/shardmesh_readers_";
  Write("h.node", "4611686018427387904 3 0 0\n0 0 0 0\n");
  EXPECT_EQ(Message(ReadTetGen(dir + "h.node").status()), dir + "h.node:2: unexpected end of file, expected a node");
  Write("i.node", "2 3 0 0\n9223372036854775807 0 0 0\n1 1 0 0\n");
  EXPECT_EQ(Message(ReadTetGen(dir + "i.node").status()),
            dir + "i.node: first node index is 9223372036854775807 (expected 0 or 1)");
  Write("j.node", "5 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n5 1 1 1\n");
  Write("j.ele", "1152921504606846976 4 0\n1 -9223372036854775808 2 3 4\n");
  EXPECT_EQ(Message(ReadTetGen(dir + "j.ele").status()),
            dir + "j.ele:2: tet 1: node -9223372036854775808 out of range [1, 6)");
  const std::string g2 = Write("h.msh", "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n4611686018427387904\n1 0 0 0\n");
  EXPECT_EQ(Message(ReadGmsh(g2).status()), g2 + ":6: unexpected end of file, expected a node");
  const std::string g2t = Write("i.msh", "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n1\n1 0 0 0\n$EndNodes\n"
                                         "$Elements\n1\n1 4 9223372036854775805 1 1 1 1\n$EndElements\n");
  EXPECT_EQ(Message(ReadGmsh(g2t).status()), g2t + ":10: element 1: 9223372036854775805 tags on a line of 7 fields");
  const std::string g4 = Write("j.msh", "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Nodes\n1 4611686018427387904 1 2\n"
                                        "0 1 0 4611686018427387904\n1\n");
  EXPECT_EQ(Message(ReadGmsh(g4).status()), g4 + ":7: unexpected end of file, expected a node tag");
  const std::string m = Write("h.mesh", "MeshVersionFormatted 1\nDimension 3\nVertices\n4611686018427387904\n0 0 0 0\n");
  EXPECT_EQ(Message(ReadMedit(m).status()), m + ":5: unexpected end of file, expected vertex 2 x");
  // 4 entries a triangle: the count times 4 wraps to 4 in 64 bits.
  const std::string t = Write("i.mesh", "MeshVersionFormatted 1\nDimension 3\nTriangles\n4611686018427387905\n1 2 3 0\n");
  EXPECT_EQ(Message(ReadMedit(t).status()), t + ":5: unexpected end of file, expected Triangles");
}

TEST(ReadTetMesh, UnknownExtension) {
  EXPECT_EQ(Message(ReadTetMesh("mesh.vtk").status()),
            "mesh.vtk: unknown tet-mesh format '.vtk' (expected .node/.ele, .msh or .mesh)");
  EXPECT_TRUE(IsTetMeshPath("a/b.MSH"));
  EXPECT_TRUE(IsSurfacePath("x.ply"));
  EXPECT_TRUE(IsPointsPath("x.xyz"));
  EXPECT_FALSE(IsTetMeshPath("x.off"));
}

}  // namespace
}  // namespace shardmesh
