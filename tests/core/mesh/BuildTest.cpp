// Builders: Delaunay + carving on point sets, the jittered lattice, and the armadillo filled
// with about 50k particles (closed, consistently oriented, volume-matching boundary).
#include "core/mesh/Build.h"
#include "core/mesh/Quality.h"
#include "tests/common/TestPaths.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <random>

namespace shardmesh {
namespace {

using testing::TestAsset;

std::string Message(const Status& s) { return std::string(s.message()); }

std::vector<Vec3d> RandomBall(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Vec3d> X;
  while (int(X.size()) < n) {
    Vec3d p = {u(rng), u(rng), u(rng)};
    if (Dot(p, p) <= 1) X.push_back(p);
  }
  return X;
}

// Every boundary edge in exactly two boundary faces, and each directed edge of the outward
// boundary triangles matched by exactly one reversed edge. Returns the number of faces.
int64_t ExpectClosedOrientedBoundary(const RestMesh& m) {
  std::map<std::pair<int32_t, int32_t>, int> directed;
  int64_t nb = 0;
  for (int32_t f = 0; f < m.num_faces(); ++f) {
    if (!m.face_boundary[f]) continue;
    ++nb;
    const int32_t t = m.face_tets[f][0];
    EXPECT_EQ(m.face_tets[f][1], -1);
    const Tet& q = m.tets[t];
    int k = 0;
    while (m.tet_faces[t][k] != f) ++k;
    // Face k opposite vertex k, wound so that its normal points away from vertex k.
    std::array<int32_t, 3> tri;
    int j = 0;
    for (int v = 0; v < 4; ++v)
      if (v != k) tri[j++] = q[v];
    if (Dot(Cross(m.X[tri[1]] - m.X[tri[0]], m.X[tri[2]] - m.X[tri[0]]), m.X[q[k]] - m.X[tri[0]]) > 0)
      std::swap(tri[1], tri[2]);
    for (int e = 0; e < 3; ++e) ++directed[{tri[e], tri[(e + 1) % 3]}];
  }
  int64_t bad = 0;
  for (const auto& [d, c] : directed) {
    auto it = directed.find({d.second, d.first});
    if (c != 1 || it == directed.end() || it->second != 1) ++bad;
  }
  EXPECT_EQ(bad, 0) << "unmatched or repeated directed boundary edges";
  return nb;
}

void ExpectPositive(const RestMesh& m) {
  int64_t nonpos = 0;
  for (const Tet& t : m.tets)
    if (!(Det(m.X[t[0]], m.X[t[1]], m.X[t[2]], m.X[t[3]]) > 0)) ++nonpos;
  EXPECT_EQ(nonpos, 0);
}

TEST(Delaunay, BallConvexHullIsClosed) {
  auto X = RandomBall(2000, 7);
  MeshReport rep;
  auto m = BuildFromParticles(X, {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_particles(), 2000);
  EXPECT_EQ(rep.unreferenced_particles, 0);
  ExpectPositive(*m);
  ExpectClosedOrientedBoundary(*m);
  // Euler characteristic of a ball.
  EXPECT_EQ(int64_t(m->num_particles()) - m->num_edges() + m->num_faces() - m->num_tets(), 1);
  // Sequential and parallel Delaunay give the same triangulation (as sets of tets).
  auto seq = DelaunayTets(X, false), par = DelaunayTets(X, true);
  ASSERT_TRUE(seq.ok() && par.ok());
  auto canon = [](std::vector<Tet> v) {
    for (Tet& t : v) std::sort(t.begin(), t.end());
    std::sort(v.begin(), v.end());
    return v;
  };
  EXPECT_EQ(canon(*seq), canon(*par));
}

// The Delaunay tets as a pure function of the point set: the same list for sequential and
// parallel insertion and for the points given in another order (ids mapped back), on a
// jittered point set and on a perfect lattice, whose eight cospherical points a cube make the
// Delaunay triangulation degenerate (CGAL's symbolic perturbation decides there).
std::vector<Tet> DelaunayOfPermuted(const std::vector<Vec3d>& X, bool parallel, uint64_t seed) {
  std::vector<int32_t> perm(X.size());  // perm[new id] = old id
  for (size_t i = 0; i < perm.size(); ++i) perm[i] = int32_t(i);
  std::mt19937_64 rng(seed);
  std::shuffle(perm.begin(), perm.end(), rng);
  std::vector<Vec3d> Y(X.size());
  for (size_t i = 0; i < perm.size(); ++i) Y[i] = X[size_t(perm[i])];
  auto tets = DelaunayTets(Y, parallel);
  EXPECT_TRUE(tets.ok()) << tets.status();
  std::vector<Tet> back = *tets;
  for (Tet& t : back)
    for (int32_t& v : t) v = perm[size_t(v)];
  CanonicalizeTets(back);
  return back;
}

void ExpectCanonical(const std::vector<Vec3d>& X, const std::vector<Tet>& tets) {
  ASSERT_FALSE(tets.empty());
  EXPECT_TRUE(std::is_sorted(tets.begin(), tets.end()));
  EXPECT_TRUE(std::adjacent_find(tets.begin(), tets.end()) == tets.end()) << "a tet twice";
  for (const Tet& t : tets) {
    EXPECT_LT(t[0], t[1]);
    EXPECT_LT(t[1], t[2]);
    EXPECT_LT(t[1], t[3]);
    EXPECT_GT(Det(X[size_t(t[0])], X[size_t(t[1])], X[size_t(t[2])], X[size_t(t[3])]), 0) << "orientation kept";
  }
}

TEST(Delaunay, CanonicalWhateverTheInsertionOrder) {
  std::vector<Vec3d> jittered = RandomBall(6000, 3), lattice;
  for (int k = 0; k < 14; ++k)
    for (int j = 0; j < 14; ++j)
      for (int i = 0; i < 14; ++i) lattice.push_back({double(i), double(j), double(k)});
  for (const auto* X : {&jittered, &lattice}) {
    auto seq = DelaunayTets(*X, false);
    ASSERT_TRUE(seq.ok()) << seq.status();
    ExpectCanonical(*X, *seq);
    auto par = DelaunayTets(*X, true);
    ASSERT_TRUE(par.ok()) << par.status();
    EXPECT_TRUE(*par == *seq) << "parallel differs from sequential";
    for (uint64_t seed : {1, 2})
      for (bool parallel : {false, true})
        EXPECT_TRUE(DelaunayOfPermuted(*X, parallel, seed) == *seq)
            << "points reordered (seed " << seed << (parallel ? ", parallel)" : ", sequential)");
  }
}

TEST(Delaunay, CoincidentPointsKeepTheSmallestId) {
  std::vector<Vec3d> X = RandomBall(500, 9);
  const std::vector<Vec3d> unique = X;
  // copies of particles 10..59 appended (ids 500..549) and inserted in front (the copies are
  // then the smaller ids; the originals must drop out)
  for (int i = 10; i < 60; ++i) X.push_back(X[size_t(i)]);
  auto tets = DelaunayTets(X, true);
  ASSERT_TRUE(tets.ok()) << tets.status();
  auto ref = DelaunayTets(unique, true);
  ASSERT_TRUE(ref.ok());
  EXPECT_TRUE(*tets == *ref) << "the appended copies (larger ids) must be in no tet";
  std::vector<Vec3d> Y(X.begin() + 500, X.end());
  Y.insert(Y.end(), unique.begin(), unique.end());  // Y[k] for k < 50 copies X[10 + k]
  auto front = DelaunayTets(Y, true);
  ASSERT_TRUE(front.ok());
  for (const Tet& t : *front)
    for (int32_t v : t) EXPECT_FALSE(v >= 60 && v < 110) << "particle " << v << " has a copy with a smaller id";
}

TEST(Delaunay, CarveByLength) {
  auto X = RandomBall(3000, 3);
  CarveOptions c;
  c.rule = CarveRule::Length;
  c.max_edge = 0.2;
  MeshReport rep;
  auto m = BuildFromParticles(X, c, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_GT(rep.removed_by_carving, 0);
  for (const Edge& e : m->edges) EXPECT_LE(Norm(m->X[e[1]] - m->X[e[0]]), 0.2);
  ExpectPositive(*m);
  ExpectClosedOrientedBoundary(*m);
  EXPECT_EQ(m->num_particles(), 3000);  // indices stable even when some particle is in no tet
}

TEST(Delaunay, CarveByBonds) {
  auto X = RandomBall(1500, 5);
  // Bonds: all pairs closer than r (a peridynamic horizon), brute force.
  const double r = 0.25;
  std::vector<Edge> bonds;
  for (int32_t i = 0; i < 1500; ++i)
    for (int32_t j = i + 1; j < 1500; ++j)
      if (Norm(X[j] - X[i]) < r) bonds.push_back({i, j});
  CarveOptions c;
  c.rule = CarveRule::Bonds;
  c.bonds = bonds;
  auto m = BuildFromParticles(X, c);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_bonds(), int32_t(bonds.size()));
  for (int32_t e = 0; e < m->num_edges(); ++e) {
    EXPECT_GE(m->edge_bond[e], 0);
    EXPECT_EQ(m->bonds[m->edge_bond[e]], m->edges[e]);
  }
  ExpectClosedOrientedBoundary(*m);
}

TEST(Delaunay, BadInput) {
  std::vector<Vec3d> X = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, std::nan("")}};
  EXPECT_EQ(Message(BuildFromParticles(X, {}).status()), "particle 3: coordinate z is NaN");
  std::vector<Vec3d> flat = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {2, 2, 0}};
  EXPECT_EQ(Message(BuildFromParticles(flat, {}).status()), "particles are coplanar or fewer than 4: no tetrahedra");
  CarveOptions c;
  c.rule = CarveRule::Length;
  EXPECT_EQ(Message(BuildFromParticles(RandomBall(10, 1), c).status()), "carve rule 'length' needs max_edge > 0, got 0");
}

TEST(Delaunay, CancelAndProgress) {
  BuildControl ctl;
  int calls = 0;
  ctl.progress = [&](const std::string&, double f) {
    EXPECT_GE(f, 0.0);
    EXPECT_LE(f, 1.0);
    ++calls;
  };
  ASSERT_TRUE(BuildFromParticles(RandomBall(500, 2), {}, nullptr, ctl).ok());
  EXPECT_GT(calls, 0);
  ctl.should_stop = [] { return true; };
  auto s = BuildFromParticles(RandomBall(500, 2), {}, nullptr, ctl).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(Message(s), "mesh build cancelled during Delaunay insertion");
}

TEST(Lattice, DeterministicForASeed) {
  auto s = ReadClosedSurface(TestAsset("sphere.off"));
  ASSERT_TRUE(s.ok()) << s.status();
  LatticeOptions o;
  o.spacing = 0.15;
  o.seed = 42;
  auto a = FillSurface(*s, o), b = FillSurface(*s, o);
  o.parallel = false;
  auto c = FillSurface(*s, o);
  o.seed = 43;
  auto d = FillSurface(*s, o);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok() && d.ok());
  ASSERT_GT(a->size(), 100u);
  auto same = [](const std::vector<Vec3d>& x, const std::vector<Vec3d>& y) {
    if (x.size() != y.size()) return false;
    for (size_t i = 0; i < x.size(); ++i)
      if (x[i].x != y[i].x || x[i].y != y[i].y || x[i].z != y[i].z) return false;
    return true;
  };
  EXPECT_TRUE(same(*a, *b));
  EXPECT_TRUE(same(*a, *c));  // thread count does not matter
  EXPECT_FALSE(same(*a, *d));
  LatticeOptions bad;
  EXPECT_EQ(Message(FillSurface(*s, bad).status()), "lattice spacing must be positive, got 0");
}

TEST(Surface, OpenSurfaceRejected) {
  ClosedSurface s;
  s.V = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  s.F = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}};  // tetrahedron missing face (1, 2, 3)
  EXPECT_EQ(Message(ValidateClosedSurface(s)), "surface edge (1, 3) of triangle 1: no opposite triangle (surface not closed)");
  s.F.push_back({1, 2, 3});
  EXPECT_TRUE(ValidateClosedSurface(s).ok());
  EXPECT_DOUBLE_EQ(SurfaceVolume(s), 1.0 / 6.0);
  EXPECT_EQ(ReadClosedSurface("/nonexistent/x.off").status().code(), absl::StatusCode::kNotFound);
}

// PLY headers that CGAL's reader would misread (a property before any element: found by
// tests/fuzz; an integer vertex coordinate: found by tests/fuzz, read through a null pointer;
// a signed list length; a halfedge element) are refused first, naming the line; a plain PLY
// still reads.
TEST(Surface, PlyHeadersTheReaderWouldMisreadAreRefused) {
  const std::string dir = ::testing::TempDir() + "/shardmesh_ply_";
  const std::string tail =
      "element face 4\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  auto read = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + name) << text;
    return ReadClosedSurface(dir + name);
  };
  auto good = read("good.ply", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                               "property double z\n" + tail);
  ASSERT_TRUE(good.ok()) << good.status();
  EXPECT_EQ(good->F.size(), 4u);
  EXPECT_EQ(Message(read("a.ply", "ply\nformat ascii 1.0\nproperty float w\nelement vertex 4\nproperty float x\n"
                                  "property float y\nproperty float z\n" + tail).status()),
            dir + "a.ply:3: PLY property before any element");
  // The second line is the format line to the reader, whatever it says (found by tests/fuzz).
  EXPECT_EQ(Message(read("a2.ply", "ply\nend_header ascii 1.0\nproperty float w\nelement vertex 4\nproperty float x\n"
                                   "property float y\nproperty float z\n" + tail).status()),
            dir + "a2.ply:3: PLY property before any element");
  EXPECT_EQ(Message(read("b.ply", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                                  "property uchar z\n" + tail).status()),
            dir + "b.ply:6: PLY vertex coordinate z of type 'uchar' (float or double expected)");
  EXPECT_EQ(Message(read("c.ply", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                                  "property list uchar float z\n" + tail).status()),
            dir + "c.ply:6: PLY vertex coordinate z of type 'list' (float or double expected)");
  std::string d = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n" + tail;
  d.replace(d.find("list uchar int"), 14, "list int int");
  EXPECT_EQ(Message(read("d.ply", d).status()), dir + "d.ply:8: PLY list length of type 'int' (uchar or ushort expected)");
  EXPECT_EQ(Message(read("e.ply", "ply\nformat ascii 1.0\nelement halfedge 0\nproperty float source\n"
                                  "element vertex 4\nproperty float x\nproperty float y\nproperty float z\n" + tail).status()),
            dir + "e.ply:3: PLY halfedge elements are not read");
  // Counts: "-1" items, and items without a property (the reader would loop forever).
  EXPECT_EQ(Message(read("f.ply", "ply\nformat ascii 1.0\nelement vertex -1\nproperty float x\nproperty float y\n"
                                  "property float z\n" + tail).status()),
            dir + "f.ply:3: PLY element vertex of 18446744073709551615 items in a file of 211 bytes");
  EXPECT_EQ(Message(read("g.ply", "ply\nformat ascii 1.0\nelement junk 3\nelement vertex 4\nproperty float x\n"
                                  "property float y\nproperty float z\n" + tail).status()),
            dir + "g.ply:3: PLY element junk has 3 items and no property");
}

// OFF counts past what the file can hold (the reader resizes to them as read: a facet of 2^62
// vertices threw out of it, found by tests/fuzz; 10^9 vertices would take 24 GB) are refused.
TEST(Surface, OffCountsPastTheFileAreRefused) {
  const std::string dir = ::testing::TempDir() + "/shardmesh_off_";
  auto read = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + name) << text;
    return ReadClosedSurface(dir + name);
  };
  const std::string faces = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  auto good = read("good.off", "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n" + faces);
  ASSERT_TRUE(good.ok()) << good.status();
  EXPECT_EQ(Message(read("a.off", "OFF\n1000000000 4 0\n0 0 0\n").status()),
            dir + "a.off: OFF counts of 1000000000 vertices and 4 facets in a file of 25 bytes");
  EXPECT_EQ(Message(read("b.off", "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n1000000000 0 2 1\n").status()),
            dir + "b.off: a count of 1000000000 in a file of 51 bytes");
}

// Colours, normals and texture coordinates of OFF files are not read (CGAL's reader reads a
// colour past a facet line's end: found by tests/fuzz): COFF and NOFF read as OFF, whatever
// follows a vertex's x y z or a facet's indices; binary files with them are refused.
TEST(Surface, OffPrefixesAreReadAsPlainOff) {
  const std::string dir = ::testing::TempDir() + "/shardmesh_coff_";
  auto read = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + name) << text;
    return ReadClosedSurface(dir + name);
  };
  for (const char* head : {"COFF", "# comment\nCNOFF", "STCNOFF"}) {
    auto s = read("a.off", std::string(head) + "\n4 4 0\n0 0 0 255 0 0\n1 0 0 0.5\n0 1 0\n0 0 1 1 2 3 4 5 6\n"
                                               "3 0 2 1 255\n3 0 1 3 1 2\n3 0 3 2\n3 1 2 3 0.1 0.2 0.3 0.4\n");
    ASSERT_TRUE(s.ok()) << head << ": " << s.status();
    EXPECT_EQ(s->V.size(), 4u);
    EXPECT_EQ(s->V[3].z, 1.0);
    EXPECT_EQ(s->F.size(), 4u);
  }
  EXPECT_EQ(Message(read("b.off", "NOFF BINARY\n").status()),
            dir + "b.off: binary OFF with colours, normals or texture coordinates (NOFF) is not read");
  // The edge count, unused, which CGAL doubles in an int (found by tests/fuzz).
  EXPECT_EQ(Message(read("c.off", "OFF\n4 4 1600482916\n").status()), dir + "c.off: OFF edge count 1600482916 out of range");
  EXPECT_EQ(Message(read("e.off", "OFF\n4000000000 4 0\n").status()),
            dir + "e.off: OFF counts of 4000000000 vertices and 4 facets in a file of 19 bytes");
  EXPECT_EQ(Message(read("d.off", std::string("OFF BINARY\n\0\0\0\4\0\0\0\4\x7f\0\0\0", 23)).status()),
            dir + "d.off: OFF edge count 2130706432 out of range");
}

// The acceptance test of the surface builder.
TEST(BuildFromSurface, Armadillo50k) {
  auto s = ReadClosedSurface(TestAsset("armadillo.off"));
  ASSERT_TRUE(s.ok()) << s.status();
  const double V = SurfaceVolume(*s), A = SurfaceArea(*s);
  ASSERT_GT(V, 0);
  LatticeOptions o;
  o.spacing = std::cbrt(V / 50000.0);
  o.seed = 1;
  MeshReport rep;
  auto t0 = std::chrono::steady_clock::now();
  auto m = BuildFromSurface(*s, o, &rep);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(m.ok()) << m.status();
  for (const auto& n : rep.notes) std::printf("  %s\n", n.c_str());
  const MeshQuality q = ComputeQuality(*m);
  std::printf("  armadillo: h %.4g, %lld particles, %lld tets, %lld boundary faces, volume %.6g (surface %.6g, "
              "area %.6g), min dihedral %.2f deg, %lld slivers < 5 deg, %.2f s\n",
              o.spacing, (long long)q.particles, (long long)q.tets, (long long)q.boundary_faces, q.volume, V, A,
              q.min_dihedral_deg, (long long)q.slivers, secs);
  EXPECT_GT(q.particles, 40000);
  EXPECT_LT(q.particles, 60000);
  EXPECT_EQ(q.unreferenced_particles, 0);
  ExpectPositive(*m);
  EXPECT_EQ(ExpectClosedOrientedBoundary(*m), q.boundary_faces);
  // Volume: the particles sit inside the surface, on average h/2 deep at the boundary, so the
  // tets miss a layer of about A h / 2 (centroid carving puts some of it back). The measured
  // shortfall is below that bound, and the mesh never exceeds the surface by more than a
  // small fraction of that layer.
  EXPECT_LT(V - q.volume, 0.5 * A * o.spacing);
  EXPECT_GT(V - q.volume, -0.05 * A * o.spacing);
}

}  // namespace
}  // namespace shardmesh
