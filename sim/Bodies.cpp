// shardmesh sim: lattice filling, Freudenthal tets and horizon bonds (see Bodies.h).
#include "sim/Bodies.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace shardmesh::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

double ProfileRadius(const Shape& s, double y) {
  const auto& p = s.profile;
  if (y <= p.front()[0]) return p.front()[1];
  for (size_t i = 1; i < p.size(); ++i) {
    if (y <= p[i][0]) {
      double t = (y - p[i - 1][0]) / std::max(1e-300, p[i][0] - p[i - 1][0]);
      return p[i - 1][1] + t * (p[i][1] - p[i - 1][1]);
    }
  }
  return p.back()[1];
}

double MaxProfileRadius(const Shape& s) {
  double r = 0;
  for (auto& q : s.profile) r = std::max(r, q[1]);
  return r;
}

// Distance from (u, y) in a handle's plane to its arc: the outer half of an ellipse centred
// on the wall at mid-height, semi-axes (reach + wall offset, half the attachment span).
double HandleArcDistance(const Shape& s, const Shape::Handle& h, double u, double y) {
  double yc = 0.5 * (h.y_top + h.y_bottom), b = 0.5 * (h.y_top - h.y_bottom);
  double r0 = ProfileRadius(s, yc) - 0.5 * s.wall;
  double best = 1e300;
  const int n = 96;
  for (int k = 0; k <= n; ++k) {
    double phi = -0.5 * kPi + kPi * k / n;
    double pu = r0 + (h.reach + 0.5 * s.wall) * std::cos(phi), py = yc + b * std::sin(phi);
    best = std::min(best, (pu - u) * (pu - u) + (py - y) * (py - y));
  }
  return std::sqrt(best);
}

uint64_t SplitMix(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
double Uniform(uint64_t& state) { return double(SplitMix(state) >> 11) * (1.0 / 9007199254740992.0); }

}  // namespace

const char* ShapeKindName(Shape::Kind k) {
  switch (k) {
    case Shape::Kind::Sphere: return "sphere";
    case Shape::Kind::Box: return "box";
    case Shape::Kind::Cylinder: return "cylinder";
    case Shape::Kind::Plate: return "plate";
    case Shape::Kind::Vase: return "vase";
    case Shape::Kind::Mesh: return "mesh";
  }
  return "?";
}

StatusOr<Shape::Kind> ParseShapeKind(const std::string& s) {
  for (auto k : {Shape::Kind::Sphere, Shape::Kind::Box, Shape::Kind::Cylinder, Shape::Kind::Plate,
                 Shape::Kind::Vase, Shape::Kind::Mesh})
    if (s == ShapeKindName(k)) return k;
  return InvalidArgument("shape type '{}': expected sphere, box, cylinder, plate, vase or mesh", s);
}

void ShapeBounds(const Shape& s, Vec3d* lo, Vec3d* hi) {
  switch (s.kind) {
    case Shape::Kind::Sphere:
      *lo = {-s.radius, -s.radius, -s.radius};
      *hi = {s.radius, s.radius, s.radius};
      return;
    case Shape::Kind::Box:
      *lo = -0.5 * s.size;
      *hi = 0.5 * s.size;
      return;
    case Shape::Kind::Cylinder:
      *lo = {-s.radius, -0.5 * s.height, -s.radius};
      *hi = {s.radius, 0.5 * s.height, s.radius};
      return;
    case Shape::Kind::Plate:
      if (s.radius > 0) {
        *lo = {-s.radius, -0.5 * s.thickness, -s.radius};
        *hi = {s.radius, 0.5 * s.thickness, s.radius};
      } else {
        *lo = {-0.5 * s.size.x, -0.5 * s.thickness, -0.5 * s.size.z};
        *hi = {0.5 * s.size.x, 0.5 * s.thickness, 0.5 * s.size.z};
      }
      return;
    case Shape::Kind::Vase: {
      double r = MaxProfileRadius(s);
      for (auto& h : s.handles) r = std::max(r, ProfileRadius(s, 0.5 * (h.y_top + h.y_bottom)) + h.reach + s.wall + h.thickness);
      *lo = {-r, s.profile.front()[0], -r};
      *hi = {r, s.profile.back()[0], r};
      return;
    }
    case Shape::Kind::Mesh: {
      *lo = {1e300, 1e300, 1e300};
      *hi = {-1e300, -1e300, -1e300};
      for (auto& p : s.mesh_vertices)
        for (int a = 0; a < 3; ++a) {
          (*lo)[a] = std::min((*lo)[a], p[a]);
          (*hi)[a] = std::max((*hi)[a], p[a]);
        }
      return;
    }
  }
}

int32_t AnalyticPart(const Shape& s, Vec3d p) {
  switch (s.kind) {
    case Shape::Kind::Sphere: return Dot(p, p) <= s.radius * s.radius ? 0 : -1;
    case Shape::Kind::Box:
      return std::abs(p.x) <= 0.5 * s.size.x && std::abs(p.y) <= 0.5 * s.size.y && std::abs(p.z) <= 0.5 * s.size.z ? 0 : -1;
    case Shape::Kind::Cylinder:
      return std::abs(p.y) <= 0.5 * s.height && p.x * p.x + p.z * p.z <= s.radius * s.radius ? 0 : -1;
    case Shape::Kind::Plate:
      if (std::abs(p.y) > 0.5 * s.thickness) return -1;
      if (s.radius > 0) return p.x * p.x + p.z * p.z <= s.radius * s.radius ? 0 : -1;
      return std::abs(p.x) <= 0.5 * s.size.x && std::abs(p.z) <= 0.5 * s.size.z ? 0 : -1;
    case Shape::Kind::Vase: {
      double y0 = s.profile.front()[0], y1 = s.profile.back()[0];
      double rho = std::sqrt(p.x * p.x + p.z * p.z);
      if (p.y >= y0 && p.y <= y1) {
        double r = ProfileRadius(s, p.y);
        if (rho <= r && (rho >= r - s.wall || p.y <= y0 + s.bottom)) return 0;
      }
      for (size_t k = 0; k < s.handles.size(); ++k) {
        const auto& h = s.handles[k];
        double a = h.angle_deg * kPi / 180.0, cx = std::cos(a), cz = std::sin(a);
        double u = p.x * cx + p.z * cz, w = -p.x * cz + p.z * cx;
        if (u <= 0) continue;
        double d = HandleArcDistance(s, h, u, p.y);
        if (d * d + w * w <= 0.25 * h.thickness * h.thickness) return int32_t(k) + 1;
      }
      return -1;
    }
    case Shape::Kind::Mesh: return -1;
  }
  return -1;
}

bool InsideAnalytic(const Shape& s, Vec3d p) { return AnalyticPart(s, p) >= 0; }

StatusOr<LatticeBody> FillLattice(const Shape& shape, const LatticeOptions& o) {
  const double h = o.spacing;
  if (!(h > 0) || !std::isfinite(h)) return InvalidArgument("spacing {}: must be positive", h);
  if (!(o.horizon >= 1.8)) return InvalidArgument("horizon {} spacings: must be at least sqrt(3) so tet edges are bonds", o.horizon);
  if (!(o.jitter >= 0 && o.jitter < 0.5)) return InvalidArgument("jitter {}: must be in [0, 0.5)", o.jitter);
  if (shape.kind == Shape::Kind::Vase && shape.profile.size() < 2)
    return InvalidArgument("vase: profile needs at least 2 (y, r) points");
  if (shape.kind == Shape::Kind::Mesh && shape.mesh_faces.empty())
    return InvalidArgument("mesh '{}': no faces", shape.path);

  Vec3d lo, hi;
  ShapeBounds(shape, &lo, &hi);
  int64_t n[3];
  Vec3d origin;
  for (int a = 0; a < 3; ++a) {
    double ext = hi[a] - lo[a];
    n[a] = int64_t(std::floor(ext / h + 1e-9)) + 1;
    origin[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * h * double(n[a] - 1);
  }
  const int64_t total = n[0] * n[1] * n[2];
  if (total > 8 * o.max_particles)
    return ResourceExhausted("body lattice {} x {} x {} nodes: too many at spacing {}", n[0], n[1], n[2], h);
  auto node = [&](int64_t i, int64_t j, int64_t k) { return (k * n[1] + j) * n[0] + i; };
  auto lattice_pos = [&](int64_t i, int64_t j, int64_t k) {
    return Vec3d{origin.x + h * double(i), origin.y + h * double(j), origin.z + h * double(k)};
  };

  // 1. Inside mask.
  std::vector<uint8_t> inside(size_t(total), 0);
  std::vector<uint8_t> part(shape.kind == Shape::Kind::Mesh ? 0 : size_t(total), 0);  // AnalyticPart, where inside
  if (shape.kind == Shape::Kind::Mesh) {
    // One ray along +x per lattice row (y_j, z_k), nudged off the lattice so that it misses
    // mesh vertices and edges; a node is inside when an odd number of crossings lie left of it.
    const double ey = 1.234567e-4 * h, ez = 2.718281e-4 * h;
    std::vector<std::vector<double>> cross(size_t(n[1] * n[2]));
    const auto& V = shape.mesh_vertices;
    for (auto& f : shape.mesh_faces) {
      Vec3d a = V[size_t(f[0])], b = V[size_t(f[1])], c = V[size_t(f[2])];
      double ylo = std::min({a.y, b.y, c.y}), yhi = std::max({a.y, b.y, c.y});
      double zlo = std::min({a.z, b.z, c.z}), zhi = std::max({a.z, b.z, c.z});
      int64_t j0 = std::max<int64_t>(0, int64_t(std::ceil((ylo - ey - origin.y) / h)));
      int64_t j1 = std::min<int64_t>(n[1] - 1, int64_t(std::floor((yhi - ey - origin.y) / h)));
      int64_t k0 = std::max<int64_t>(0, int64_t(std::ceil((zlo - ez - origin.z) / h)));
      int64_t k1 = std::min<int64_t>(n[2] - 1, int64_t(std::floor((zhi - ez - origin.z) / h)));
      for (int64_t k = k0; k <= k1; ++k)
        for (int64_t j = j0; j <= j1; ++j) {
          double py = origin.y + h * double(j) + ey, pz = origin.z + h * double(k) + ez;
          // Barycentrics of (py, pz) in the (y, z) projection.
          double d = (b.y - a.y) * (c.z - a.z) - (c.y - a.y) * (b.z - a.z);
          if (d == 0) continue;
          double u = ((py - a.y) * (c.z - a.z) - (c.y - a.y) * (pz - a.z)) / d;
          double v = ((b.y - a.y) * (pz - a.z) - (py - a.y) * (b.z - a.z)) / d;
          if (u < 0 || v < 0 || u + v > 1) continue;
          cross[size_t(k * n[1] + j)].push_back(a.x + u * (b.x - a.x) + v * (c.x - a.x));
        }
    }
    for (int64_t k = 0; k < n[2]; ++k)
      for (int64_t j = 0; j < n[1]; ++j) {
        auto& xs = cross[size_t(k * n[1] + j)];
        std::sort(xs.begin(), xs.end());
        size_t c = 0;
        for (int64_t i = 0; i < n[0]; ++i) {
          double px = origin.x + h * double(i);
          while (c < xs.size() && xs[c] < px) ++c;
          inside[size_t(node(i, j, k))] = (c & 1) ? 1 : 0;
        }
      }
  } else {
    for (int64_t k = 0; k < n[2]; ++k)
      for (int64_t j = 0; j < n[1]; ++j)
        for (int64_t i = 0; i < n[0]; ++i) {
          const int32_t q = AnalyticPart(shape, lattice_pos(i, j, k));
          inside[size_t(node(i, j, k))] = q >= 0 ? 1 : 0;
          part[size_t(node(i, j, k))] = uint8_t(std::max(0, std::min(q, 255)));
        }
  }

  // 2. Freudenthal tets: in each cube, the 6 monotone paths from corner (0,0,0) to (1,1,1).
  static const int kPerm[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  std::vector<std::array<int64_t, 4>> ltets;
  for (int64_t k = 0; k + 1 < n[2]; ++k)
    for (int64_t j = 0; j + 1 < n[1]; ++j)
      for (int64_t i = 0; i + 1 < n[0]; ++i)
        for (auto& perm : kPerm) {
          int64_t c[3] = {i, j, k};
          std::array<int64_t, 4> t;
          t[0] = node(c[0], c[1], c[2]);
          bool ok = inside[size_t(t[0])] != 0;
          for (int s = 0; s < 3 && ok; ++s) {
            c[perm[s]] += 1;
            t[size_t(s + 1)] = node(c[0], c[1], c[2]);
            ok = inside[size_t(t[size_t(s + 1)])] != 0;
          }
          if (ok) ltets.push_back(t);
        }
  if (ltets.empty())
    return InvalidArgument("body ({}) fills no tet at spacing {}: spacing too large for the shape", ShapeKindName(shape.kind), h);

  // 3. Keep the particles that some tet uses, numbered in lattice order.
  std::vector<int32_t> id(size_t(total), -1);
  for (auto& t : ltets)
    for (auto v : t) id[size_t(v)] = 0;
  int64_t count = 0;
  for (auto& x : id)
    if (x == 0) x = int32_t(count++);
  if (count > o.max_particles)
    return ResourceExhausted("body ({}): {} particles exceed the limit {}", ShapeKindName(shape.kind), count, o.max_particles);

  LatticeBody out;
  out.X.resize(size_t(count));
  out.part.assign(size_t(count), 0);
  std::vector<std::array<int32_t, 3>> ijk(static_cast<size_t>(count));
  std::vector<Vec3d> offset(size_t(count), Vec3d{0, 0, 0});  // jitter, in units of h
  uint64_t rng = o.seed * 0x2545F4914F6CDD1Dull + 0x1234567ull;
  for (int64_t k = 0; k < n[2]; ++k)
    for (int64_t j = 0; j < n[1]; ++j)
      for (int64_t i = 0; i < n[0]; ++i) {
        int32_t p = id[size_t(node(i, j, k))];
        if (p < 0) continue;
        if (o.jitter > 0)
          for (int a = 0; a < 3; ++a) offset[size_t(p)][a] = (2 * Uniform(rng) - 1) * o.jitter;
        if (!part.empty()) out.part[size_t(p)] = part[size_t(node(i, j, k))];
        ijk[size_t(p)] = {int32_t(i), int32_t(j), int32_t(k)};
      }
  std::vector<std::array<int32_t, 4>> tets;
  tets.reserve(ltets.size());
  for (auto& lt : ltets) tets.push_back({id[size_t(lt[0])], id[size_t(lt[1])], id[size_t(lt[2])], id[size_t(lt[3])]});
  auto place = [&](int32_t p) {
    auto c = ijk[size_t(p)];
    return lattice_pos(c[0], c[1], c[2]) + h * offset[size_t(p)];
  };
  // A Freudenthal tet has |det| = h^3 on the lattice. A large jitter (>= 0.25) can flatten or
  // invert one; then its particles' offsets are halved until every tet keeps its lattice
  // orientation with |det| >= kMinDet h^3 (deterministic: a fixed order of passes).
  const double kMinDet = o.jitter >= 0.1 ? 0.1 : 1e-3;
  // From jitter 0.1 on, the particles are also pushed apart (Gauss-Seidel passes over lattice
  // neighbours, in id order) until no two are closer than min_gap h: two particles that start
  // inside each other's contact range would be thrown apart by the contact force the moment
  // their bond breaks. Offsets stay within +-kMaxOffset h of their lattice node.
  const double kMinGap = o.min_gap, kMaxOffset = 0.49;
  auto relax = [&]() {
    if (o.jitter < 0.1) return;
    for (int pass = 0; pass < 100; ++pass) {
      bool moved = false;
      for (int32_t p = 0; p < int32_t(count); ++p) {
        const auto c = ijk[size_t(p)];
        for (int dz = -1; dz <= 1; ++dz)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              if (dz < 0 || (dz == 0 && (dy < 0 || (dy == 0 && dx <= 0)))) continue;  // each pair once
              const int64_t i = c[0] + dx, j = c[1] + dy, k = c[2] + dz;
              if (i < 0 || j < 0 || k < 0 || i >= n[0] || j >= n[1] || k >= n[2]) continue;
              const int32_t q = id[size_t(node(i, j, k))];
              if (q < 0) continue;
              const Vec3d dv = Vec3d{double(dx), double(dy), double(dz)} + offset[size_t(q)] - offset[size_t(p)];
              const double r = Norm(dv);
              if (r >= kMinGap) continue;
              const Vec3d u = (1.0 / r) * dv;
              const double push = 0.5 * (kMinGap - r) + 1e-6;
              offset[size_t(p)] = offset[size_t(p)] - push * u;
              offset[size_t(q)] = offset[size_t(q)] + push * u;
              for (int32_t w : {p, q})
                for (int a = 0; a < 3; ++a)
                  offset[size_t(w)][a] = std::max(-kMaxOffset, std::min(kMaxOffset, offset[size_t(w)][a]));
              moved = true;
            }
      }
      if (!moved) return;
    }
  };
  relax();
  for (int pass = 0; pass < 40; ++pass) {
    std::vector<uint8_t> shrink(size_t(count), 0);
    bool any = false;
    for (auto& t : tets) {
      auto l = [&](int v) { auto c = ijk[size_t(t[size_t(v)])]; return lattice_pos(c[0], c[1], c[2]); };
      const double sgn = Det(l(0), l(1), l(2), l(3)) < 0 ? -1.0 : 1.0;
      const double det = sgn * Det(place(t[0]), place(t[1]), place(t[2]), place(t[3]));
      if (det >= kMinDet * h * h * h) continue;
      any = true;
      for (auto v : t) shrink[size_t(v)] = 1;
    }
    if (!any) break;
    if (pass == 39) return Internal("body tets degenerate after jitter {}", o.jitter);
    for (int32_t p = 0; p < int32_t(count); ++p)
      if (shrink[size_t(p)]) offset[size_t(p)] = 0.5 * offset[size_t(p)];
    if (pass < 3) relax();
  }
  for (int32_t p = 0; p < int32_t(count); ++p) out.X[size_t(p)] = place(p);
  out.tets.reserve(tets.size());
  for (auto t : tets) {
    double det = Det(out.X[size_t(t[0])], out.X[size_t(t[1])], out.X[size_t(t[2])], out.X[size_t(t[3])]);
    if (det < 0) std::swap(t[2], t[3]);
    if (!(std::abs(det) > 1e-3 * h * h * h))
      return Internal("body tet ({}, {}, {}, {}): degenerate after jitter", t[0], t[1], t[2], t[3]);
    out.tets.push_back(t);
  }

  // 4. Bonds: every pair whose lattice offset is within the horizon.
  const double r = o.horizon;
  // From jitter 0.1 on, a pair is bonded by its jittered distance (|X_q - X_p| <= delta), so the
  // bond family is no longer the lattice's; tet edges are always bonds. Below, by lattice offset.
  const bool by_distance = o.jitter >= 0.1;
  double max_off = 0;  // largest offset coordinate, in h (relaxing can push one past the jitter)
  for (auto& d : offset) max_off = std::max({max_off, std::abs(d.x), std::abs(d.y), std::abs(d.z)});
  const int R = int(std::floor(r + (by_distance ? 2 * max_off : 0.0) + 1e-9));
  std::vector<std::array<int32_t, 3>> offsets;
  for (int dz = -R; dz <= R; ++dz)
    for (int dy = -R; dy <= R; ++dy)
      for (int dx = -R; dx <= R; ++dx) {
        if (dx == 0 && dy == 0 && dz == 0) continue;
        const double rr = by_distance ? (r + 2 * std::sqrt(3.0) * max_off) : r;
        if (double(dx * dx + dy * dy + dz * dz) <= rr * rr + 1e-9) offsets.push_back({dx, dy, dz});
      }
  std::vector<int32_t> nbrs;
  for (int32_t p = 0; p < int32_t(count); ++p) {
    nbrs.clear();
    auto c = ijk[size_t(p)];
    for (auto& d : offsets) {
      int64_t i = c[0] + d[0], j = c[1] + d[1], k = c[2] + d[2];
      if (i < 0 || j < 0 || k < 0 || i >= n[0] || j >= n[1] || k >= n[2]) continue;
      int32_t q = id[size_t(node(i, j, k))];
      if (q <= p) continue;
      if (by_distance) {
        const bool edge = (d[0] >= 0 && d[1] >= 0 && d[2] >= 0 && d[0] <= 1 && d[1] <= 1 && d[2] <= 1) ||
                          (d[0] <= 0 && d[1] <= 0 && d[2] <= 0 && d[0] >= -1 && d[1] >= -1 && d[2] >= -1);
        if (!edge && Norm(out.X[size_t(q)] - out.X[size_t(p)]) > r * h * (1 + 1e-12)) continue;
      }
      // Keep the bond only when the lattice nodes nearest to the points at 1/3, 1/2 and 2/3
      // of it are inside: no bonds across a gap of one lattice layer or more (between limbs,
      // or between a handle and its wall). Tet edges always pass (their samples are corners).
      bool through = true;
      for (double t : {1.0 / 3.0, 0.5, 2.0 / 3.0}) {
        int64_t si = int64_t(std::floor(c[0] + t * d[0] + 0.5)), sj = int64_t(std::floor(c[1] + t * d[1] + 0.5)),
                sk = int64_t(std::floor(c[2] + t * d[2] + 0.5));
        through = through && inside[size_t(node(si, sj, sk))] != 0;
      }
      if (through) nbrs.push_back(q);
    }
    std::sort(nbrs.begin(), nbrs.end());
    for (auto q : nbrs) out.bonds.push_back({p, q});
  }

  // 5. Mark tet edges, asserting that each one is a bond.
  out.bond_edge.assign(out.bonds.size(), 0);
  for (size_t t = 0; t < out.tets.size(); ++t)
    for (int e = 0; e < 6; ++e) {
      static const int kE[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
      int32_t a = out.tets[t][size_t(kE[e][0])], b = out.tets[t][size_t(kE[e][1])];
      std::array<int32_t, 2> key{std::min(a, b), std::max(a, b)};
      auto it = std::lower_bound(out.bonds.begin(), out.bonds.end(), key);
      if (it == out.bonds.end() || *it != key)
        return Internal("tet {} edge ({}, {}) is not a bond: horizon {} too small", t, key[0], key[1], r);
      out.bond_edge[size_t(it - out.bonds.begin())] = 1;
    }
  return out;
}

}  // namespace shardmesh::sim
