// Per-vertex attributes beyond the geometry. Piece ids (core/extract/Pieces.h): the pieces
// are the components of the intact bonds; a piece that falls apart keeps its id on the part
// with its smallest particle and the other parts get new ids, never reused; the result is the
// same run to run, after a save and restore, and on the surface every vertex carries its
// owner's piece. Velocities (SetVelocity): the exact rigid motion of each vertex since the
// frame before, 0 on a vertex's first frame.
#include "core/extract/Extractor.h"
#include "core/extract/Pieces.h"
#include "core/scenes/Synthetic.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <numeric>
#include <cmath>
#include <functional>
#include <random>

namespace shardmesh::testing {
namespace {

RestMesh Block(int n) {
  auto m = BlockLattice(n, n, n, 1.0, 0.2, 11);
  EXPECT_TRUE(m.ok()) << m.status();
  return std::move(m).value();
}

/// The components of the intact bonds, as the set of particles of each.
std::vector<int32_t> Components(const RestMesh& m, const std::vector<uint8_t>& broken) {
  std::vector<int32_t> p(size_t(m.num_particles()));
  std::iota(p.begin(), p.end(), 0);
  std::function<int32_t(int32_t)> find = [&](int32_t a) { return p[size_t(a)] == a ? a : p[size_t(a)] = find(p[size_t(a)]); };
  for (size_t b = 0; b < m.bonds.size(); ++b)
    if (!broken[b]) p[size_t(find(m.bonds[b][0]))] = find(m.bonds[b][1]);
  std::vector<int32_t> root(p.size());
  for (size_t i = 0; i < p.size(); ++i) root[i] = find(int32_t(i));
  return root;
}

TEST(Pieces, ASplitKeepsTheIdOnThePartWithTheSmallestParticle) {
  const RestMesh m = Block(6);
  std::vector<uint8_t> broken(m.bonds.size(), 0);
  PieceTracker t;
  t.Reset(m, broken);
  EXPECT_EQ(t.next_id(), 1);
  // Cut at x = 2.5: particle 0 (at the origin corner) is on the low side.
  auto cut = [&](double x0, std::vector<int32_t>* newly) {
    for (size_t b = 0; b < m.bonds.size(); ++b) {
      const double xa = m.X[size_t(m.bonds[b][0])].x, xb = m.X[size_t(m.bonds[b][1])].x;
      if (!broken[b] && (xa < x0) != (xb < x0)) {
        broken[b] = 1;
        newly->push_back(int32_t(b));
      }
    }
  };
  std::vector<int32_t> newly;
  cut(2.5, &newly);
  ASSERT_TRUE(t.Update(m, broken, newly));
  EXPECT_EQ(t.next_id(), 2);
  for (int32_t i = 0; i < m.num_particles(); ++i) EXPECT_EQ(t.piece()[size_t(i)], m.X[size_t(i)].x < 2.5 ? 0 : 1) << i;
  // Cut the high side at x = 4.5: its smallest particle is on the low side of that cut.
  newly.clear();
  cut(4.5, &newly);
  ASSERT_TRUE(t.Update(m, broken, newly));
  EXPECT_EQ(t.next_id(), 3);
  for (int32_t i = 0; i < m.num_particles(); ++i) {
    const double x = m.X[size_t(i)].x;
    EXPECT_EQ(t.piece()[size_t(i)], x < 2.5 ? 0 : x < 4.5 ? 1 : 2) << i;
  }
  // Breaking bonds inside a piece that still holds changes nothing.
  newly.clear();
  for (size_t b = 0; b < m.bonds.size() && newly.size() < 3; ++b)
    if (!broken[b] && m.X[size_t(m.bonds[b][0])].x < 2.0 && m.X[size_t(m.bonds[b][1])].x < 2.0 &&
        m.X[size_t(m.bonds[b][0])].y > 1.5 && m.X[size_t(m.bonds[b][0])].y < 4.5) {
      broken[b] = 1;
      newly.push_back(int32_t(b));
    }
  const uint64_t v = t.version();
  EXPECT_FALSE(t.Update(m, broken, newly));
  EXPECT_EQ(t.version(), v);
}

// Random breaks, many frames: after each, the ids partition the particles exactly as the
// components do; an old piece's id stays on the part holding its smallest particle; every
// other part's id is new.
TEST(Pieces, RandomBreaksMatchTheComponentsAndFollowTheRule) {
  const RestMesh m = Block(7);
  std::mt19937 rng(5);
  std::vector<uint8_t> broken(m.bonds.size(), 0);
  PieceTracker t;
  t.Reset(m, broken);
  std::vector<int32_t> order(m.bonds.size());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  size_t next = 0;
  int splits = 0;
  for (int frame = 0; frame < 60 && next < order.size(); ++frame) {
    const std::vector<int32_t> before = t.piece();
    const int32_t ids_before = t.next_id();
    std::map<int32_t, int32_t> old_min;  // id -> smallest particle
    for (int32_t i = 0; i < m.num_particles(); ++i) old_min.emplace(before[size_t(i)], i);
    std::vector<int32_t> newly;
    if (frame % 3 == 1) {  // two or three random planes at once: a piece in several parts in one frame
      std::uniform_real_distribution<double> u(-1, 1), at(1, 6);
      for (int p = 0; p < 2 + frame % 2; ++p) {
        const Vec3d nrm{u(rng), u(rng), u(rng)};
        const double d = at(rng) * std::sqrt(Dot(nrm, nrm));
        for (size_t b = 0; b < m.bonds.size(); ++b) {
          const bool sa = Dot(nrm, m.X[size_t(m.bonds[b][0])]) < d, sb = Dot(nrm, m.X[size_t(m.bonds[b][1])]) < d;
          if (!broken[b] && sa != sb) {
            broken[b] = 1;
            newly.push_back(int32_t(b));
          }
        }
      }
    }
    for (int k = 0; k < 40 && next < order.size(); ++k, ++next) {
      if (broken[size_t(order[next])]) continue;
      broken[size_t(order[next])] = 1;
      newly.push_back(order[next]);
    }
    t.Update(m, broken, newly);
    const std::vector<int32_t> root = Components(m, broken);
    std::map<int32_t, int32_t> id_of_root, root_of_id;
    for (int32_t i = 0; i < m.num_particles(); ++i) {
      const int32_t id = t.piece()[size_t(i)], r = root[size_t(i)];
      ASSERT_EQ(id_of_root.emplace(r, id).first->second, id) << "a component with two ids";
      ASSERT_EQ(root_of_id.emplace(id, r).first->second, r) << "an id on two components";
    }
    for (int32_t i = 0; i < m.num_particles(); ++i) {
      const int32_t id = t.piece()[size_t(i)];
      if (id != before[size_t(i)]) {
        ASSERT_GE(id, ids_before) << "an id moved to another old piece's part";
        ++splits;
      }
    }
    for (const auto& [id, first] : old_min) EXPECT_EQ(t.piece()[size_t(first)], id) << "frame " << frame;
  }
  EXPECT_GT(t.next_id(), 20);
  EXPECT_GT(splits, 20);
}

// On the extractor's surface: each vertex carries its owner's piece; the fragments of a
// FragmentedBlock come out as pieces once parted; the same ids on two runs and after a save and
// restore into a fresh extractor.
TEST(Pieces, SurfaceCarriesTheOwnersPieceDeterministically) {
  auto sc = FragmentedBlock(10, 5, 5, 3);
  ASSERT_TRUE(sc.ok()) << sc.status();
  auto run = [&](int frames, std::unique_ptr<Extractor>* keep) {
    auto ex = Extractor::Create(sc->mesh, ExtractOptions{});
    EXPECT_TRUE(ex.ok()) << ex.status();
    std::vector<Surface> out;
    for (int f = 0; f < frames; ++f) {
      std::vector<float> x;
      std::vector<int32_t> broken;
      sc->frame(f, x, broken);
      EXPECT_TRUE((*ex)->Feed(x.data(), x.size(), broken).ok());
      out.push_back((*ex)->surface());
    }
    if (keep) *keep = std::move(*ex);
    return out;
  };
  const std::vector<Surface> a = run(sc->num_frames, nullptr), b = run(sc->num_frames, nullptr);
  for (size_t f = 0; f < a.size(); ++f) {
    ASSERT_EQ(a[f].piece.size(), a[f].num_vertices());
    EXPECT_EQ(a[f].piece, b[f].piece) << f;
  }
  // The ids are the components of the broken bonds (a Voronoi fragment of the lattice may
  // have a bit that only a cut bond held: a piece of its own), each inside one true fragment.
  const Surface& last = a.back();
  std::vector<uint8_t> broken(sc->mesh->bonds.size(), 0);
  for (int f = 0; f < sc->num_frames; ++f) {
    std::vector<float> x;
    std::vector<int32_t> listed;
    sc->frame(f, x, listed);
    for (int32_t bd : listed) broken[size_t(bd)] = 1;
  }
  const std::vector<int32_t> root = Components(*sc->mesh, broken);
  std::map<int32_t, int32_t> r2i, i2r, i2t;
  for (size_t v = 0; v < last.num_vertices(); ++v) {
    const int32_t r = root[size_t(last.owner[v])], id = last.piece[v], tp = sc->piece[size_t(last.owner[v])];
    EXPECT_EQ(r2i.emplace(r, id).first->second, id);
    EXPECT_EQ(i2r.emplace(id, r).first->second, r);
    EXPECT_EQ(i2t.emplace(id, tp).first->second, tp);
  }
  EXPECT_GE(i2r.size(), 5u);
  // Save after frame 2, restore into a fresh extractor, go on: the same ids.
  std::unique_ptr<Extractor> ex;
  run(3, &ex);
  const Extractor::State st = ex->SaveState();
  EXPECT_EQ(st.pieces.size(), size_t(sc->mesh->num_particles()));
  auto fresh = Extractor::Create(sc->mesh, ExtractOptions{});
  ASSERT_TRUE(fresh.ok());
  ASSERT_TRUE((*fresh)->RestoreState(st).ok());
  for (int f = 3; f < sc->num_frames; ++f) {
    std::vector<float> x;
    std::vector<int32_t> broken;
    sc->frame(f, x, broken);
    ASSERT_TRUE((*fresh)->Feed(x.data(), x.size(), broken).ok());
    EXPECT_EQ((*fresh)->surface().piece, a[size_t(f)].piece) << f;
  }
  // A state with ids that disagree with the bonds is refused, naming the bond.
  Extractor::State bad = st;
  bad.pieces[0] = bad.next_piece - 1 == bad.pieces[0] ? 0 : bad.next_piece - 1;
  auto other = Extractor::Create(sc->mesh, ExtractOptions{});
  ASSERT_TRUE(other.ok());
  const Status rs = (*other)->RestoreState(bad);
  EXPECT_FALSE(rs.ok());
}

// FragmentedBlock's pieces move on known rigid paths: a vertex's velocity is its rest point
// carried by its piece's motion at this frame less at the frame before (float rounding of the
// positions only); vertices new in a frame (the crack faces of the parting) have 0.
TEST(Velocity, IsTheRigidMotionSinceTheFrameBefore) {
  auto sc = FragmentedBlock(10, 5, 6, 9);
  ASSERT_TRUE(sc.ok()) << sc.status();
  auto ex = Extractor::Create(sc->mesh, ExtractOptions{});
  ASSERT_TRUE(ex.ok());
  Surface prev;
  bool have = false;
  double worst = 0;
  int64_t fresh = 0, checked = 0;
  for (int f = 0; f < sc->num_frames; ++f) {
    std::vector<float> x;
    std::vector<int32_t> broken;
    sc->frame(f, x, broken);
    ASSERT_TRUE((*ex)->Feed(x.data(), x.size(), broken).ok());
    Surface s = (*ex)->surface();
    SetVelocity(have ? &prev : nullptr, &s);
    ASSERT_EQ(s.velocity.size(), s.positions.size());
    const size_t before = have ? prev.num_vertices() : 0;
    for (size_t v = 0; v < s.num_vertices(); ++v) {
      const Vec3d r{s.rest[3 * v], s.rest[3 * v + 1], s.rest[3 * v + 2]};
      Vec3d want{0, 0, 0};
      if (v < before) {
        const int32_t p = sc->piece[size_t(s.owner[v])];
        want = sc->motion(f, p).Apply(r) - sc->motion(f - 1, p).Apply(r);
      } else {
        ++fresh;
      }
      for (int c = 0; c < 3; ++c) worst = std::max(worst, std::fabs(double(s.velocity[3 * v + size_t(c)]) - want[c]));
      ++checked;
    }
    prev = s;
    have = true;
  }
  EXPECT_LT(worst, 1e-5);  // the block is 1 unit wide: float rounding of the positions
  EXPECT_GT(fresh, 0);
  EXPECT_GT(checked, 1000);
  // Not an earlier frame, or none: every velocity is 0.
  Surface s = (*ex)->surface();
  SetVelocity(&s, &s);
  for (float v : s.velocity) ASSERT_EQ(v, 0.f);
}

}  // namespace
}  // namespace shardmesh::testing
