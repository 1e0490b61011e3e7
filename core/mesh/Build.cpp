// shardmesh: rest-mesh builders (see Build.h). The only CGAL translation unit of core/mesh
// besides the surface reader.
//
// CGAL 3D Triangulations: Delaunay_triangulation_3 with Parallel_tag (TBB) and a spatial lock
// grid; CGAL Polygon Mesh Processing: Side_of_triangle_mesh (AABB tree ray casting).
#include "core/mesh/Build.h"

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Delaunay_triangulation_cell_base_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Side_of_triangle_mesh.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>
#include <CGAL/spatial_sort.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <tuple>
#include <unordered_map>

namespace shardmesh {

namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;

template <class Concurrency>
using DT = CGAL::Delaunay_triangulation_3<
    K, CGAL::Triangulation_data_structure_3<CGAL::Triangulation_vertex_base_with_info_3<int32_t, K>,
                                            CGAL::Delaunay_triangulation_cell_base_3<K>, Concurrency>>;

constexpr int64_t kPoll = 1 << 14;  // items between polls of should_stop

Status StopStatus(const char* stage) { return Cancelled("mesh build cancelled during {}", stage); }

bool ZeroVolume(const std::vector<Vec3d>& X, const Tet& t) {
  double l2 = 0;
  for (const auto& e : kTetEdgeVerts) {
    Vec3d d = X[size_t(t[size_t(e[1])])] - X[size_t(t[size_t(e[0])])];
    l2 = std::max(l2, Dot(d, d));
  }
  const double L = std::sqrt(l2);
  const double det = Det(X[size_t(t[0])], X[size_t(t[1])], X[size_t(t[2])], X[size_t(t[3])]);
  return !(std::abs(det) > 1e-12 * L * L * L);
}

template <class Tr>
StatusOr<std::vector<Tet>> InsertAndExtract(Tr& tr, const std::vector<std::pair<Point, int32_t>>& pts,
                                            const BuildControl& control);

// The particles that go into the triangulation, as (point, id): of coincident particles only
// the one with the smallest id (CGAL would keep whichever it met first, which depends on the
// insertion order and, in parallel, on the threads).
std::vector<std::pair<Point, int32_t>> DistinctPoints(const std::vector<Vec3d>& X) {
  std::vector<int32_t> order(X.size());
  std::iota(order.begin(), order.end(), 0);
  auto less = [&](int32_t a, int32_t b) {
    const Vec3d &p = X[size_t(a)], &q = X[size_t(b)];
    return std::tie(p.x, p.y, p.z, a) < std::tie(q.x, q.y, q.z, b);
  };
  std::sort(order.begin(), order.end(), less);
  std::vector<std::pair<Point, int32_t>> pts;
  pts.reserve(X.size());
  for (size_t k = 0; k < order.size(); ++k) {
    const Vec3d& p = X[size_t(order[k])];
    if (k > 0) {
      const Vec3d& q = X[size_t(order[k - 1])];
      if (p.x == q.x && p.y == q.y && p.z == q.z) continue;
    }
    pts.push_back({Point(p.x, p.y, p.z), order[k]});
  }
  return pts;
}

template <class Concurrency>
StatusOr<std::vector<Tet>> DelaunayImpl(const std::vector<Vec3d>& X, const BuildControl& control) {
  using Tr = DT<Concurrency>;
  std::vector<std::pair<Point, int32_t>> pts = DistinctPoints(X);
  CGAL::Bbox_3 box;
  for (const auto& p : pts) box += p.first.bbox();
  // One spatial sort up front, then batches (so that should_stop is polled between them).
  using Traits = CGAL::Spatial_sort_traits_adapter_3<K, CGAL::First_of_pair_property_map<std::pair<Point, int32_t>>>;
  CGAL::spatial_sort(pts.begin(), pts.end(), Traits());
  if constexpr (std::is_same_v<Concurrency, CGAL::Parallel_tag>) {
    typename Tr::Lock_data_structure lock(box, 50);
    Tr tr(&lock);
    return InsertAndExtract(tr, pts, control);
  } else {
    Tr tr;
    return InsertAndExtract(tr, pts, control);
  }
}

template <class Tr>
StatusOr<std::vector<Tet>> InsertAndExtract(Tr& tr, const std::vector<std::pair<Point, int32_t>>& pts,
                                            const BuildControl& control) {
  const int64_t N = int64_t(pts.size());
  const int64_t batch = std::max<int64_t>(50000, N / 20);
  for (int64_t b = 0; b < N; b += batch) {
    if (control.Stop()) return StopStatus("Delaunay insertion");
    control.Progress("delaunay", double(b) / double(std::max<int64_t>(N, 1)));
    // insert() re-sorts its range spatially (cheap: the range is already sorted).
    tr.insert(pts.begin() + b, pts.begin() + std::min(N, b + batch));
  }
  control.Progress("delaunay", 1.0);
  if (tr.dimension() < 3) return InvalidArgument("particles are coplanar or fewer than 4: no tetrahedra");
  std::vector<Tet> tets;
  tets.reserve(tr.number_of_finite_cells());
  for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c)
    tets.push_back({c->vertex(0)->info(), c->vertex(1)->info(), c->vertex(2)->info(), c->vertex(3)->info()});
  CanonicalizeTets(tets);
  return tets;
}

uint64_t EdgeKey(int32_t a, int32_t b) {
  if (a > b) std::swap(a, b);
  return (uint64_t(uint32_t(a)) << 32) | uint64_t(uint32_t(b));
}

// Point-in-solid for a closed surface; queries are thread-safe once the tree is built.
class Inside {
 public:
  explicit Inside(const ClosedSurface& s) {
    std::vector<CGAL::Surface_mesh<Point>::Vertex_index> v;
    v.reserve(s.V.size());
    for (const Vec3d& p : s.V) v.push_back(mesh_.add_vertex(Point(p.x, p.y, p.z)));
    for (const Face& f : s.F) mesh_.add_face(v[size_t(f[0])], v[size_t(f[1])], v[size_t(f[2])]);
    side_ = std::make_unique<CGAL::Side_of_triangle_mesh<CGAL::Surface_mesh<Point>, K>>(mesh_);
    (void)(*side_)(Point(0, 0, 0));  // builds the AABB tree before any parallel query
  }
  bool operator()(const Vec3d& p) const { return (*side_)(Point(p.x, p.y, p.z)) == CGAL::ON_BOUNDED_SIDE; }

 private:
  CGAL::Surface_mesh<Point> mesh_;
  std::unique_ptr<CGAL::Side_of_triangle_mesh<CGAL::Surface_mesh<Point>, K>> side_;
};

// Removes kept tets that make a boundary edge non-manifold: around such an edge the kept tets
// fall into several face-connected runs; all but the largest run are removed. Repeats until
// every boundary edge is in exactly two boundary faces. Returns the number removed.
// `finalized` receives the mesh of the kept tets (edges as bonds), so that callers need not
// finalize again.
StatusOr<int64_t> MakeEdgeManifold(const std::vector<Vec3d>& X, std::vector<Tet>& tets, const BuildControl& control,
                                   RestMesh* finalized, MeshReport* finalized_report) {
  int64_t removed = 0;
  for (int iter = 0;; ++iter) {
    if (control.Stop()) return StopStatus("boundary clean-up");
    if (tets.empty()) return removed;
    MeshReport rep;
    SHARDMESH_ASSIGN_OR_RETURN(RestMesh m, FinalizeRestMesh(X, tets, {}, &rep));
    const int64_t E = m.num_edges(), F = m.num_faces(), T = m.num_tets();
    // Boundary faces per edge.
    std::vector<int32_t> count(size_t(E), 0);
    for (int64_t f = 0; f < F; ++f) {
      if (!m.face_boundary[size_t(f)]) continue;
      const Face& q = m.faces[size_t(f)];
      ++count[size_t(m.FindEdge(q[0], q[1]))];
      ++count[size_t(m.FindEdge(q[1], q[2]))];
      ++count[size_t(m.FindEdge(q[0], q[2]))];
    }
    std::vector<std::pair<int32_t, int32_t>> around;  // (bad edge, tet)
    for (int64_t t = 0; t < T; ++t)
      for (int k = 0; k < 6; ++k) {
        int32_t e = m.tet_edges[size_t(t)][size_t(k)];
        if (count[size_t(e)] > 2) around.push_back({e, int32_t(t)});
      }
    if (around.empty()) {
      *finalized = std::move(m);
      *finalized_report = std::move(rep);
      return removed;
    }
    std::sort(around.begin(), around.end());
    std::vector<uint8_t> drop(size_t(T), 0);
    for (size_t a = 0; a < around.size();) {
      size_t b = a;
      while (b < around.size() && around[b].first == around[a].first) ++b;
      // Union-find over the run [a, b) through faces that contain the edge.
      std::vector<int> parent(b - a);
      std::iota(parent.begin(), parent.end(), 0);
      auto find = [&](int x) {
        while (parent[size_t(x)] != x) x = parent[size_t(x)] = parent[size_t(parent[size_t(x)])];
        return x;
      };
      const Edge& ev = m.edges[size_t(around[a].first)];
      for (size_t i = a; i < b; ++i) {
        const int32_t t = around[i].second;
        for (int k = 0; k < 4; ++k) {
          const int32_t opp = m.tets[size_t(t)][size_t(k)];
          if (opp == ev[0] || opp == ev[1]) continue;  // face k must contain the edge
          const auto& ft = m.face_tets[size_t(m.tet_faces[size_t(t)][size_t(k)])];
          const int32_t nb = ft[0] == t ? ft[1] : ft[0];
          if (nb < 0) continue;
          for (size_t j = a; j < b; ++j)
            if (around[j].second == nb) parent[size_t(find(int(i - a)))] = find(int(j - a));
        }
      }
      std::vector<int> size(b - a, 0);
      for (size_t i = 0; i < b - a; ++i) ++size[size_t(find(int(i)))];
      int best = 0;
      for (size_t i = 0; i < b - a; ++i)
        if (size[i] > size[size_t(best)]) best = int(i);  // ties: the first found (deterministic)
      for (size_t i = 0; i < b - a; ++i)
        if (find(int(i)) != best) drop[size_t(around[a + i].second)] = 1;
      a = b;
    }
    std::vector<Tet> kept;
    kept.reserve(size_t(T));
    for (int64_t t = 0; t < T; ++t)
      if (!drop[size_t(t)]) kept.push_back(m.tets[size_t(t)]);
    removed += T - int64_t(kept.size());
    tets = std::move(kept);
    if (iter > 100) return Internal("boundary clean-up did not converge after 100 rounds");
  }
}

// Delaunay, carve, clean-up: the tets of BuildFromParticles, before finalizing.
// When the clean-up ran, `finalized` and `finalized_report` hold FinalizeRestMesh of the
// returned tets (edges as bonds); otherwise `finalized` is left empty.
StatusOr<std::vector<Tet>> CarvedTets(const std::vector<Vec3d>& X, const CarveOptions& carve, MeshReport* report,
                                      const BuildControl& control, RestMesh* finalized,
                                      MeshReport* finalized_report) {
  for (size_t i = 0; i < X.size(); ++i)
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(X[i][c]))
        return InvalidArgument("particle {}: coordinate {} is {}", i, "xyz"[c], std::isnan(X[i][c]) ? "NaN" : "inf");
  if (X.size() < 4) return InvalidArgument("need at least 4 particles for a tet mesh, got {}", X.size());
  if (carve.rule == CarveRule::Surface && !carve.surface)
    return InvalidArgument("carve rule 'surface' needs a surface");
  if (carve.rule == CarveRule::Length && !(carve.max_edge > 0))
    return InvalidArgument("carve rule 'length' needs max_edge > 0, got {}", carve.max_edge);
  if (carve.rule == CarveRule::Bonds && carve.bonds.empty()) return InvalidArgument("carve rule 'bonds' needs bonds");

  std::vector<Tet> all;
  if (carve.delaunay) {
    all = *carve.delaunay;
  } else {
    StatusOr<std::vector<Tet>> dt = carve.parallel ? DelaunayImpl<CGAL::Parallel_tag>(X, control)
                                                   : DelaunayImpl<CGAL::Sequential_tag>(X, control);
    if (!dt.ok()) return dt.status();
    all = std::move(dt).value();
  }
  const int64_t T = int64_t(all.size());

  std::vector<uint64_t> bond_keys;
  if (carve.rule == CarveRule::Bonds) {
    bond_keys.reserve(carve.bonds.size());
    for (const Edge& b : carve.bonds) bond_keys.push_back(EdgeKey(b[0], b[1]));
    std::sort(bond_keys.begin(), bond_keys.end());
  }
  std::unique_ptr<Inside> inside;
  if (carve.rule == CarveRule::Surface) inside = std::make_unique<Inside>(*carve.surface);
  const double max2 = carve.max_edge > 0 ? carve.max_edge * carve.max_edge : 0;

  // 0 keep, 1 zero volume, 2 removed by the rule, 3 by the extra length bound.
  std::vector<uint8_t> why(size_t(T), 0);
  bool stopped = false;
#pragma omp parallel for schedule(dynamic, 1024) if (carve.parallel && T > 16384)
  for (int64_t t = 0; t < T; ++t) {
    if (t % kPoll == 0 && control.Stop()) stopped = true;
    if (stopped) continue;
    const Tet& q = all[size_t(t)];
    if (ZeroVolume(X, q)) {
      why[size_t(t)] = 1;
      continue;
    }
    double l2max = 0;
    bool bonded = true;
    for (const auto& e : kTetEdgeVerts) {
      const int32_t a = q[size_t(e[0])], b = q[size_t(e[1])];
      const Vec3d d = X[size_t(b)] - X[size_t(a)];
      l2max = std::max(l2max, Dot(d, d));
      if (carve.rule == CarveRule::Bonds && !std::binary_search(bond_keys.begin(), bond_keys.end(), EdgeKey(a, b)))
        bonded = false;
    }
    switch (carve.rule) {
      case CarveRule::None: break;
      case CarveRule::Bonds:
        if (!bonded) why[size_t(t)] = 2;
        break;
      case CarveRule::Length:
        if (l2max > max2) why[size_t(t)] = 2;
        break;
      case CarveRule::Surface: {
        const Vec3d c = 0.25 * (X[size_t(q[0])] + X[size_t(q[1])] + X[size_t(q[2])] + X[size_t(q[3])]);
        if (!(*inside)(c)) why[size_t(t)] = 2;
        else if (max2 > 0 && l2max > max2) why[size_t(t)] = 3;
        break;
      }
    }
  }
  if (stopped) return StopStatus("carving");
  control.Progress("carve", 1.0);
  std::vector<Tet> kept;
  int64_t n_zero = 0, n_rule = 0, n_len = 0;
  for (int64_t t = 0; t < T; ++t) {
    switch (why[size_t(t)]) {
      case 0: kept.push_back(all[size_t(t)]); break;
      case 1: ++n_zero; break;
      case 2: ++n_rule; break;
      default: ++n_len;
    }
  }
  int64_t n_manifold = 0;
  if (carve.manifold_boundary && carve.rule != CarveRule::None) {
    SHARDMESH_ASSIGN_OR_RETURN(n_manifold, MakeEdgeManifold(X, kept, control, finalized, finalized_report));
  }
  control.Progress("clean-up", 1.0);
  if (kept.empty()) return InvalidArgument("carving removed all {} Delaunay tets", T);
  if (report) {
    report->removed_by_carving += n_zero + n_rule + n_len + n_manifold;
    static const char* kRule[] = {"none", "bonds", "surface", "length"};
    report->notes.push_back(fmt::format("Delaunay: {} tets over {} particles", T, X.size()));
    if (n_zero) report->notes.push_back(fmt::format("removed {} zero-volume Delaunay tets", n_zero));
    if (n_rule)
      report->notes.push_back(fmt::format("carve '{}' removed {} tets", kRule[int(carve.rule)], n_rule));
    if (n_len)
      report->notes.push_back(fmt::format("edge bound {:.4g} removed {} more tets", carve.max_edge, n_len));
    if (n_manifold)
      report->notes.push_back(fmt::format("manifold clean-up removed {} tets", n_manifold));
  }
  return kept;
}

uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// Uniform in [-1, 1), a pure function of (seed, index): reproducible on any thread count.
double Jitter(uint64_t seed, uint64_t index) {
  const uint64_t r = SplitMix64(SplitMix64(seed) ^ index);
  return double(r >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

}  // namespace

void CanonicalizeTets(std::vector<Tet>& tets) {
  for (Tet& t : tets) {
    // the smallest id to the front by a double transposition (an even permutation) ...
    const int k = int(std::min_element(t.begin(), t.end()) - t.begin());
    if (k == 1) t = {t[1], t[0], t[3], t[2]};
    else if (k == 2) t = {t[2], t[3], t[0], t[1]};
    else if (k == 3) t = {t[3], t[2], t[1], t[0]};
    // ... then the smallest of the other three second, by a 3-cycle of them
    if (t[2] < t[1] && t[2] < t[3]) t = {t[0], t[2], t[3], t[1]};
    else if (t[3] < t[1] && t[3] < t[2]) t = {t[0], t[3], t[1], t[2]};
  }
  std::sort(tets.begin(), tets.end());
}

StatusOr<std::vector<Tet>> DelaunayTets(const std::vector<Vec3d>& X, bool parallel, const BuildControl& control) {
  for (size_t i = 0; i < X.size(); ++i)
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(X[i][c]))
        return InvalidArgument("particle {}: coordinate {} is {}", i, "xyz"[c], std::isnan(X[i][c]) ? "NaN" : "inf");
  return parallel ? DelaunayImpl<CGAL::Parallel_tag>(X, control) : DelaunayImpl<CGAL::Sequential_tag>(X, control);
}

StatusOr<RestMesh> BuildFromParticles(std::vector<Vec3d> X, const CarveOptions& carve, MeshReport* report,
                                      const BuildControl& control) {
  RestMesh done;
  MeshReport done_report;
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<Tet> tets, CarvedTets(X, carve, report, control, &done, &done_report));
  if (control.Stop()) return StopStatus("finalize");
  if (done.num_tets() > 0 && carve.rule != CarveRule::Bonds) {  // finalized by the clean-up already
    if (report) {
      report->inverted_fixed += done_report.inverted_fixed;
      report->unreferenced_particles = done_report.unreferenced_particles;
      report->notes.insert(report->notes.end(), done_report.notes.begin(), done_report.notes.end());
    }
    return done;
  }
  std::vector<Edge> bonds = carve.rule == CarveRule::Bonds ? carve.bonds : std::vector<Edge>{};
  return FinalizeRestMesh(std::move(X), std::move(tets), std::move(bonds), report);
}

StatusOr<std::vector<Vec3d>> FillSurface(const ClosedSurface& s, const LatticeOptions& opt,
                                         const BuildControl& control) {
  if (!(opt.spacing > 0) || !std::isfinite(opt.spacing))
    return InvalidArgument("lattice spacing must be positive, got {}", opt.spacing);
  if (!(opt.jitter >= 0 && opt.jitter < 0.5)) return InvalidArgument("jitter must be in [0, 0.5), got {}", opt.jitter);
  SHARDMESH_RETURN_IF_ERROR(ValidateClosedSurface(s));
  Vec3d lo = s.V[0], hi = s.V[0];
  for (const Vec3d& p : s.V)
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], p[c]);
      hi[c] = std::max(hi[c], p[c]);
    }
  const double h = opt.spacing;
  int64_t n[3];
  for (int c = 0; c < 3; ++c) n[c] = int64_t(std::ceil((hi[c] - lo[c]) / h)) + 1;
  const int64_t total = n[0] * n[1] * n[2];
  if (total > int64_t(400) * 1000 * 1000)
    return ResourceExhausted("spacing {} gives {} lattice points in the bounding box (limit 4e8)", h, total);
  // Lattice centred on the box so that the margin is the same on both sides.
  Vec3d origin;
  for (int c = 0; c < 3; ++c) origin[c] = 0.5 * (lo[c] + hi[c]) - 0.5 * double(n[c] - 1) * h;
  Inside inside(s);
  std::vector<uint8_t> in(size_t(total), 0);
  std::vector<Vec3d> P(static_cast<size_t>(total));
  bool stopped = false;
#pragma omp parallel for schedule(dynamic, 4096) if (opt.parallel && total > 16384)
  for (int64_t idx = 0; idx < total; ++idx) {
    if (idx % kPoll == 0) {
      if (control.Stop()) stopped = true;
    }
    if (stopped) continue;
    const int64_t i = idx % n[0], j = (idx / n[0]) % n[1], k = idx / (n[0] * n[1]);
    Vec3d p = {origin.x + double(i) * h, origin.y + double(j) * h, origin.z + double(k) * h};
    for (int c = 0; c < 3; ++c) p[c] += opt.jitter * h * Jitter(opt.seed, uint64_t(3 * idx + c));
    P[size_t(idx)] = p;
    in[size_t(idx)] = inside(p) ? 1 : 0;
  }
  if (stopped) return StopStatus("lattice fill");
  std::vector<Vec3d> out;
  for (int64_t idx = 0; idx < total; ++idx)
    if (in[size_t(idx)]) out.push_back(P[size_t(idx)]);
  control.Progress("fill", 1.0);
  if (out.size() < 4) return InvalidArgument("spacing {} leaves {} lattice points inside the surface", h, out.size());
  return out;
}

StatusOr<RestMesh> BuildFromSurface(const ClosedSurface& s, const LatticeOptions& opt, MeshReport* report,
                                    const BuildControl& control) {
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<Vec3d> X, FillSurface(s, opt, control));
  CarveOptions carve;
  carve.rule = CarveRule::Surface;
  carve.surface = &s;
  carve.max_edge = opt.max_edge == 0 ? std::sqrt(3.0) * (1 + 2 * opt.jitter) * opt.spacing : std::max(0.0, opt.max_edge);
  carve.parallel = opt.parallel;
  RestMesh unused;
  MeshReport unused_report;
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<Tet> tets, CarvedTets(X, carve, report, control, &unused, &unused_report));
  unused = RestMesh();  // renumbered below, so finalized again
  // Our own particles: drop those left in no tet, keep the lattice order of the rest.
  std::vector<int32_t> remap(X.size(), -1);
  for (const Tet& t : tets)
    for (int32_t v : t) remap[size_t(v)] = 0;
  std::vector<Vec3d> Y;
  for (size_t i = 0; i < X.size(); ++i)
    if (remap[i] == 0) {
      remap[i] = int32_t(Y.size());
      Y.push_back(X[i]);
    }
  for (Tet& t : tets)
    for (int32_t& v : t) v = remap[size_t(v)];
  if (report && Y.size() < X.size())
    report->notes.push_back(fmt::format("dropped {} lattice particles left in no tet", X.size() - Y.size()));
  if (report)
    report->notes.push_back(fmt::format("lattice spacing {:.4g}, jitter {:.3g} h, seed {}, edge bound {:.4g}",
                                        opt.spacing, opt.jitter, opt.seed, carve.max_edge));
  if (control.Stop()) return StopStatus("finalize");
  return FinalizeRestMesh(std::move(Y), std::move(tets), {}, report);
}

}  // namespace shardmesh
