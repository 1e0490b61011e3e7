#include "core/metrics/Metrics.h"
#include "core/common/DisjointSets.h"

#include "core/common/Vec.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/box_intersection_d.h>
#include <CGAL/intersections.h>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace shardmesh {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;

Status CheckShapes(const std::vector<float>& positions, const std::vector<uint32_t>& indices, const char* what) {
  if (positions.size() % 3) return InvalidArgument("{}: positions hold {} floats, not a multiple of 3", what, positions.size());
  if (indices.size() % 3) return InvalidArgument("{}: indices hold {} ids, not a multiple of 3", what, indices.size());
  const size_t V = positions.size() / 3;
  for (size_t i = 0; i < indices.size(); ++i)
    if (indices[i] >= V)
      return InvalidArgument("{}: triangle {} vertex {} is {}, out of range [0, {})", what, i / 3, i % 3, indices[i], V);
  return Status();
}


Vec3d At(const std::vector<float>& p, size_t v) { return {p[3 * v], p[3 * v + 1], p[3 * v + 2]}; }

}  // namespace

StatusOr<VertexErrorStats> VertexError(const std::vector<float>& positions, const std::vector<double>& truth,
                                       const std::vector<uint8_t>& has_truth, double unit) {
  if (truth.size() != positions.size())
    return InvalidArgument("vertex error: {} truth values for {} position values", truth.size(), positions.size());
  const size_t V = positions.size() / 3;
  if (!has_truth.empty() && has_truth.size() != V)
    return InvalidArgument("vertex error: has_truth holds {} flags for {} vertices", has_truth.size(), V);
  if (!(unit > 0)) return InvalidArgument("vertex error: unit {} is not positive", unit);
  VertexErrorStats s;
  double sum = 0;
  for (size_t v = 0; v < V; ++v) {
    if (!has_truth.empty() && !has_truth[v]) continue;
    const Vec3d d = At(positions, v) - Vec3d{truth[3 * v], truth[3 * v + 1], truth[3 * v + 2]};
    const double e = Norm(d) / unit;
    sum += e * e;
    if (e > s.max || s.worst_vertex < 0) s.max = e, s.worst_vertex = int64_t(v);
    ++s.count;
  }
  s.rms = s.count ? std::sqrt(sum / double(s.count)) : 0.0;
  return s;
}

StatusOr<SelfIntersectionReport> SelfIntersections(const std::vector<float>& positions,
                                                   const std::vector<uint32_t>& indices) {
  SHARDMESH_RETURN_IF_ERROR(CheckShapes(positions, indices, "self-intersections"));
  SelfIntersectionReport r;
  const size_t T = indices.size() / 3;
  std::vector<K::Triangle_3> tri;
  tri.reserve(T);
  using Box = CGAL::Box_intersection_d::Box_with_info_d<double, 3, size_t>;
  std::vector<Box> boxes;
  boxes.reserve(T);
  for (size_t t = 0; t < T; ++t) {
    K::Point_3 p[3];
    for (int k = 0; k < 3; ++k) {
      const Vec3d a = At(positions, indices[3 * t + k]);
      p[k] = K::Point_3(a.x, a.y, a.z);
    }
    tri.emplace_back(p[0], p[1], p[2]);
    if (tri.back().is_degenerate()) {
      ++r.degenerate;
      continue;
    }
    boxes.emplace_back(tri.back().bbox(), t);
  }
  auto shares = [&](size_t a, size_t b) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (indices[3 * a + i] == indices[3 * b + j]) return true;
    return false;
  };
  auto cb = [&](const Box& a, const Box& b) {
    const size_t ta = a.info(), tb = b.info();
    if (shares(ta, tb)) return;
    if (CGAL::do_intersect(tri[ta], tri[tb])) {
      if (r.pairs == 0) r.first_pair = {int64_t(std::min(ta, tb)), int64_t(std::max(ta, tb))};
      ++r.pairs;
    }
  };
  CGAL::box_self_intersection_d<CGAL::Sequential_tag>(boxes.begin(), boxes.end(), cb);
  return r;
}

double SignedVolume(const std::vector<float>& positions, const std::vector<uint32_t>& indices) {
  double v = 0;
  for (size_t t = 0; t + 2 < indices.size(); t += 3)
    v += Dot(At(positions, indices[t]), Cross(At(positions, indices[t + 1]), At(positions, indices[t + 2])));
  return v / 6.0;
}

std::vector<int32_t> VertexComponents(size_t num_vertices, const std::vector<uint32_t>& indices,
                                      int32_t* num_components) {
  DisjointSets d(num_vertices);
  std::vector<uint8_t> used(num_vertices, 0);
  for (size_t t = 0; t + 2 < indices.size(); t += 3) {
    for (int k = 0; k < 3; ++k) used[indices[t + k]] = 1;
    d.Unite(int32_t(indices[t]), int32_t(indices[t + 1]));
    d.Unite(int32_t(indices[t]), int32_t(indices[t + 2]));
  }
  std::vector<int32_t> label(num_vertices, -1), root_label(num_vertices, -1);
  int32_t n = 0;
  for (size_t v = 0; v < num_vertices; ++v) {
    if (!used[v]) continue;
    const int32_t r = d.Find(int32_t(v));
    if (root_label[r] < 0) root_label[r] = n++;
    label[v] = root_label[r];
  }
  if (num_components) *num_components = n;
  return label;
}

StatusOr<PieceVolumeReport> PieceVolumes(const std::vector<float>& positions, const std::vector<float>& rest,
                                         const std::vector<uint32_t>& indices, double min_rest_volume) {
  SHARDMESH_RETURN_IF_ERROR(CheckShapes(positions, indices, "piece volumes"));
  if (rest.size() != positions.size())
    return InvalidArgument("piece volumes: {} rest values for {} position values", rest.size(), positions.size());
  PieceVolumeReport r;
  int32_t n = 0;
  const auto label = VertexComponents(positions.size() / 3, indices, &n);
  r.volume.assign(n, 0.0);
  r.rest_volume.assign(n, 0.0);
  const size_t T = indices.size() / 3;
  r.triangle_piece.resize(T);
  for (size_t t = 0; t < T; ++t) {
    const uint32_t* f = &indices[3 * t];
    const int32_t p = label[f[0]];
    r.triangle_piece[t] = p;
    r.volume[p] += Dot(At(positions, f[0]), Cross(At(positions, f[1]), At(positions, f[2]))) / 6.0;
    r.rest_volume[p] += Dot(At(rest, f[0]), Cross(At(rest, f[1]), At(rest, f[2]))) / 6.0;
  }
  bool any = false;
  for (int32_t p = 0; p < n; ++p) {
    if (!(r.rest_volume[p] >= min_rest_volume) || r.rest_volume[p] == 0) continue;
    const double q = r.volume[p] / r.rest_volume[p];
    if (!any) r.min_ratio = r.max_ratio = q, any = true;
    r.min_ratio = std::min(r.min_ratio, q);
    r.max_ratio = std::max(r.max_ratio, q);
  }
  return r;
}

JumpReport Jumps(const std::vector<float>& prev_vertices, const std::vector<float>& vertices,
                 const std::vector<float>& prev_particles, const std::vector<float>& particles) {
  JumpReport r;
  const size_t V = std::min(prev_vertices.size(), vertices.size()) / 3;
  for (size_t v = 0; v < V; ++v) {
    const double d = Norm(At(vertices, v) - At(prev_vertices, v));
    if (d > r.max_vertex_jump) r.max_vertex_jump = d, r.worst_vertex = int64_t(v);
  }
  const size_t N = std::min(prev_particles.size(), particles.size()) / 3;
  for (size_t i = 0; i < N; ++i) r.max_particle_jump = std::max(r.max_particle_jump, Norm(At(particles, i) - At(prev_particles, i)));
  return r;
}

StatusOr<int64_t> FlippedNormals(const std::vector<float>& positions, const std::vector<float>& normals,
                                 const std::vector<uint32_t>& indices) {
  SHARDMESH_RETURN_IF_ERROR(CheckShapes(positions, indices, "flipped normals"));
  if (normals.size() != positions.size())
    return InvalidArgument("flipped normals: {} normal values for {} position values", normals.size(), positions.size());
  const size_t V = positions.size() / 3;
  std::vector<Vec3d> acc(V, Vec3d{0, 0, 0});
  for (size_t t = 0; t + 2 < indices.size(); t += 3) {
    const Vec3d a = At(positions, indices[t]);
    const Vec3d n = Cross(At(positions, indices[t + 1]) - a, At(positions, indices[t + 2]) - a);  // 2 x area x unit normal
    for (int k = 0; k < 3; ++k) acc[indices[t + k]] = acc[indices[t + k]] + n;
  }
  int64_t flipped = 0;
  for (size_t v = 0; v < V; ++v) {
    const double len = Norm(acc[v]);
    if (!(len > 0)) continue;
    if (Dot(acc[v], At(normals, v)) < 0) ++flipped;
  }
  return flipped;
}

StatusOr<double> MaxEdgeStretch(const std::vector<float>& positions, const std::vector<float>& rest,
                                const std::vector<uint32_t>& indices) {
  SHARDMESH_RETURN_IF_ERROR(CheckShapes(positions, indices, "edge stretch"));
  if (rest.size() != positions.size())
    return InvalidArgument("edge stretch: {} rest values for {} position values", rest.size(), positions.size());
  double worst = 0;
  for (size_t t = 0; t + 2 < indices.size(); t += 3)
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = indices[t + k], b = indices[t + (k + 1) % 3];
      const double L = Norm(At(rest, a) - At(rest, b));
      if (!(L > 0)) continue;
      worst = std::max(worst, std::abs(Norm(At(positions, a) - At(positions, b)) / L - 1.0));
    }
  return worst;
}

std::vector<float> SurfaceSamples(const std::vector<float>& positions, const std::vector<uint32_t>& indices) {
  // Only the vertices a triangle uses: shardmesh's vertex list is append-only and keeps
  // vertices whose triangles are gone (a particle's boundary corner once its faces broke).
  std::vector<uint8_t> used(positions.size() / 3, 0);
  for (uint32_t v : indices) used[v] = 1;
  std::vector<float> s;
  s.reserve(positions.size() + indices.size());
  for (size_t v = 0; v < used.size(); ++v)
    if (used[v]) s.insert(s.end(), positions.begin() + 3 * v, positions.begin() + 3 * v + 3);
  for (size_t t = 0; t + 2 < indices.size(); t += 3)
    for (int c = 0; c < 3; ++c)
      s.push_back((positions[3 * indices[t] + c] + positions[3 * indices[t + 1] + c] + positions[3 * indices[t + 2] + c]) /
                  3.0f);
  return s;
}

struct DistanceField::Impl {
  using Iterator = std::vector<K::Triangle_3>::const_iterator;
  using Primitive = CGAL::AABB_triangle_primitive<K, Iterator>;
  using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;
  std::vector<K::Triangle_3> tri;
  Tree tree;
};

DistanceField::DistanceField() : impl_(std::make_unique<Impl>()) {}
DistanceField::DistanceField(DistanceField&&) noexcept = default;
DistanceField& DistanceField::operator=(DistanceField&&) noexcept = default;
DistanceField::~DistanceField() = default;

StatusOr<DistanceField> DistanceField::Build(const std::vector<float>& positions, const std::vector<uint32_t>& indices) {
  SHARDMESH_RETURN_IF_ERROR(CheckShapes(positions, indices, "distance field"));
  DistanceField f;
  for (size_t t = 0; t + 2 < indices.size(); t += 3) {
    K::Point_3 p[3];
    for (int k = 0; k < 3; ++k) {
      const Vec3d a = At(positions, indices[t + k]);
      p[k] = K::Point_3(a.x, a.y, a.z);
    }
    K::Triangle_3 tr(p[0], p[1], p[2]);
    if (!tr.is_degenerate()) f.impl_->tri.push_back(tr);
  }
  if (f.impl_->tri.empty()) return InvalidArgument("distance field: the surface has no non-degenerate triangle");
  f.impl_->tree.insert(f.impl_->tri.begin(), f.impl_->tri.end());
  f.impl_->tree.accelerate_distance_queries();
  return f;
}

DistanceStats DistanceField::Query(const std::vector<float>& points, double unit) const {
  DistanceStats s;
  double sum = 0, sum2 = 0;
  for (size_t i = 0; i + 2 < points.size(); i += 3) {
    const K::Point_3 q(points[i], points[i + 1], points[i + 2]);
    const double d = std::sqrt(CGAL::to_double(impl_->tree.squared_distance(q))) / unit;
    sum += d;
    sum2 += d * d;
    s.max = std::max(s.max, d);
    ++s.count;
  }
  if (s.count) s.mean = sum / double(s.count), s.rms = std::sqrt(sum2 / double(s.count));
  return s;
}

CrackReport CracksOpen(const std::vector<std::array<int32_t, 2>>& cracks, const std::vector<int32_t>& piece,
                       const std::vector<int32_t>& region) {
  CrackReport r;
  r.cracks = int64_t(cracks.size());
  // Pairs (region, piece) present.
  std::vector<std::pair<int32_t, int32_t>> rp;
  for (size_t i = 0; i < piece.size() && i < region.size(); ++i)
    if (piece[i] >= 0 && region[i] >= 0) rp.push_back({region[i], piece[i]});
  std::sort(rp.begin(), rp.end());
  rp.erase(std::unique(rp.begin(), rp.end()), rp.end());
  // Crack pairs bridged by one region.
  std::vector<std::array<int32_t, 2>> bridged;
  for (size_t i = 0; i < rp.size();) {
    size_t j = i;
    while (j < rp.size() && rp[j].first == rp[i].first) ++j;
    for (size_t a = i; a < j; ++a)
      for (size_t b = a + 1; b < j; ++b) bridged.push_back({rp[a].second, rp[b].second});
    i = j;
  }
  std::sort(bridged.begin(), bridged.end());
  for (const auto& c : cracks) {
    const std::array<int32_t, 2> k{std::min(c[0], c[1]), std::max(c[0], c[1])};
    if (std::binary_search(bridged.begin(), bridged.end(), k)) {
      if (r.first_closed[0] < 0) r.first_closed = k;
    } else {
      ++r.open;
    }
  }
  return r;
}

}  // namespace shardmesh
