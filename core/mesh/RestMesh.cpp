// shardmesh: validation and derived arrays of the rest mesh (see RestMesh.h).
//
// Everything is sort-based and linear in the number of tets: edge and face slots are bucketed
// by their smallest particle (a counting sort), each bucket is sorted on its own (OpenMP over
// buckets), and ids follow the bucket order, so edges and faces come out globally sorted
// without a global comparison sort.
#include "core/mesh/RestMesh.h"

#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <utility>

namespace shardmesh {

namespace {

constexpr int64_t kNone = std::numeric_limits<int64_t>::max();
// Below this many items a loop runs on one thread (a parallel region costs more than it saves).
constexpr int64_t kParallelMin = 1 << 14;

// Rows of a bucketed list: for each bucket b, items[offsets[b] .. offsets[b+1]).
struct Buckets {
  std::vector<int64_t> offsets;
  std::vector<std::pair<uint64_t, int64_t>> items;  // (key within bucket, slot)
};

// Counting sort of `n` items into `nb` buckets; bucket_of(i) and key_of(i) describe item i.
// Within each bucket the items are sorted by (key, slot).
template <class BucketOf, class KeyOf>
Buckets BucketSort(int64_t n, int64_t nb, BucketOf bucket_of, KeyOf key_of) {
  Buckets b;
  b.offsets.assign(size_t(nb + 1), 0);
  for (int64_t i = 0; i < n; ++i) ++b.offsets[size_t(bucket_of(i)) + 1];
  for (int64_t k = 0; k < nb; ++k) b.offsets[size_t(k + 1)] += b.offsets[size_t(k)];
  std::vector<int64_t> fill(b.offsets.begin(), b.offsets.end() - 1);
  b.items.resize(size_t(n));
  for (int64_t i = 0; i < n; ++i) b.items[size_t(fill[size_t(bucket_of(i))]++)] = {key_of(i), i};
#pragma omp parallel for schedule(dynamic, 4096) if (nb > kParallelMin)
  for (int64_t k = 0; k < nb; ++k)
    std::sort(b.items.begin() + b.offsets[size_t(k)], b.items.begin() + b.offsets[size_t(k + 1)]);
  return b;
}

// Number of distinct keys per bucket, exclusive prefix: first id of each bucket.
std::vector<int64_t> DistinctPrefix(const Buckets& b, int64_t nb) {
  std::vector<int64_t> first(size_t(nb + 1), 0);
#pragma omp parallel for schedule(dynamic, 4096) if (nb > kParallelMin)
  for (int64_t k = 0; k < nb; ++k) {
    int64_t c = 0;
    for (int64_t i = b.offsets[size_t(k)]; i < b.offsets[size_t(k + 1)]; ++i)
      if (i == b.offsets[size_t(k)] || b.items[size_t(i)].first != b.items[size_t(i - 1)].first) ++c;
    first[size_t(k + 1)] = c;
  }
  for (int64_t k = 0; k < nb; ++k) first[size_t(k + 1)] += first[size_t(k)];
  return first;
}

const char* NonFiniteName(double v) { return std::isnan(v) ? "NaN" : (v > 0 ? "+inf" : "-inf"); }

double LongestEdge(const std::vector<Vec3d>& X, const Tet& t) {
  double l2 = 0;
  for (const auto& e : kTetEdgeVerts) {
    Vec3d d = X[size_t(t[size_t(e[1])])] - X[size_t(t[size_t(e[0])])];
    l2 = std::max(l2, Dot(d, d));
  }
  return std::sqrt(l2);
}

// 0 OK, 1 out of range, 2 repeated vertex, 3 zero volume; 4 inverted (fixable).
int TetCode(const std::vector<Vec3d>& X, const Tet& t) {
  const int64_t n = int64_t(X.size());
  for (int k = 0; k < 4; ++k)
    if (t[size_t(k)] < 0 || t[size_t(k)] >= n) return 1;
  for (int a = 0; a < 4; ++a)
    for (int b = a + 1; b < 4; ++b)
      if (t[size_t(a)] == t[size_t(b)]) return 2;
  double det = Det(X[size_t(t[0])], X[size_t(t[1])], X[size_t(t[2])], X[size_t(t[3])]);
  double L = LongestEdge(X, t);
  if (!(std::abs(det) > 1e-12 * L * L * L)) return 3;
  return det < 0 ? 4 : 0;
}

Status TetError(const std::vector<Vec3d>& X, const Tet& t, int64_t ti) {
  const int64_t n = int64_t(X.size());
  for (int k = 0; k < 4; ++k)
    if (t[size_t(k)] < 0 || t[size_t(k)] >= n)
      return InvalidArgument("tet {}: vertex {} = {} out of range [0, {})", ti, k, t[size_t(k)], n);
  for (int a = 0; a < 4; ++a)
    for (int b = a + 1; b < 4; ++b)
      if (t[size_t(a)] == t[size_t(b)])
        return InvalidArgument("tet {}: particle {} repeated (vertices {} and {})", ti, t[size_t(a)], a, b);
  double det = Det(X[size_t(t[0])], X[size_t(t[1])], X[size_t(t[2])], X[size_t(t[3])]);
  return InvalidArgument("tet {} ({}, {}, {}, {}): zero volume (6V = {:.3g}, longest edge {:.3g})", ti, t[0], t[1],
                         t[2], t[3], det, LongestEdge(X, t));
}

}  // namespace

StatusOr<RestMesh> FinalizeRestMesh(std::vector<Vec3d> X, std::vector<Tet> tets, std::vector<Edge> bonds,
                                    MeshReport* report) {
  const int64_t N = int64_t(X.size());
  const int64_t T = int64_t(tets.size());
  if (N > std::numeric_limits<int32_t>::max() - 1) return InvalidArgument("too many particles ({})", N);
  if (T > std::numeric_limits<int32_t>::max() / 6) return InvalidArgument("too many tets ({})", T);
  if (T == 0) return InvalidArgument("rest mesh has no tets ({} particles)", N);

  // --- particles ---------------------------------------------------------------------
  int64_t bad_particle = kNone;
#pragma omp parallel for reduction(min : bad_particle) if (N > kParallelMin)
  for (int64_t i = 0; i < N; ++i)
    if (!std::isfinite(X[size_t(i)].x) || !std::isfinite(X[size_t(i)].y) || !std::isfinite(X[size_t(i)].z))
      bad_particle = std::min(bad_particle, i);
  if (bad_particle != kNone) {
    const Vec3d& p = X[size_t(bad_particle)];
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(p[c]))
        return InvalidArgument("particle {}: coordinate {} is {}", bad_particle, "xyz"[c], NonFiniteName(p[c]));
  }

  // --- tets: range, repeats, volume; inverted ones are fixed ---------------------------
  int64_t bad_tet = kNone, inverted = 0;
#pragma omp parallel for reduction(min : bad_tet) reduction(+ : inverted) if (T > kParallelMin)
  for (int64_t t = 0; t < T; ++t) {
    int code = TetCode(X, tets[size_t(t)]);
    if (code == 4) {
      std::swap(tets[size_t(t)][2], tets[size_t(t)][3]);
      ++inverted;
    } else if (code != 0) {
      bad_tet = std::min(bad_tet, t);
    }
  }
  if (bad_tet != kNone) return TetError(X, tets[size_t(bad_tet)], bad_tet);

  RestMesh m;
  m.X = std::move(X);
  m.tets = std::move(tets);
  const auto& tv = m.tets;

  // --- edges and tet_edges ----------------------------------------------------------
  {
    // Each slot's (lo, hi), computed once (in parallel), then bucketed by lo.
    std::vector<int32_t> lo(size_t(6 * T)), hi(size_t(6 * T));
#pragma omp parallel for if (T > kParallelMin)
    for (int64_t t = 0; t < T; ++t)
      for (int k = 0; k < 6; ++k) {
        const int32_t a = tv[size_t(t)][size_t(kTetEdgeVerts[k][0])], c = tv[size_t(t)][size_t(kTetEdgeVerts[k][1])];
        lo[size_t(6 * t + k)] = std::min(a, c);
        hi[size_t(6 * t + k)] = std::max(a, c);
      }
    Buckets b = BucketSort(
        6 * T, N, [&](int64_t s) { return lo[size_t(s)]; }, [&](int64_t s) { return uint64_t(hi[size_t(s)]); });
    std::vector<int32_t>().swap(lo);
    std::vector<int32_t>().swap(hi);
    std::vector<int64_t> first = DistinctPrefix(b, N);
    const int64_t E = first[size_t(N)];
    m.edges.resize(size_t(E));
    m.tet_edges.resize(size_t(T));
#pragma omp parallel for schedule(dynamic, 4096) if (N > kParallelMin)
    for (int64_t k = 0; k < N; ++k) {
      int64_t id = first[size_t(k)] - 1;
      for (int64_t i = b.offsets[size_t(k)]; i < b.offsets[size_t(k + 1)]; ++i) {
        if (i == b.offsets[size_t(k)] || b.items[size_t(i)].first != b.items[size_t(i - 1)].first) {
          ++id;
          m.edges[size_t(id)] = {int32_t(k), int32_t(b.items[size_t(i)].first)};
        }
        int64_t s = b.items[size_t(i)].second;
        m.tet_edges[size_t(s / 6)][size_t(s % 6)] = int32_t(id);
      }
    }
  }
  const int64_t E = m.num_edges();

  // --- faces, tet_faces, face_tets ----------------------------------------------------
  {
    // Each slot's sorted face (a < b < c) as bucket a and key (b, c), computed once.
    std::vector<int32_t> fa(size_t(4 * T));
    std::vector<uint64_t> fkey(size_t(4 * T));
#pragma omp parallel for if (T > kParallelMin)
    for (int64_t t = 0; t < T; ++t)
      for (int k = 0; k < 4; ++k) {
        std::array<int32_t, 3> f;
        int j = 0;
        for (int v = 0; v < 4; ++v)
          if (v != k) f[size_t(j++)] = tv[size_t(t)][size_t(v)];
        std::sort(f.begin(), f.end());
        fa[size_t(4 * t + k)] = f[0];
        fkey[size_t(4 * t + k)] = (uint64_t(uint32_t(f[1])) << 32) | uint64_t(uint32_t(f[2]));
      }
    Buckets b = BucketSort(
        4 * T, N, [&](int64_t s) { return fa[size_t(s)]; }, [&](int64_t s) { return fkey[size_t(s)]; });
    std::vector<int32_t>().swap(fa);
    std::vector<uint64_t>().swap(fkey);
    std::vector<int64_t> first = DistinctPrefix(b, N);
    const int64_t F = first[size_t(N)];
    m.faces.resize(size_t(F));
    m.tet_faces.resize(size_t(T));
    m.face_tets.assign(size_t(F), {-1, -1});
    m.face_boundary.assign(size_t(F), 0);
    int64_t bad_face = kNone;
#pragma omp parallel for schedule(dynamic, 4096) reduction(min : bad_face) if (N > kParallelMin)
    for (int64_t k = 0; k < N; ++k) {
      int64_t id = first[size_t(k)] - 1;
      int uses = 0;
      for (int64_t i = b.offsets[size_t(k)]; i < b.offsets[size_t(k + 1)]; ++i) {
        const uint64_t key = b.items[size_t(i)].first;
        if (i == b.offsets[size_t(k)] || key != b.items[size_t(i - 1)].first) {
          ++id;
          uses = 0;
          m.faces[size_t(id)] = {int32_t(k), int32_t(key >> 32), int32_t(key & 0xffffffffu)};
        }
        const int64_t s = b.items[size_t(i)].second;
        m.tet_faces[size_t(s / 4)][size_t(s % 4)] = int32_t(id);
        if (uses < 2) m.face_tets[size_t(id)][size_t(uses)] = int32_t(s / 4);  // slots ascend, so tets do
        else bad_face = std::min(bad_face, id);
        ++uses;
      }
    }
    if (bad_face != kNone) {
      std::vector<int64_t> users;
      for (int64_t t = 0; t < T; ++t)
        for (int k = 0; k < 4; ++k)
          if (m.tet_faces[size_t(t)][size_t(k)] == bad_face) users.push_back(t);
      const Face& f = m.faces[size_t(bad_face)];
      // Two tets with the same four particles would be caught here too: name them as such.
      if (users.size() >= 2) {
        for (size_t a = 0; a < users.size(); ++a)
          for (size_t c = a + 1; c < users.size(); ++c) {
            Tet ta = tv[size_t(users[a])], tc = tv[size_t(users[c])];
            std::sort(ta.begin(), ta.end());
            std::sort(tc.begin(), tc.end());
            if (ta == tc)
              return InvalidArgument("tet {} duplicates tet {} (particles {}, {}, {}, {})", users[c], users[a], ta[0],
                                     ta[1], ta[2], ta[3]);
          }
      }
      return InvalidArgument("face ({}, {}, {}) is shared by {} tets ({}): the tets overlap", f[0], f[1], f[2],
                             users.size(), fmt::join(users, ", "));
    }
#pragma omp parallel for if (F > kParallelMin)
    for (int64_t f = 0; f < F; ++f) m.face_boundary[size_t(f)] = m.face_tets[size_t(f)][1] < 0 ? 1 : 0;
  }

  // Two tets with the same particles share all four faces; a face in exactly two tets can
  // still be a duplicate pair (two copies of one isolated tet): check the remaining case.
  {
    int64_t dup = kNone;
#pragma omp parallel for reduction(min : dup) if (T > kParallelMin)
    for (int64_t t = 0; t < T; ++t) {
      const auto& ft = m.face_tets[size_t(m.tet_faces[size_t(t)][0])];
      const int64_t other = ft[0] == t ? ft[1] : ft[0];
      if (other < 0) continue;
      // Same four faces: same particle set.
      std::array<int32_t, 4> a = m.tet_faces[size_t(t)], c = m.tet_faces[size_t(other)];
      std::sort(a.begin(), a.end());
      std::sort(c.begin(), c.end());
      if (a == c && other < t) dup = std::min(dup, t);
    }
    if (dup != kNone) {
      const auto& ft = m.face_tets[size_t(m.tet_faces[size_t(dup)][0])];
      const int64_t other = ft[0] == dup ? ft[1] : ft[0];
      Tet s = tv[size_t(dup)];
      std::sort(s.begin(), s.end());
      return InvalidArgument("tet {} duplicates tet {} (particles {}, {}, {}, {})", dup, other, s[0], s[1], s[2], s[3]);
    }
  }

  // --- adjacency over mesh edges (CSR, neighbours ascending) -----------------------------
  std::vector<int32_t> adj_edge;  // edge id of each adjacency entry
  {
    m.adj_offsets.assign(size_t(N + 1), 0);
    for (const Edge& e : m.edges) {
      ++m.adj_offsets[size_t(e[0]) + 1];
      ++m.adj_offsets[size_t(e[1]) + 1];
    }
    for (int64_t i = 0; i < N; ++i) m.adj_offsets[size_t(i + 1)] += m.adj_offsets[size_t(i)];
    m.adj.resize(size_t(2 * E));
    adj_edge.resize(size_t(2 * E));
    std::vector<int32_t> fill(m.adj_offsets.begin(), m.adj_offsets.end() - 1);
    // Edges ascend by (lo, hi): particle i first receives its lower neighbours (from edges
    // whose lo < i, in ascending lo), then its higher ones (ascending hi), so lists ascend.
    for (int64_t id = 0; id < E; ++id) {
      const Edge& e = m.edges[size_t(id)];
      int32_t p = fill[size_t(e[0])]++, q = fill[size_t(e[1])]++;
      m.adj[size_t(p)] = e[1];
      adj_edge[size_t(p)] = int32_t(id);
      m.adj[size_t(q)] = e[0];
      adj_edge[size_t(q)] = int32_t(id);
    }
  }

  // --- bonds ---------------------------------------------------------------------------
  if (bonds.empty()) {
    m.bonds = m.edges;
    m.edge_bond.resize(size_t(E));
    std::iota(m.edge_bond.begin(), m.edge_bond.end(), 0);
    m.bond_edge = m.edge_bond;
    m.bond_adj_offsets = m.adj_offsets;
    m.bond_adj = m.adj;
    m.bond_adj_id = std::move(adj_edge);
  } else {
    const int64_t B = int64_t(bonds.size());
    if (B > std::numeric_limits<int32_t>::max()) return InvalidArgument("too many bonds ({})", B);
    for (int64_t b = 0; b < B; ++b) {
      Edge& e = bonds[size_t(b)];
      for (int k = 0; k < 2; ++k)
        if (e[size_t(k)] < 0 || e[size_t(k)] >= N)
          return InvalidArgument("bond {}: particle {} out of range [0, {})", b, e[size_t(k)], N);
      if (e[0] == e[1]) return InvalidArgument("bond {}: both ends are particle {}", b, e[0]);
      if (e[0] > e[1]) std::swap(e[0], e[1]);
    }
    m.bonds = std::move(bonds);
    // Per-particle bond lists, neighbours ascending.
    Buckets bb = BucketSort(
        2 * B, N, [&](int64_t s) { return m.bonds[size_t(s / 2)][size_t(s % 2)]; },
        [&](int64_t s) { return uint64_t(uint32_t(m.bonds[size_t(s / 2)][size_t(1 - s % 2)])); });
    int64_t dup = kNone;
#pragma omp parallel for schedule(dynamic, 4096) reduction(min : dup) if (N > kParallelMin)
    for (int64_t k = 0; k < N; ++k)
      for (int64_t i = bb.offsets[size_t(k)] + 1; i < bb.offsets[size_t(k + 1)]; ++i)
        if (bb.items[size_t(i)].first == bb.items[size_t(i - 1)].first) dup = std::min(dup, bb.items[size_t(i)].second / 2);
    if (dup != kNone) {
      const Edge& e = m.bonds[size_t(dup)];
      for (int64_t b = 0; b < dup; ++b)
        if (m.bonds[size_t(b)] == e)
          return InvalidArgument("bond {} ({}, {}) duplicates bond {}", dup, e[0], e[1], b);
      for (int64_t b = dup + 1; b < B; ++b)
        if (m.bonds[size_t(b)] == e)
          return InvalidArgument("bond {} ({}, {}) duplicates bond {}", b, e[0], e[1], dup);
    }
    m.bond_adj_offsets.assign(bb.offsets.begin(), bb.offsets.end());
    m.bond_adj.resize(size_t(2 * B));
    m.bond_adj_id.resize(size_t(2 * B));
#pragma omp parallel for if (B > kParallelMin)
    for (int64_t i = 0; i < 2 * B; ++i) {
      m.bond_adj[size_t(i)] = int32_t(bb.items[size_t(i)].first);
      m.bond_adj_id[size_t(i)] = int32_t(bb.items[size_t(i)].second / 2);
    }
    // Each edge's bond: binary search in the bond list of its lower particle.
    m.edge_bond.assign(size_t(E), -1);
    m.bond_edge.assign(size_t(B), -1);
    int64_t missing = kNone;
#pragma omp parallel for reduction(min : missing) if (E > kParallelMin)
    for (int64_t id = 0; id < E; ++id) {
      const Edge& e = m.edges[size_t(id)];
      auto lo = m.bond_adj.begin() + m.bond_adj_offsets[size_t(e[0])];
      auto hi = m.bond_adj.begin() + m.bond_adj_offsets[size_t(e[0]) + 1];
      auto it = std::lower_bound(lo, hi, e[1]);
      if (it == hi || *it != e[1]) {
        missing = std::min(missing, id);
        continue;
      }
      const int32_t bond = m.bond_adj_id[size_t(it - m.bond_adj.begin())];
      m.edge_bond[size_t(id)] = bond;
      m.bond_edge[size_t(bond)] = int32_t(id);
    }
    if (missing != kNone) {
      const Edge& e = m.edges[size_t(missing)];
      int64_t in_tet = -1;
      for (int64_t t = 0; t < T && in_tet < 0; ++t)
        for (int k = 0; k < 6; ++k)
          if (m.tet_edges[size_t(t)][size_t(k)] == missing) in_tet = t;
      return InvalidArgument("edge {} ({}, {}) of tet {} is not a bond (bonds must contain every mesh edge)", missing,
                             e[0], e[1], in_tet);
    }
  }

  // --- report ----------------------------------------------------------------------------
  if (report) {
    report->inverted_fixed += inverted;
    if (inverted > 0)
      report->notes.push_back(fmt::format("{} inverted tets fixed (local vertices 2 and 3 swapped)", inverted));
    int64_t unref = 0, first_unref = -1;
    for (int64_t i = 0; i < N; ++i)
      if (m.adj_offsets[size_t(i + 1)] == m.adj_offsets[size_t(i)]) {
        if (unref++ == 0) first_unref = i;
      }
    report->unreferenced_particles = unref;
    if (unref > 0)
      report->notes.push_back(fmt::format("{} particles in no tet (first: particle {})", unref, first_unref));
  }
  return m;
}

int32_t RestMesh::FindEdge(int32_t a, int32_t b) const {
  if (a == b || a < 0 || b < 0 || a >= num_particles() || b >= num_particles()) return -1;
  // Every edge is a bond, so the (ascending) bond list of a holds b when (a, b) is an edge.
  auto lo = bond_adj.begin() + bond_adj_offsets[size_t(a)];
  auto hi = bond_adj.begin() + bond_adj_offsets[size_t(a) + 1];
  auto it = std::lower_bound(lo, hi, b);
  if (it == hi || *it != b) return -1;
  return bond_edge[size_t(bond_adj_id[size_t(it - bond_adj.begin())])];
}

double RestMesh::Volume() const {
  double v = 0;
  const int64_t T = num_tets();
#pragma omp parallel for reduction(+ : v) if (T > kParallelMin)
  for (int64_t t = 0; t < T; ++t) {
    const Tet& q = tets[size_t(t)];
    v += Det(X[size_t(q[0])], X[size_t(q[1])], X[size_t(q[2])], X[size_t(q[3])]) / 6.0;
  }
  return v;
}

double RestMesh::MeanEdgeLength() const {
  const int64_t E = num_edges();
  if (E == 0) return 0;
  double s = 0;
#pragma omp parallel for reduction(+ : s) if (E > kParallelMin)
  for (int64_t e = 0; e < E; ++e) s += Norm(X[size_t(edges[size_t(e)][1])] - X[size_t(edges[size_t(e)][0])]);
  return s / double(E);
}

}  // namespace shardmesh
