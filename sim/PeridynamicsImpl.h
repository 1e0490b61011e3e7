// shardmesh sim: the per-particle kernel bodies of the peridynamic step, shared by the CPU
// loop (Simulator.cpp, OpenMP) and a future CUDA backend. Plain structs and SHARDMESH_HD
// functions only: no STL, no allocation, no atomics. Every kernel is a gather (a particle
// reads its neighbours and writes only its own outputs), so the sum order per particle is
// fixed and a run is bit-for-bit deterministic whatever the thread count.
//
// Model: bond-based peridynamics, prototype microelastic brittle (PMB) material
//   Silling, "Reformulation of elasticity theory for discontinuities and long-range forces",
//     J. Mech. Phys. Solids 48 (2000);
//   Parks, Lehoucq, Plimpton, Silling, "Implementing peridynamics within a molecular dynamics
//     code", Comput. Phys. Commun. 179 (2008) (LAMMPS PERI: micromodulus, short-range forces);
//   Silling & Askari, "A meshfree method based on the peridynamic model of solid mechanics",
//     Computers & Structures 83 (2005) (stable time step).
// The force on particle i from an intact bond to j is  c * s * V_i * V_j  along x_j - x_i,
// with stretch s = (|x_j - x_i| - |X_j - X_i|) / |X_j - X_i| and micromodulus
// c = 18 k / (pi delta^4). A bond breaks for good the first time s > s0 (tension only).
#pragma once

#include "core/common/Device.h"
#include "core/common/Vec.h"

#include <cstdint>

namespace shardmesh::sim {

/// Per-body constants the kernels read (indexed by body id).
struct BodyParams {
  double c = 0;         ///< micromodulus, N/m^6
  double s0 = 0;        ///< critical stretch; bonds of a body with s0 <= 0 never break
  double volume = 0;    ///< particle volume V, m^3
  double mass = 0;      ///< particle mass rho V, kg
  double spacing = 0;   ///< h, m
  double delta = 0;     ///< horizon, m
  double friction = 0;  ///< Coulomb coefficient against colliders
  int32_t motion = 0;   ///< Motion as int (0 dynamic, 1 rigid, 2 kinematic)
};

/// Per-particle bond lists, CSR over both directions: particle i's bonds are slots
/// [offsets[i], offsets[i+1]), neighbour ids ascending.
struct BondCsr {
  const int32_t* offsets;
  const int32_t* nbr;       ///< neighbour particle of each slot
  const int32_t* bond;      ///< bond id of each slot
  const double* rest_len;   ///< |X_j - X_i| of each slot
};

/// The uniform contact grid: a hashed table of cells of side 1 / inv_cell; bucket b holds
/// items[start[b] .. start[b+1]) in ascending particle id; key[j] is particle j's packed cell.
struct GridView {
  double inv_cell;
  uint32_t mask;            ///< table size - 1 (a power of two)
  const int32_t* start;
  const int32_t* items;
  const int64_t* key;
};

/// A static collider: 0 = half-space {x : (x - p) . n >= 0} (the ground), 1 = solid
/// axis-aligned box with centre p and half extents `half` (a table).
struct ColliderParams {
  int32_t kind;
  Vec3d p, n, half;
  double friction;
};

/// Contact constants: particles not joined by an intact bond repel when closer than
/// radius * (h_i + h_j) / 2 with stiffness  stiffness * min(c_i, c_j) V_i V_j / min(delta).
struct ContactParams {
  double radius;      ///< in spacings (LAMMPS PERI uses 0.9)
  double stiffness;   ///< multiple of the micromodulus (LAMMPS PERI: 15)
  double damping;     ///< damping ratio of the collider springs, [0, 1]
};

SHARDMESH_HD int64_t GridCoord(double x, double inv_cell) {
  double f = x * inv_cell;
  int64_t c = int64_t(f);
  return (double(c) > f) ? c - 1 : c;  // floor
}
SHARDMESH_HD int64_t PackCell(int64_t cx, int64_t cy, int64_t cz) {
  const int64_t m = (int64_t(1) << 21) - 1, o = int64_t(1) << 20;
  return (((cx + o) & m) << 42) | (((cy + o) & m) << 21) | ((cz + o) & m);
}
SHARDMESH_HD uint32_t HashCell(int64_t cx, int64_t cy, int64_t cz, uint32_t mask) {
  uint64_t h = uint64_t(cx) * 73856093ull ^ uint64_t(cy) * 19349663ull ^ uint64_t(cz) * 83492791ull;
  return uint32_t(h ^ (h >> 29)) & mask;
}

/// Bond forces on particle i (dynamic bodies only). Returns the force; a bond found past its
/// critical stretch contributes nothing, and its lower endpoint marks broken_new[bond] = 1
/// (so each byte has one writer); `*breaks` counts those marks. `*intact` counts the intact
/// bonds evaluated.
SHARDMESH_HD Vec3d BondForce(int32_t i, const Vec3d* x, BondCsr csr, const uint8_t* broken,
                             BodyParams bp, uint8_t* broken_new, int32_t* breaks, int32_t* intact) {
  Vec3d f{0, 0, 0};
  const double cvv = bp.c * bp.volume * bp.volume;
  const bool breakable = bp.s0 > 0;
  const Vec3d xi = x[i];
  int32_t nb = 0, ni = 0;
  for (int32_t k = csr.offsets[i]; k < csr.offsets[i + 1]; ++k) {
    const int32_t b = csr.bond[k];
    if (broken[b]) continue;
    const int32_t j = csr.nbr[k];
    const Vec3d d = x[j] - xi;
    const double r = Norm(d);
    const double L = csr.rest_len[k];
    const double s = (r - L) / L;
    if (breakable && s > bp.s0) {
      if (i < j) {
        broken_new[b] = 1;
        ++nb;
      }
      continue;
    }
    ++ni;
    if (r > 0) f = f + (cvv * s / r) * d;
  }
  *breaks = nb;
  *intact = ni;
  return f;
}

/// Whether i and j share an intact bond (binary search in i's ascending neighbour list).
SHARDMESH_HD bool IntactBond(int32_t i, int32_t j, BondCsr csr, const uint8_t* broken) {
  int32_t lo = csr.offsets[i], hi = csr.offsets[i + 1];
  while (lo < hi) {
    int32_t mid = lo + (hi - lo) / 2;
    if (csr.nbr[mid] < j) lo = mid + 1;
    else hi = mid;
  }
  return lo < csr.offsets[i + 1] && csr.nbr[lo] == j && !broken[csr.bond[lo]];
}

/// Short-range repulsion on particle i from every particle j within the contact distance
/// that is not joined to i by an intact bond (fragments and other bodies). Pairs inside one
/// non-dynamic body and pairs of two kinematic bodies are skipped.
SHARDMESH_HD Vec3d ContactForce(int32_t i, const Vec3d* x, const int32_t* body, const BodyParams* bodies,
                                BondCsr csr, const uint8_t* broken, GridView g, ContactParams cp) {
  Vec3d f{0, 0, 0};
  const Vec3d xi = x[i];
  const int32_t bi = body[i];
  const BodyParams pi = bodies[bi];
  const int64_t cx = GridCoord(xi.x, g.inv_cell), cy = GridCoord(xi.y, g.inv_cell), cz = GridCoord(xi.z, g.inv_cell);
  for (int64_t dz = -1; dz <= 1; ++dz)
    for (int64_t dy = -1; dy <= 1; ++dy)
      for (int64_t dx = -1; dx <= 1; ++dx) {
        const int64_t key = PackCell(cx + dx, cy + dy, cz + dz);
        const uint32_t h = HashCell(cx + dx, cy + dy, cz + dz, g.mask);
        for (int32_t k = g.start[h]; k < g.start[h + 1]; ++k) {
          const int32_t j = g.items[k];
          if (j == i || g.key[j] != key) continue;
          const int32_t bj = body[j];
          const BodyParams pj = bodies[bj];
          if (bi == bj && pi.motion != 0) continue;
          if (pi.motion == 2 && pj.motion == 2) continue;
          const Vec3d d = xi - x[j];
          const double rc = cp.radius * 0.5 * (pi.spacing + pj.spacing);
          const double r2 = Dot(d, d);
          if (r2 >= rc * rc) continue;
          if (bi == bj && IntactBond(i, j, csr, broken)) continue;
          const double r = std::sqrt(r2);
          const double cmin = pi.c < pj.c ? pi.c : pj.c;
          const double dmin = pi.delta < pj.delta ? pi.delta : pj.delta;
          const double kc = cp.stiffness * cmin * pi.volume * pj.volume / dmin;
          if (r > 0) f = f + (kc * (rc - r) / r) * d;
        }
      }
  return f;
}

/// Signed distance from x to a collider's surface (positive outside) and the outward normal.
SHARDMESH_HD double ColliderDistance(const ColliderParams& c, Vec3d x, Vec3d* n) {
  if (c.kind == 0) {
    *n = c.n;
    return Dot(x - c.p, c.n);
  }
  const Vec3d q = x - c.p;
  double out2 = 0, qmax = -1e300;
  int amax = 0;
  Vec3d v{0, 0, 0};
  for (int a = 0; a < 3; ++a) {
    const double s = q[a] < 0 ? -1.0 : 1.0;
    const double e = s * q[a] - c.half[a];
    if (e > 0) {
      v[a] = s * e;
      out2 += e * e;
    }
    if (e > qmax) {
      qmax = e;
      amax = a;
    }
  }
  if (out2 > 0) {
    const double d = std::sqrt(out2);
    *n = (1.0 / d) * v;
    return d;
  }
  Vec3d nn{0, 0, 0};
  nn[amax] = q[amax] < 0 ? -1.0 : 1.0;
  *n = nn;
  return qmax;
}

/// Penalty force of the static colliders on a particle of radius h/2 (spring as stiff as a
/// contact with its mirror image, a damper of ratio cp.damping, regularised Coulomb friction
/// capped so one step cannot reverse the sliding velocity).
SHARDMESH_HD Vec3d ColliderForce(Vec3d x, Vec3d v, BodyParams bp, const ColliderParams* colliders,
                                 int32_t num_colliders, ContactParams cp, double dt) {
  Vec3d f{0, 0, 0};
  const double rp = 0.5 * cp.radius * bp.spacing;
  const double kw = 2.0 * cp.stiffness * bp.c * bp.volume * bp.volume / bp.delta;
  for (int32_t c = 0; c < num_colliders; ++c) {
    Vec3d n;
    const double d = ColliderDistance(colliders[c], x, &n);
    const double pen = rp - d;
    if (pen <= 0) continue;
    const double vn = Dot(v, n);
    double fn = kw * pen - 2.0 * cp.damping * std::sqrt(kw * bp.mass) * vn;
    if (fn < 0) fn = 0;
    f = f + fn * n;
    const Vec3d vt = v - vn * n;
    const double vtn = Norm(vt);
    const double mu = colliders[c].friction < bp.friction ? colliders[c].friction : bp.friction;
    if (vtn > 0) {
      double ft = mu * fn;
      const double cap = bp.mass * vtn / dt;
      if (ft > cap) ft = cap;
      f = f - (ft / vtn) * vt;
    }
  }
  return f;
}

}  // namespace shardmesh::sim
