// FinalizeRestMesh: every derived array on a 2-tet example, and every rejected input.
#include "core/mesh/RestMesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace shardmesh {
namespace {

// Two positively oriented tets sharing face (1, 2, 3).
std::vector<Vec3d> FivePoints() { return {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}}; }
std::vector<Tet> TwoTets() { return {{0, 1, 2, 3}, {1, 2, 3, 4}}; }

std::string Message(const Status& s) { return std::string(s.message()); }

TEST(FinalizeRestMesh, TwoTetsDerivedArraysExact) {
  MeshReport rep;
  auto m = FinalizeRestMesh(FivePoints(), TwoTets(), {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->edges, (std::vector<Edge>{{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {1, 4}, {2, 3}, {2, 4}, {3, 4}}));
  EXPECT_EQ(m->tet_edges, (std::vector<std::array<int32_t, 6>>{{0, 1, 2, 3, 4, 6}, {3, 4, 5, 6, 7, 8}}));
  EXPECT_EQ(m->faces, (std::vector<Face>{{0, 1, 2}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}, {1, 2, 4}, {1, 3, 4}, {2, 3, 4}}));
  EXPECT_EQ(m->tet_faces, (std::vector<std::array<int32_t, 4>>{{3, 2, 1, 0}, {6, 5, 4, 3}}));
  EXPECT_EQ(m->face_tets,
            (std::vector<std::array<int32_t, 2>>{{0, -1}, {0, -1}, {0, -1}, {0, 1}, {1, -1}, {1, -1}, {1, -1}}));
  EXPECT_EQ(m->face_boundary, (std::vector<uint8_t>{1, 1, 1, 0, 1, 1, 1}));
  EXPECT_EQ(m->adj_offsets, (std::vector<int32_t>{0, 3, 7, 11, 15, 18}));
  EXPECT_EQ(m->adj, (std::vector<int32_t>{1, 2, 3, 0, 2, 3, 4, 0, 1, 3, 4, 0, 1, 2, 4, 1, 2, 3}));
  EXPECT_EQ(m->bonds, m->edges);
  EXPECT_EQ(m->edge_bond, (std::vector<int32_t>{0, 1, 2, 3, 4, 5, 6, 7, 8}));
  EXPECT_EQ(m->bond_edge, m->edge_bond);
  EXPECT_EQ(m->bond_adj_offsets, m->adj_offsets);
  EXPECT_EQ(m->bond_adj, m->adj);
  EXPECT_EQ(m->bond_adj_id, (std::vector<int32_t>{0, 1, 2, 0, 3, 4, 5, 1, 3, 6, 7, 2, 4, 6, 8, 5, 7, 8}));
  EXPECT_EQ(rep.inverted_fixed, 0);
  EXPECT_EQ(rep.unreferenced_particles, 0);
  EXPECT_EQ(m->FindEdge(4, 2), 7);
  EXPECT_EQ(m->FindEdge(2, 4), 7);
  EXPECT_EQ(m->FindEdge(0, 4), -1);
  EXPECT_EQ(m->FindEdge(0, 0), -1);
  EXPECT_EQ(m->FindEdge(0, 99), -1);
  EXPECT_DOUBLE_EQ(m->Volume(), 0.5);
  EXPECT_DOUBLE_EQ(m->MeanEdgeLength(), (3.0 + 6.0 * std::sqrt(2.0)) / 9.0);
}

TEST(FinalizeRestMesh, InvertedTetIsFixedAndCounted) {
  MeshReport rep;
  auto m = FinalizeRestMesh(FivePoints(), {{0, 1, 2, 3}, {2, 1, 3, 4}}, {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(rep.inverted_fixed, 1);
  EXPECT_EQ(m->tets[1], (Tet{2, 1, 4, 3}));
  for (const Tet& t : m->tets) EXPECT_GT(Det(m->X[t[0]], m->X[t[1]], m->X[t[2]], m->X[t[3]]), 0);
  EXPECT_DOUBLE_EQ(m->Volume(), 0.5);
}

TEST(FinalizeRestMesh, UnreferencedParticlesReported) {
  auto X = FivePoints();
  X.push_back({5, 5, 5});
  X.push_back({6, 5, 5});
  MeshReport rep;
  auto m = FinalizeRestMesh(X, TwoTets(), {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(rep.unreferenced_particles, 2);
  ASSERT_EQ(rep.notes.size(), 1u);
  EXPECT_EQ(rep.notes[0], "2 particles in no tet (first: particle 5)");
  EXPECT_EQ(m->adj_offsets.size(), 8u);
}

TEST(FinalizeRestMesh, UserBondsSupersetMapsEdges) {
  // Edges in reverse order, pairs given (hi, lo), plus the non-edge (0, 4) as bond 0.
  std::vector<Edge> bonds = {{4, 0}, {4, 3}, {4, 2}, {3, 2}, {4, 1}, {3, 1}, {2, 1}, {3, 0}, {2, 0}, {1, 0}};
  auto m = FinalizeRestMesh(FivePoints(), TwoTets(), bonds);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->num_bonds(), 10);
  EXPECT_EQ(m->bonds[0], (Edge{0, 4}));
  EXPECT_EQ(m->bonds[1], (Edge{3, 4}));
  EXPECT_EQ(m->edge_bond, (std::vector<int32_t>{9, 8, 7, 6, 5, 4, 3, 2, 1}));
  EXPECT_EQ(m->bond_edge, (std::vector<int32_t>{-1, 8, 7, 6, 5, 4, 3, 2, 1, 0}));
  // Particle 0's bonds: 1 (bond 9), 2 (8), 3 (7), 4 (0).
  EXPECT_EQ(m->bond_adj_offsets, (std::vector<int32_t>{0, 4, 8, 12, 16, 20}));
  EXPECT_EQ(std::vector<int32_t>(m->bond_adj.begin(), m->bond_adj.begin() + 4), (std::vector<int32_t>{1, 2, 3, 4}));
  EXPECT_EQ(std::vector<int32_t>(m->bond_adj_id.begin(), m->bond_adj_id.begin() + 4), (std::vector<int32_t>{9, 8, 7, 0}));
  EXPECT_EQ(m->FindEdge(0, 4), -1);  // a bond, not an edge
  EXPECT_EQ(m->FindEdge(3, 4), 8);
}

TEST(FinalizeRestMesh, BondsMissingAnEdgeNamesIt) {
  std::vector<Edge> bonds = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {1, 4}, {2, 3}, {3, 4}};  // no (2, 4)
  auto m = FinalizeRestMesh(FivePoints(), TwoTets(), bonds);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Message(m.status()), "edge 7 (2, 4) of tet 1 is not a bond (bonds must contain every mesh edge)");
}

TEST(FinalizeRestMesh, BadBonds) {
  auto edges = FinalizeRestMesh(FivePoints(), TwoTets())->edges;
  auto with = [&](Edge extra) {
    auto b = edges;
    b.push_back(extra);
    return Message(FinalizeRestMesh(FivePoints(), TwoTets(), b).status());
  };
  EXPECT_EQ(with({2, 9}), "bond 9: particle 9 out of range [0, 5)");
  EXPECT_EQ(with({3, 3}), "bond 9: both ends are particle 3");
  EXPECT_EQ(with({4, 2}), "bond 9 (2, 4) duplicates bond 7");
}

TEST(FinalizeRestMesh, NonFiniteCoordinate) {
  auto X = FivePoints();
  X[3].y = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(Message(FinalizeRestMesh(X, TwoTets()).status()), "particle 3: coordinate y is NaN");
  X = FivePoints();
  X[4].z = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(Message(FinalizeRestMesh(X, TwoTets()).status()), "particle 4: coordinate z is -inf");
}

TEST(FinalizeRestMesh, IndexOutOfRange) {
  EXPECT_EQ(Message(FinalizeRestMesh(FivePoints(), {{0, 1, 2, 3}, {1, 2, 3, 7}}).status()),
            "tet 1: vertex 3 = 7 out of range [0, 5)");
  EXPECT_EQ(Message(FinalizeRestMesh(FivePoints(), {{-1, 1, 2, 3}}).status()),
            "tet 0: vertex 0 = -1 out of range [0, 5)");
}

TEST(FinalizeRestMesh, RepeatedVertex) {
  EXPECT_EQ(Message(FinalizeRestMesh(FivePoints(), {{0, 1, 2, 3}, {1, 2, 4, 2}}).status()),
            "tet 1: particle 2 repeated (vertices 1 and 3)");
}

TEST(FinalizeRestMesh, DuplicateTets) {
  // A copy with the vertices permuted (still positive): next to tet 1 (3 tets on a face)...
  EXPECT_EQ(Message(FinalizeRestMesh(FivePoints(), {{0, 1, 2, 3}, {1, 2, 3, 4}, {1, 0, 3, 2}}).status()),
            "tet 2 duplicates tet 0 (particles 0, 1, 2, 3)");
  // ...and alone (every face in exactly two tets).
  EXPECT_EQ(Message(FinalizeRestMesh(FivePoints(), {{0, 1, 2, 3}, {2, 3, 0, 1}}).status()),
            "tet 1 duplicates tet 0 (particles 0, 1, 2, 3)");
}

TEST(FinalizeRestMesh, ZeroVolume) {
  auto X = FivePoints();
  X[4] = {0.5, 0.5, 0};  // in the plane of 0, 1, 2
  auto s = FinalizeRestMesh(X, {{0, 1, 2, 3}, {0, 1, 2, 4}}).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Message(s).rfind("tet 1 (0, 1, 2, 4): zero volume", 0), 0u) << Message(s);
  // Tiny but well-shaped is fine: the bound is relative to the tet's size.
  std::vector<Vec3d> tiny = {{0, 0, 0}, {1e-9, 0, 0}, {0, 1e-9, 0}, {0, 0, 1e-9}};
  EXPECT_TRUE(FinalizeRestMesh(tiny, {{0, 1, 2, 3}}).ok());
}

TEST(FinalizeRestMesh, OverlappingTetsOnOneFace) {
  auto X = FivePoints();
  X.push_back({0.8, 0.8, 0.8});
  EXPECT_EQ(Message(FinalizeRestMesh(X, {{0, 1, 2, 3}, {1, 2, 3, 4}, {1, 2, 3, 5}}).status()),
            "face (1, 2, 3) is shared by 3 tets (0, 1, 2): the tets overlap");
}

TEST(FinalizeRestMesh, NoTets) {
  EXPECT_EQ(Message(FinalizeRestMesh(FivePoints(), {}).status()), "rest mesh has no tets (5 particles)");
}

// A 4 x 4 x 4 block of cubes, 6 tets a cube (Kuhn): exact counts follow from Euler's formula.
TEST(FinalizeRestMesh, KuhnBlockCounts) {
  const int n = 4;
  std::vector<Vec3d> X;
  auto id = [&](int i, int j, int k) { return int32_t(i + (n + 1) * (j + (n + 1) * k)); };
  for (int k = 0; k <= n; ++k)
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) X.push_back({double(i), double(j), double(k)});
  std::vector<Tet> tets;
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        for (const auto& p : perms) {
          int c[3] = {i, j, k};
          Tet t;
          t[0] = id(c[0], c[1], c[2]);
          for (int s = 0; s < 3; ++s) {
            ++c[p[s]];
            t[size_t(s + 1)] = id(c[0], c[1], c[2]);
          }
          tets.push_back(t);
        }
  MeshReport rep;
  auto m = FinalizeRestMesh(X, tets, {}, &rep);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(rep.inverted_fixed, 192);  // odd permutations come out negative
  EXPECT_EQ(m->num_tets(), 384);
  // Edges: 3 n (n+1)^2 axis + 3 n^2 (n+1) face diagonals + n^3 body diagonals.
  EXPECT_EQ(m->num_edges(), 3 * 4 * 25 + 3 * 16 * 5 + 64);
  // Euler for a ball: V - E + F - T = 1.
  EXPECT_EQ(m->num_particles() - m->num_edges() + m->num_faces() - m->num_tets(), 1);
  int64_t boundary = 0;
  for (uint8_t b : m->face_boundary) boundary += b;
  EXPECT_EQ(boundary, 6 * 16 * 2);
  EXPECT_NEAR(m->Volume(), 64.0, 1e-12);
  for (int32_t f = 0; f < m->num_faces(); ++f) {
    const auto& ft = m->face_tets[f];
    for (int s = 0; s < 2; ++s) {
      if (ft[s] < 0) continue;
      const auto& tf = m->tet_faces[ft[s]];
      EXPECT_NE(std::find(tf.begin(), tf.end(), f), tf.end());
    }
  }
}

}  // namespace
}  // namespace shardmesh
