// Session creation forms and options: a session created from a rest-mesh file's content
// serves exactly what one created from particles + tets serves; per-edge cut points
// (ARRAY_CUT_T) move the edge vertices to X_lo + t (X_hi - X_lo) as the proto documents, and
// bad values are refused naming the entry, creating nothing.
#include "ServiceTestUtil.h"

#include "core/io/RestMeshFile.h"

#include <cmath>
#include <limits>
#include <random>

namespace shardmesh::testing {
namespace {

std::vector<Surface> Serve(client::Client& c, const client::SessionSpec& spec, const Frames& f,
                           std::string* mesh_notes = nullptr) {
  auto s = c.CreateSession(spec);
  EXPECT_TRUE(s.ok()) << s.status();
  if (!s.ok()) return {};
  if (mesh_notes)
    for (const auto& n : (*s)->Info()->mesh_notes()) *mesh_notes += n + "\n";
  EXPECT_TRUE((*s)->OpenStream().ok());
  std::vector<Surface> out;
  for (size_t k = 0; k < f.x.size(); ++k) {
    EXPECT_TRUE((*s)->SendFrame(int64_t(k), f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    Surface got;
    Status st = (*s)->ReceiveSurface(&got);
    EXPECT_TRUE(st.ok()) << st;
    out.push_back(std::move(got));
  }
  EXPECT_TRUE((*s)->CloseStream().ok());
  EXPECT_TRUE((*s)->Close().ok());
  return out;
}

TEST(SessionOptions, MeshFileSessionMatchesParticlesAndTets) {
  const SyntheticScene& sc = SmallScene();
  const Frames f = SceneFrames(sc);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel(), 4096);  // the file travels in several chunks
  const std::vector<Surface> from_arrays = Serve(c, SpecOf(*sc.mesh), f);
  auto bytes = RestMeshToBytes(*sc.mesh);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  ASSERT_GT(bytes->size(), 4096u);
  client::SessionSpec spec;
  spec.mesh_file = *bytes;
  const std::vector<Surface> from_file = Serve(c, spec, f);
  ASSERT_EQ(from_file.size(), f.x.size());
  for (size_t k = 0; k < f.x.size(); ++k) ExpectSameSurface(from_arrays[k], from_file[k], "frame " + std::to_string(k));
  const std::vector<Surface> ref = Reference(sc, f);
  for (size_t k = 0; k < f.x.size(); ++k) ExpectSameSurface(ref[k], from_file[k], "library, frame " + std::to_string(k));
  // A corrupt file and a file together with particles are refused, naming what was wrong.
  spec.mesh_file[spec.mesh_file.size() / 2] ^= 0x5a;
  spec.mesh_file.resize(spec.mesh_file.size() / 2);
  auto bad = c.CreateSession(spec);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument) << bad.status();
  EXPECT_NE(std::string(bad.status().message()).find("ARRAY_MESH_FILE"), std::string::npos) << bad.status();
  spec = SpecOf(*sc.mesh);
  spec.mesh_file = *bytes;
  auto both = c.CreateSession(spec);
  EXPECT_EQ(both.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(both.status().message()).find("either a rest-mesh file"), std::string::npos);
  EXPECT_EQ(c.ListSessions()->sessions_size(), 0);
}

/// Random cut parameters in [0.1, 0.9], one per mesh edge.
std::vector<float> RandomCuts(const RestMesh& m) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.1f, 0.9f);
  std::vector<float> t(size_t(m.num_edges()));
  for (float& x : t) x = u(rng);
  return t;
}

TEST(SessionOptions, CutPointsMoveEdgeVerticesAsDocumented) {
  const SyntheticScene& sc = SmallScene();
  const RestMesh& m = *sc.mesh;
  const Frames f = SceneFrames(sc);
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  client::SessionSpec spec = SpecOf(m);
  spec.options.set_send_rest(true);
  const std::vector<Surface> mid = Serve(c, spec, f);
  // All t = 1/2 is the default exactly.
  spec.cut_t.assign(size_t(m.num_edges()), 0.5f);
  const std::vector<Surface> half = Serve(c, spec, f);
  for (size_t k = 0; k < f.x.size(); ++k) ExpectSameSurface(mid[k], half[k], "t = 1/2, frame " + std::to_string(k));
  // Random t: the library with the same cut_t gives the same vertices (positions, normals).
  spec.cut_t = RandomCuts(m);
  const std::vector<Surface> cut = Serve(c, spec, f);
  ExtractOptions o;
  o.backend = BackendChoice::Cpu;
  o.cut_t = spec.cut_t;
  auto ex = Extractor::Create(sc.mesh, o);
  ASSERT_TRUE(ex.ok()) << ex.status();
  for (size_t k = 0; k < f.x.size(); ++k) {
    ASSERT_TRUE((*ex)->Feed(f.x[k].data(), f.x[k].size(), f.broken[k]).ok());
    ExpectSameSurface((*ex)->surface(), cut[k], "cut_t, frame " + std::to_string(k));
  }
  // Same topology and vertex identities as t = 1/2; each edge vertex's rest point moves from
  // the midpoint to X_lo + t (X_hi - X_lo), every other vertex stays where it was.
  const Surface& a = mid.back();
  const Surface& b = cut.back();
  ASSERT_EQ(a.indices, b.indices);
  ASSERT_EQ(a.owner, b.owner);
  int64_t edge_vertices = 0, moved = 0;
  for (size_t v = 0; v < a.num_vertices(); ++v) {
    const int32_t o1 = a.owner[v];
    const float* ra = &a.rest[3 * v];
    const float* rb = &b.rest[3 * v];
    int32_t edge = -1;
    for (int32_t k = m.adj_offsets[size_t(o1)]; k < m.adj_offsets[size_t(o1) + 1] && edge < 0; ++k) {
      const int32_t j = m.adj[size_t(k)];
      const Vec3d midp = 0.5 * (m.X[size_t(o1)] + m.X[size_t(j)]);
      if (float(midp.x) == ra[0] && float(midp.y) == ra[1] && float(midp.z) == ra[2]) edge = m.FindEdge(o1, j);
    }
    if (edge < 0) {
      for (int c3 = 0; c3 < 3; ++c3) EXPECT_EQ(ra[c3], rb[c3]) << "vertex " << v;
      continue;
    }
    ++edge_vertices;
    const Vec3d lo = m.X[size_t(m.edges[size_t(edge)][0])], hi = m.X[size_t(m.edges[size_t(edge)][1])];
    const Vec3d want = lo + double(spec.cut_t[size_t(edge)]) * (hi - lo);
    for (int c3 = 0; c3 < 3; ++c3) EXPECT_NEAR(rb[c3], want[c3], 1e-6) << "vertex " << v << " edge " << edge;
    moved += (rb[0] != ra[0] || rb[1] != ra[1] || rb[2] != ra[2]);
  }
  EXPECT_GT(edge_vertices, 0);
  EXPECT_EQ(moved, edge_vertices);
  // World positions move too (x = R_owner (p_rest - X_owner) + x_owner).
  EXPECT_NE(a.positions, b.positions);
}

TEST(SessionOptions, BadCutPointsAreRefusedNamingTheEntry) {
  const SyntheticScene& sc = SmallScene();
  const RestMesh& m = *sc.mesh;
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  auto expect = [&](client::SessionSpec spec, const std::string& needle) {
    auto s = c.CreateSession(spec);
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument) << s.status();
    EXPECT_NE(std::string(s.status().message()).find(needle), std::string::npos) << s.status();
  };
  client::SessionSpec spec = SpecOf(m);
  spec.cut_t = RandomCuts(m);
  for (float bad : {0.f, 1.f, -0.25f, 1.5f, std::numeric_limits<float>::quiet_NaN(),
                    std::numeric_limits<float>::infinity()}) {
    client::SessionSpec s2 = spec;
    s2.cut_t[7] = bad;
    expect(s2, "ARRAY_CUT_T entry 7");
  }
  {
    client::SessionSpec s2 = spec;
    s2.cut_t.pop_back();
    expect(s2, "ARRAY_CUT_T holds " + std::to_string(m.num_edges() - 1) + " values, the rest mesh has " +
                   std::to_string(m.num_edges()) + " edges");
  }
  {
    client::SessionSpec s2;
    s2.X = m.X;
    s2.cut_t = spec.cut_t;  // no tets: the edges are not known to the client
    expect(s2, "per-edge cut points need explicit tets");
  }
  EXPECT_EQ(c.ListSessions()->sessions_size(), 0);
  EXPECT_EQ(srv->service().stats().sessions_created.load(), 0);
}

}  // namespace
}  // namespace shardmesh::testing
