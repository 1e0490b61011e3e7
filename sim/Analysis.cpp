// shardmesh sim: fracture statistics of a run (see Analysis.h).
#include "sim/Analysis.h"
#include "sim/PointHash.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>

namespace shardmesh::sim {

std::vector<uint8_t> RestSurfaceParticles(const Model& m) {
  std::vector<std::array<int32_t, 3>> faces;
  faces.reserve(m.tets.size() * 4);
  for (const auto& t : m.tets)
    for (int skip = 0; skip < 4; ++skip) {
      std::array<int32_t, 3> f;
      int q = 0;
      for (int v = 0; v < 4; ++v)
        if (v != skip) f[size_t(q++)] = t[size_t(v)];
      std::sort(f.begin(), f.end());
      faces.push_back(f);
    }
  std::sort(faces.begin(), faces.end());
  std::vector<uint8_t> surface(size_t(m.num_particles()), 0);
  for (size_t k = 0; k < faces.size();) {
    size_t e = k + 1;
    while (e < faces.size() && faces[e] == faces[k]) ++e;
    if (e - k == 1)
      for (auto v : faces[k]) surface[size_t(v)] = 1;
    k = e;
  }
  return surface;
}

int RestBox::thinnest() const {
  int t = 0;
  for (int a = 1; a < 3; ++a)
    if (hi[a] - lo[a] < hi[t] - lo[t]) t = a;
  return t;
}

RestBox BodyRestBox(const Model& m, const BodyInfo& b) {
  RestBox box;
  for (int32_t i = b.first; i < b.first + b.count; ++i)
    for (int a = 0; a < 3; ++a) {
      box.lo[a] = std::min(box.lo[a], m.X[size_t(i)][a]);
      box.hi[a] = std::max(box.hi[a], m.X[size_t(i)][a]);
    }
  return box;
}

InteriorDamage HiddenInteriorDamage(const Simulator& sim, int32_t body, double threshold) {
  const Model& m = sim.model();
  const BodyInfo& b = m.bodies[size_t(body)];
  const std::vector<uint8_t> surface = RestSurfaceParticles(m);
  std::vector<int32_t> bonds(size_t(m.num_particles()), 0), broken(size_t(m.num_particles()), 0);
  for (size_t k = 0; k < m.bonds.size(); ++k)
    for (int e = 0; e < 2; ++e) {
      bonds[size_t(m.bonds[k][size_t(e)])]++;
      broken[size_t(m.bonds[k][size_t(e)])] += sim.broken()[k];
    }
  InteriorDamage r;
  for (int32_t i = b.first; i < b.first + b.count; ++i) {
    r.damage.push_back(bonds[size_t(i)] ? double(broken[size_t(i)]) / bonds[size_t(i)] : 0.0);
    r.surface.push_back(surface[size_t(i)]);
  }
  auto damaged = [&](int32_t i) { return r.damage[size_t(i - b.first)] > threshold; };
  // Damaged surface particles of the body, in the plane across its thinnest axis (that
  // coordinate zeroed): an interior particle is seen through a face when one lies within h.
  const int t = BodyRestBox(m, b).thinnest();
  auto planar = [&](int32_t i) {
    Vec3d p = m.X[size_t(i)];
    p[t] = 0;
    return p;
  };
  PointHash grid(b.spacing);
  for (int32_t i = b.first; i < b.first + b.count; ++i)
    if (surface[size_t(i)] && damaged(i)) grid.Add(planar(i));
  for (int32_t i = b.first; i < b.first + b.count; ++i) {
    if (surface[size_t(i)]) {
      ++r.surface_particles;
      r.surface_damaged += damaged(i);
      continue;
    }
    if (!damaged(i)) continue;
    ++r.interior;
    r.hidden += !grid.AnyWithin(planar(i));
  }
  return r;
}

namespace {

constexpr double kPi = 3.14159265358979323846;
// A ring sector is cracked when this share of its bonds is broken: a crack across a sector
// breaks 20..60% of them; the scattered bonds that a stress wave breaks, a few percent.
constexpr double kCrackedShare = 0.08;

RadialCracks Radial(const Simulator& sim, const BodyInfo& b, const std::vector<int64_t>& broken_bonds) {
  const Model& m = sim.model();
  const RestBox box = BodyRestBox(m, b);
  const Vec3d &lo = box.lo, &hi = box.hi;
  const int thin = box.thinnest();
  const int u = (thin + 1) % 3, v = (thin + 2) % 3;
  const double half = 0.5 * std::min(hi[u] - lo[u], hi[v] - lo[v]);
  double cu = 0, cv = 0;
  for (auto k : broken_bonds) {
    const auto& e = m.bonds[size_t(k)];
    cu += 0.5 * (m.X[size_t(e[0])][u] + m.X[size_t(e[1])][u]);
    cv += 0.5 * (m.X[size_t(e[0])][v] + m.X[size_t(e[1])][v]);
  }
  cu /= double(broken_bonds.size());
  cv /= double(broken_bonds.size());
  constexpr int kSectors = 36;
  // Bonds of the body, and broken ones, with their midpoint in each sector of the ring.
  std::array<int64_t, kSectors> all{}, cut{};
  const auto& broken = sim.broken();
  for (size_t k = 0; k < m.bonds.size(); ++k) {
    const auto& e = m.bonds[k];
    if (e[0] < b.first || e[0] >= b.first + b.count) continue;
    const double du = 0.5 * (m.X[size_t(e[0])][u] + m.X[size_t(e[1])][u]) - cu;
    const double dv = 0.5 * (m.X[size_t(e[0])][v] + m.X[size_t(e[1])][v]) - cv;
    const double r = std::sqrt(du * du + dv * dv);
    if (r < 0.5 * half || r > 0.8 * half) continue;
    const double ang = std::atan2(dv, du) + kPi;  // [0, 2 pi]
    const size_t s = size_t(std::min(kSectors - 1, int(ang / (2 * kPi) * kSectors)));
    all[s]++;
    cut[s] += broken[k] ? 1 : 0;
  }
  std::array<uint8_t, kSectors> hit{};
  for (int s = 0; s < kSectors; ++s) hit[size_t(s)] = all[size_t(s)] > 0 && cut[size_t(s)] >= kCrackedShare * double(all[size_t(s)]);
  RadialCracks rc;
  for (int s = 0; s < kSectors; ++s) {
    rc.sectors_cracked += hit[size_t(s)];
    if (hit[size_t(s)] && !hit[size_t((s + kSectors - 1) % kSectors)]) ++rc.runs;
  }
  if (rc.sectors_cracked == kSectors) rc.runs = 1;  // the whole ring is broken: one crack around
  return rc;
}

}  // namespace

FractureStats AnalyzeFracture(const Simulator& sim, int32_t dust_below) {
  const Model& m = sim.model();
  FractureStats st;
  st.dust_below = std::max(1, dust_below);
  std::vector<int32_t> label;
  st.pieces = sim.Fragments(&label);
  std::vector<int32_t> piece_size(size_t(st.pieces), 0);
  for (auto l : label) piece_size[size_t(l)]++;
  const std::vector<uint8_t> surface = RestSurfaceParticles(m);
  const auto& broken = sim.broken();

  // Bonds of each body (bonds never join two bodies).
  std::vector<std::vector<int64_t>> broken_of(m.bodies.size());
  std::vector<int64_t> bonds_of(m.bodies.size(), 0), edges_of(m.bodies.size(), 0), broken_edges_of(m.bodies.size(), 0),
      inside_of(m.bodies.size(), 0);
  for (size_t k = 0; k < m.bonds.size(); ++k) {
    const auto e = m.bonds[k];
    const size_t b = size_t(m.body[size_t(e[0])]);
    bonds_of[b]++;
    edges_of[b] += m.bond_edge[k];
    if (!broken[k]) continue;
    broken_of[b].push_back(int64_t(k));
    if (!m.bond_edge[k]) continue;
    broken_edges_of[b]++;
    inside_of[b] += !surface[size_t(e[0])] && !surface[size_t(e[1])];
  }

  for (size_t b = 0; b < m.bodies.size(); ++b) {
    const BodyInfo& info = m.bodies[b];
    BodyStats bs;
    bs.name = info.name;
    bs.motion = info.motion;
    bs.particles = info.count;
    bs.bonds = bonds_of[b];
    bs.broken_bonds = int64_t(broken_of[b].size());
    bs.edges = edges_of[b];
    bs.broken_edges = broken_edges_of[b];
    bs.broken_edges_inside = inside_of[b];
    // Pieces of this body's particles (a piece never spans two bodies).
    std::vector<int32_t> mine;
    for (int32_t i = info.first; i < info.first + info.count; ++i) mine.push_back(label[size_t(i)]);
    std::sort(mine.begin(), mine.end());
    mine.erase(std::unique(mine.begin(), mine.end()), mine.end());
    bs.pieces = int32_t(mine.size());
    std::vector<int32_t> sizes;
    int64_t dust = 0;
    int32_t main = mine.front();
    for (auto p : mine) {
      sizes.push_back(piece_size[size_t(p)]);
      if (piece_size[size_t(p)] < st.dust_below) dust += piece_size[size_t(p)];
      if (piece_size[size_t(p)] > piece_size[size_t(main)]) main = p;
    }
    std::sort(sizes.begin(), sizes.end(), std::greater<int32_t>());
    sizes.resize(std::min<size_t>(sizes.size(), 6));
    bs.largest = sizes;
    bs.dust = double(dust) / double(info.count);
    // Flat bodies: radial cracks.
    {
      const RestBox box = BodyRestBox(m, info);
      const Vec3d ext = box.hi - box.lo;
      bs.flat = std::min({ext.x, ext.y, ext.z}) < 0.25 * std::max({ext.x, ext.y, ext.z});
      if (bs.flat && !broken_of[b].empty()) bs.radial = Radial(sim, info, broken_of[b]);
    }
    // Parts past the main shape.
    if (!m.part.empty()) {
      int32_t maxpart = 0;
      for (int32_t i = info.first; i < info.first + info.count; ++i) maxpart = std::max<int32_t>(maxpart, m.part[size_t(i)]);
      for (int32_t q = 1; q <= maxpart; ++q) {
        PartStats ps;
        ps.part = q;
        std::vector<int32_t> pieces;
        int32_t in_main = 0;
        for (int32_t i = info.first; i < info.first + info.count; ++i) {
          if (m.part[size_t(i)] != q) continue;
          ps.particles++;
          in_main += label[size_t(i)] == main;
          pieces.push_back(label[size_t(i)]);
        }
        if (ps.particles == 0) continue;
        std::sort(pieces.begin(), pieces.end());
        ps.pieces = int32_t(std::unique(pieces.begin(), pieces.end()) - pieces.begin());
        ps.in_main = double(in_main) / double(ps.particles);
        bs.parts.push_back(ps);
      }
    }
    st.bodies.push_back(std::move(bs));
  }
  return st;
}

std::string FormatFractureStats(const FractureStats& st) {
  std::string out;
  for (const auto& b : st.bodies) {
    if (b.motion != Motion::Dynamic) continue;
    std::string largest;
    for (size_t k = 0; k < b.largest.size(); ++k) largest += fmt::format("{}{}", k ? " " : "", b.largest[k]);
    out += fmt::format("  {}: {} particles; {} pieces, largest [{}]; dust (< {}) {:.1f}%; broken bonds {} of {} ({:.1f}%), "
                       "tet edges {} ({} inside)",
                       b.name, b.particles, b.pieces, largest, st.dust_below, 100 * b.dust, b.broken_bonds, b.bonds,
                       b.bonds ? 100.0 * double(b.broken_bonds) / double(b.bonds) : 0.0, b.broken_edges,
                       b.broken_edges_inside);
    if (b.flat && b.broken_bonds > 0)
      out += fmt::format("; radial cracks {} ({} of 36 sectors)", b.radial.runs, b.radial.sectors_cracked);
    out += "\n";
    for (const auto& p : b.parts)
      out += fmt::format("    part {}: {} particles, {:.0f}% in the body's largest piece, in {} pieces{}\n", p.part,
                         p.particles, 100 * p.in_main, p.pieces, p.in_main < 0.5 ? " (broken off)" : "");
  }
  return out;
}

}  // namespace shardmesh::sim
