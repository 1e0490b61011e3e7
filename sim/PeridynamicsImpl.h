// shardmesh sim: the kernel bodies of the peridynamic step, shared by the CPU loops
// (Simulator.cpp, OpenMP) and the CUDA kernels (CudaSim.cu). Plain structs and SHARDMESH_HD
// functions only: no STL, no allocation, no atomics. Every kernel is a gather (a particle
// reads its neighbours and writes only its own outputs) and every sum has a fixed order
// (kLanes, kRigidChunks), so a run is bit-for-bit deterministic whatever the thread count,
// and the CPU and CUDA backends add the same numbers in the same order.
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
/// [offsets[i], offsets[i+1]), neighbour ids ascending. A bond's broken flag is kept per slot
/// (both slots of a bond are set when it breaks), so a particle reads its slots' flags as one
/// coalesced run instead of gathering them by bond id.
struct BondCsr {
  const int32_t* offsets;
  const int32_t* nbr;       ///< neighbour particle of each slot
  const int32_t* bond;      ///< bond id of each slot
  const double* rest_len;   ///< |X_j - X_i| of each slot
  const uint8_t* broken;    ///< 1 once the slot's bond broke (committed before this evaluation)
  /// Critical stretch of each slot's bond, or nullptr: every bond breaks at its body's s0.
  /// Set only when some material has a skin (Material::skin_factor): the bonds touching the
  /// skin break at skin_factor s0.
  const double* s0 = nullptr;
};

/// A load of data no thread writes during the kernel that reads it: through the read-only
/// data cache on the device (ld.global.nc), a plain load on the host. Same value either way.
template <class T>
SHARDMESH_HD T LoadRO(const T* p) {
#if defined(__CUDA_ARCH__)
  return __ldg(p);
#else
  return *p;
#endif
}
SHARDMESH_HD Vec3d LoadRO(const Vec3d* p) { return Vec3d{LoadRO(&p->x), LoadRO(&p->y), LoadRO(&p->z)}; }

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
  double skin;        ///< candidate-list skin, in spacings (ContactLists)
};

/// Contact candidate lists: Verlet lists with a skin, as LAMMPS' neighbor lists. At a build,
/// particle i lists the particles j that could ever touch it (ContactPossible) closer than
/// (radius + skin) (h_i + h_j) / 2, in the grid's cell order (ForEachContactCandidate); the
/// lists stay valid, holding every pair closer than the contact distance, until some particle
/// has moved more than skin h / 2 from where it was at the build (MovedPastHalfSkin): two
/// particles that each moved at most that much are still at least radius (h_i + h_j) / 2 apart
/// if they were not listed. Candidate n of i is j[i cap + n] for n < min(count[i], cap); the
/// ones past cap (count[i] > cap: the capacity overflowed) are enumerated again from the grid
/// of the build and x_build, which give the same candidates in the same order, so the force
/// is the same whatever the capacity.
struct ContactLists {
  int32_t cap;           ///< slots per particle
  const int32_t* count;  ///< N: candidates of each particle at the build (may exceed cap)
  const int32_t* j;      ///< N x cap: candidate particle ids
  const Vec3d* x_build;  ///< N: positions at the build
};

/// Slots per particle the lists start with when the capacity is automatic (a particle inside
/// a jittered lattice body has its 6 face neighbours and some of its 12 edge neighbours, 1.41
/// spacings away, within the default reach of 1.4 spacings: 16 held every candidate of the
/// benchmark cube).
constexpr int32_t kInitialListCapacity = 16;
/// The automatic capacity once a build found `max_count` candidates for some particle (more
/// than the capacity): a quarter more, rounded up to a multiple of 8.
SHARDMESH_HD int32_t GrownListCapacity(int32_t max_count) { return (max_count + max_count / 4 + 7) / 8 * 8; }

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

/// Lanes of one particle's force evaluation. A particle's bond slots and its contact candidates
/// are dealt to kLanes lanes (slot offsets[i] + l + kLanes t and candidate l + kLanes t go to
/// lane l), each lane sums its bond share then its contact share in ascending order, and the
/// lane partials are combined by the fixed tree of LaneTreeSum. The CPU loop runs the lanes one after another; the CUDA
/// kernel gives each particle one warp, a lane per thread, and combines with shuffles in the
/// same tree order. So both backends add the same numbers in the same order.
constexpr int32_t kLanes = 32;  // a power of two

/// One bond slot k of particle i: adds its force to *f unless the bond is broken (skipped)
/// or found past its critical stretch (then its lower endpoint marks broken_new[bond] = 1, so
/// each byte has one writer, and counts it in *breaks); intact bonds count in *intact.
/// cvv = c V^2 of i's body; breakable = s0 > 0.
SHARDMESH_HD void BondSlot(int32_t i, int32_t k, Vec3d xi, const Vec3d* x, BondCsr csr, double cvv, bool breakable,
                           double s0, uint8_t* broken_new, Vec3d* f, int32_t* breaks, int32_t* intact) {
  // The slot's words (coalesced over a warp's lanes) and the neighbour's position are all
  // loaded before the broken flag is tested, so the gather of x[j] does not wait for the flag;
  // the bond id is read only when the bond breaks.
  const int32_t j = LoadRO(csr.nbr + k);
  const double L = LoadRO(csr.rest_len + k);
  const uint8_t gone = LoadRO(csr.broken + k);
  const Vec3d xj = LoadRO(x + j);
  if (gone) return;
  const Vec3d d = xj - xi;
  const double r = Norm(d);
  const double s = (r - L) / L;
  if (breakable && s > (csr.s0 ? LoadRO(csr.s0 + k) : s0)) {
    if (i < j) {
      broken_new[csr.bond[k]] = 1;
      ++*breaks;
    }
    return;
  }
  ++*intact;
  if (r > 0) *f = *f + (cvv * s / r) * d;
}

/// Lane `lane`'s share of the bond forces on particle i (dynamic bodies only): slots
/// offsets[i] + lane, + kLanes, ... in ascending order (BondSlot each). `*breaks` and
/// `*intact` count as BondSlot does.
SHARDMESH_HD Vec3d BondForceLane(int32_t i, int32_t lane, const Vec3d* x, BondCsr csr, BodyParams bp,
                                 uint8_t* broken_new, int32_t* breaks, int32_t* intact) {
  Vec3d f{0, 0, 0};
  const double cvv = bp.c * bp.volume * bp.volume;
  const Vec3d xi = x[i];
  int32_t nb = 0, ni = 0;
  const int32_t end = csr.offsets[i + 1];
  for (int32_t k = csr.offsets[i] + lane; k < end; k += kLanes)
    BondSlot(i, k, xi, x, csr, cvv, bp.s0 > 0, bp.s0, broken_new, &f, &nb, &ni);
  *breaks = nb;
  *intact = ni;
  return f;
}

/// The bonds of particle i that lane `lane` marked broken_new in its last BondForceLane call
/// (the CUDA backend lists them): calls visit(bond) for each, in ascending slot order.
template <class Visit>
SHARDMESH_HD void ForEachNewBreakOfLane(int32_t i, int32_t lane, BondCsr csr, const uint8_t* broken_new,
                                        Visit visit) {
  for (int32_t k = csr.offsets[i] + lane; k < csr.offsets[i + 1]; k += kLanes) {
    if (i < csr.nbr[k] && !csr.broken[k] && broken_new[csr.bond[k]]) visit(csr.bond[k]);
  }
}

/// Whether i and j share an intact bond (binary search in i's ascending neighbour list).
SHARDMESH_HD bool IntactBond(int32_t i, int32_t j, BondCsr csr) {
  int32_t lo = csr.offsets[i], hi = csr.offsets[i + 1];
  while (lo < hi) {
    int32_t mid = lo + (hi - lo) / 2;
    if (csr.nbr[mid] < j) lo = mid + 1;
    else hi = mid;
  }
  return lo < csr.offsets[i + 1] && csr.nbr[lo] == j && !csr.broken[lo];
}

/// Whether particle j (body bj) can ever touch particle i (body bi) by contact: not i itself,
/// not of i's body when that is rigid or kinematic (its shape never changes), not two
/// kinematic bodies (neither is ever pushed).
SHARDMESH_HD bool ContactPossible(int32_t i, int32_t bi, const BodyParams& pi, int32_t j, int32_t bj,
                                  const BodyParams& pj) {
  if (j == i) return false;
  if (bi == bj && pi.motion != 0) return false;
  return !(pi.motion == 2 && pj.motion == 2);
}

/// Adds to *f the short-range repulsion on particle i (at xi, body bi) from particle j when
/// they are closer than the contact distance rc = radius (h_i + h_j) / 2 and not joined by an
/// intact bond (fragments and other bodies): (kc (rc - r) / r) (x_i - x_j) with
/// kc = stiffness * min(c_i, c_j) V_i V_j / min(delta_i, delta_j). j must be ContactPossible.
SHARDMESH_HD void AddContact(int32_t i, int32_t j, Vec3d xi, int32_t bi, const BodyParams& pi, const Vec3d* x,
                             const int32_t* body, const BodyParams* bodies, BondCsr csr, ContactParams cp,
                             Vec3d* f) {
  const int32_t bj = body[j];
  const BodyParams pj = bodies[bj];
  const Vec3d d = xi - x[j];
  const double rc = cp.radius * 0.5 * (pi.spacing + pj.spacing);
  const double r2 = Dot(d, d);
  if (r2 >= rc * rc) return;
  if (bi == bj && IntactBond(i, j, csr)) return;
  const double r = std::sqrt(r2);
  const double cmin = pi.c < pj.c ? pi.c : pj.c;
  const double dmin = pi.delta < pj.delta ? pi.delta : pj.delta;
  const double kc = cp.stiffness * cmin * pi.volume * pj.volume / dmin;
  if (r > 0) *f = *f + (kc * (rc - r) / r) * d;
}

/// Calls visit(j) for the particles j of grid cell `cell` (0..26, dx fastest, then dy, dz;
/// each -1..1 around the cell of xs[i]), in the bucket's ascending order, that are
/// ContactPossible for i and closer to it than reach (h_i + h_j) / 2, distances taken between
/// the positions xs (the grid must have been built at xs).
template <class Visit>
SHARDMESH_HD void ForEachContactInCell(int32_t i, int32_t cell, const Vec3d* xs, const int32_t* body,
                                       const BodyParams* bodies, GridView g, double reach, Visit visit) {
  const Vec3d xi = xs[i];
  const int32_t bi = body[i];
  const BodyParams pi = bodies[bi];
  const int64_t dx = cell % 3 - 1, dy = (cell / 3) % 3 - 1, dz = cell / 9 - 1;
  const int64_t cx = GridCoord(xi.x, g.inv_cell) + dx, cy = GridCoord(xi.y, g.inv_cell) + dy,
                cz = GridCoord(xi.z, g.inv_cell) + dz;
  const int64_t key = PackCell(cx, cy, cz);
  const uint32_t h = HashCell(cx, cy, cz, g.mask);
  for (int32_t k = g.start[h]; k < g.start[h + 1]; ++k) {
    const int32_t j = g.items[k];
    if (g.key[j] != key) continue;
    const int32_t bj = body[j];
    const BodyParams pj = bodies[bj];
    if (!ContactPossible(i, bi, pi, j, bj, pj)) continue;
    const Vec3d d = xi - xs[j];
    const double rs = reach * 0.5 * (pi.spacing + pj.spacing);
    if (Dot(d, d) < rs * rs) visit(j);
  }
}

/// Particle i's contact candidates in list order (see ContactLists): calls visit(n, j) for
/// n = 0, 1, ..., the particles of its 27 cells in cell order (ForEachContactInCell with reach
/// radius + skin) at the positions xs the grid was built at. None for kinematic particles
/// (they feel no force).
template <class Visit>
SHARDMESH_HD void ForEachContactCandidate(int32_t i, const Vec3d* xs, const int32_t* body, const BodyParams* bodies,
                                          GridView g, ContactParams cp, Visit visit) {
  if (bodies[body[i]].motion == 2) return;
  int32_t n = 0;
  for (int32_t c = 0; c < 27; ++c)
    ForEachContactInCell(i, c, xs, body, bodies, g, cp.radius + cp.skin, [&](int32_t j) { visit(n++, j); });
}

/// Builds particle i's candidate list from the grid built at positions x (which become its
/// x_build): candidate n < cap goes to list[i cap + n]. Returns the count (count[i]), which
/// may exceed cap (the rest are enumerated again by the force, ContactLists).
SHARDMESH_HD int32_t BuildContactList(int32_t i, const Vec3d* x, const int32_t* body, const BodyParams* bodies,
                                      GridView g, ContactParams cp, int32_t cap, int32_t* list) {
  int32_t count = 0;
  int32_t* row = list + int64_t(i) * cap;
  ForEachContactCandidate(i, x, body, bodies, g, cp, [&](int32_t n, int32_t j) {
    if (n < cap) row[n] = j;
    count = n + 1;
  });
  return count;
}

/// Relative slack of the rebuild test: a particle that moved a hair less than half the skin
/// (1e-9 of it, far above the rounding of the distances) already triggers a rebuild, so a
/// pair the lists miss is never found inside the contact distance by rounding.
constexpr double kSkinSlack = 1e-9;

/// Whether a particle at x (spacing h) has moved more than half the skin from x_build, its
/// position at the last list build; any such particle makes the lists stale (ContactLists).
SHARDMESH_HD bool MovedPastHalfSkin(Vec3d x, Vec3d x_build, double spacing, double skin) {
  const Vec3d d = x - x_build;
  const double lim = 0.5 * skin * spacing * (1 - kSkinSlack);
  return Dot(d, d) > lim * lim;
}

/// The direct contact search the candidate lists replace: the repulsion on particle i from
/// the particles of grid cell `cell` (ForEachContactInCell with reach radius, at the current
/// positions). Not used by the step; the tests' reference for the lists.
SHARDMESH_HD Vec3d ContactForceCell(int32_t i, int32_t cell, const Vec3d* x, const int32_t* body,
                                    const BodyParams* bodies, BondCsr csr, GridView g, ContactParams cp) {
  Vec3d f{0, 0, 0};
  const int32_t bi = body[i];
  const BodyParams pi = bodies[bi];
  ForEachContactInCell(i, cell, x, body, bodies, g, cp.radius,
                       [&](int32_t j) { AddContact(i, j, x[i], bi, pi, x, body, bodies, csr, cp, &f); });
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

// ---- one particle's force ---------------------------------------------------------------------

/// Everything the force on a particle reads (device or host pointers, N particles).
struct ForceArgs {
  const Vec3d* x;            ///< N positions
  const Vec3d* v;            ///< N velocities
  const int32_t* body;       ///< N body ids
  const BodyParams* bodies;  ///< per body
  BondCsr csr;               ///< with the per-slot broken flags (committed before this evaluation)
  uint8_t* broken_new;       ///< B: set by BondForceLane, committed after the evaluation
  GridView grid;              ///< the grid of the last list build (ContactLists)
  ContactLists lists;
  ContactParams cp;
  const ColliderParams* colliders;
  int32_t num_colliders;
  Vec3d gravity;   ///< m/s^2
  double damping;  ///< 1/s
  double dt;       ///< s (friction cap)
};

/// Calls visit(j) for particle i's contact candidates in list order: the listed ones, then
/// those past the capacity, enumerated again at the build positions (ContactLists).
template <class Visit>
SHARDMESH_HD void ForEachListedContact(int32_t i, const ForceArgs& a, Visit visit) {
  const ContactLists& L = a.lists;
  const int32_t count = L.count[i], listed = count < L.cap ? count : L.cap;
  for (int32_t n = 0; n < listed; ++n) visit(L.j[int64_t(i) * L.cap + n]);
  if (count > L.cap)
    ForEachContactCandidate(i, L.x_build, a.body, a.bodies, a.grid, a.cp, [&](int32_t n, int32_t j) {
      if (n >= L.cap) visit(j);
    });
}

/// Lane `lane` of particle i's force (see kLanes): its share of the bond forces (dynamic
/// bodies), then of the contact candidates (all but kinematic bodies): candidates n = lane,
/// lane + kLanes, ... of the list, then those past its capacity (enumerated again at the build
/// positions, ContactLists). kWithOverflow = false leaves the latter out: only for particles
/// whose list holds all their candidates (count[i] <= cap), for which it is the same function;
/// the CUDA backend's common-case kernel uses it, so that the enumeration's registers do not
/// weigh on it.
template <bool kWithOverflow = true>
SHARDMESH_HD Vec3d ForceLane(int32_t i, int32_t lane, const ForceArgs& a, int32_t* breaks, int32_t* intact) {
  const int32_t bi = a.body[i];
  const BodyParams p = a.bodies[bi];
  Vec3d f{0, 0, 0};
  *breaks = 0;
  *intact = 0;
  if (p.motion == 2) return f;
  if (p.motion == 0) f = BondForceLane(i, lane, a.x, a.csr, p, a.broken_new, breaks, intact);
  const Vec3d xi = a.x[i];
  const int32_t count = a.lists.count[i], cap = a.lists.cap, listed = count < cap ? count : cap;
  const int32_t* row = a.lists.j + int64_t(i) * cap;
  for (int32_t n = lane; n < listed; n += kLanes)
    AddContact(i, row[n], xi, bi, p, a.x, a.body, a.bodies, a.csr, a.cp, &f);
  if (kWithOverflow && count > cap)
    ForEachContactCandidate(i, a.lists.x_build, a.body, a.bodies, a.grid, a.cp, [&](int32_t n, int32_t j) {
      if (n >= cap && (n & (kLanes - 1)) == lane)
        AddContact(i, j, xi, bi, p, a.x, a.body, a.bodies, a.csr, a.cp, &f);
    });
  return f;
}

/// All kLanes lanes of particle i at once, as the CPU runs them: one pass over the slots in
/// ascending order, slot offsets[i] + l + kLanes t adding into lanes[l], then one pass over the
/// contact candidates (the listed ones, then those past the capacity), candidate n into
/// lanes[n mod kLanes] (so each lane adds the same terms in the same order as ForceLane(i, l)).
/// The result equals ForceLane(i, l) for every l bit for bit (tested), with one loop instead of
/// kLanes strided ones. *breaks, *intact: the lanes' totals.
SHARDMESH_HD void ForceLanesInOrder(int32_t i, const ForceArgs& a, Vec3d* lanes, int32_t* breaks, int32_t* intact) {
  const int32_t bi = a.body[i];
  const BodyParams p = a.bodies[bi];
  for (int32_t l = 0; l < kLanes; ++l) lanes[l] = Vec3d{0, 0, 0};
  *breaks = 0;
  *intact = 0;
  if (p.motion == 2) return;
  const Vec3d xi = a.x[i];
  if (p.motion == 0) {
    const double cvv = p.c * p.volume * p.volume;
    const int32_t k0 = a.csr.offsets[i], end = a.csr.offsets[i + 1];
    for (int32_t k = k0; k < end; ++k)
      BondSlot(i, k, xi, a.x, a.csr, cvv, p.s0 > 0, p.s0, a.broken_new, &lanes[(k - k0) & (kLanes - 1)], breaks, intact);
  }
  const int32_t count = a.lists.count[i], cap = a.lists.cap, listed = count < cap ? count : cap;
  const int32_t* row = a.lists.j + int64_t(i) * cap;
  for (int32_t n = 0; n < listed; ++n)
    AddContact(i, row[n], xi, bi, p, a.x, a.body, a.bodies, a.csr, a.cp, &lanes[n & (kLanes - 1)]);
  if (count > cap)
    ForEachContactCandidate(i, a.lists.x_build, a.body, a.bodies, a.grid, a.cp, [&](int32_t n, int32_t j) {
      if (n >= cap) AddContact(i, j, xi, bi, p, a.x, a.body, a.bodies, a.csr, a.cp, &lanes[n & (kLanes - 1)]);
    });
}

/// The fixed combining tree of the lane partials: for s = kLanes/2, ..., 1, p[l] += p[l + s]
/// for l < s; returns p[0]. (The CUDA kernel's __shfl_down steps add in exactly this order.)
SHARDMESH_HD Vec3d LaneTreeSum(Vec3d* p) {
  for (int32_t s = kLanes / 2; s >= 1; s /= 2)
    for (int32_t l = 0; l < s; ++l) p[l] = p[l] + p[l + s];
  return p[0];
}

/// Particle i's total force from its combined lane sum: colliders, gravity and damping added
/// (in this order); zero for kinematic bodies.
SHARDMESH_HD Vec3d FinishForce(int32_t i, Vec3d lanes, const ForceArgs& a) {
  const BodyParams p = a.bodies[a.body[i]];
  if (p.motion == 2) return {0, 0, 0};
  Vec3d f = lanes + ColliderForce(a.x[i], a.v[i], p, a.colliders, a.num_colliders, a.cp, a.dt);
  f = f + p.mass * a.gravity;
  if (p.motion == 0) f = f - (a.damping * p.mass) * a.v[i];
  return f;
}

/// Particle i's packed cell key and hash bucket in the contact grid.
SHARDMESH_HD void GridCell(Vec3d p, double inv_cell, uint32_t mask, int64_t* key, uint32_t* hash) {
  const int64_t cx = GridCoord(p.x, inv_cell), cy = GridCoord(p.y, inv_cell), cz = GridCoord(p.z, inv_cell);
  *key = PackCell(cx, cy, cz);
  *hash = HashCell(cx, cy, cz, mask);
}

// ---- integration (velocity Verlet) -------------------------------------------------------------

/// A free rigid body (Motion::Rigid): mass, centre of mass, linear and angular momentum, the
/// net force and torque of the last force evaluation, orientation (unit quaternion w, x, y, z)
/// and the inverse rest inertia tensor about the centre of mass (kg m^2)^-1.
struct RigidState {
  double mass = 0;
  Vec3d com{0, 0, 0}, P{0, 0, 0}, L{0, 0, 0}, F{0, 0, 0}, tau{0, 0, 0};
  double q[4] = {1, 0, 0, 0};
  Mat3d I0inv = Mat3d::Identity();
};

SHARDMESH_HD Mat3d QuatToMat(const double q[4]) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  return {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
           2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
           2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
}

/// World angular velocity of a rigid body, rad/s: R I0^-1 R^T L.
SHARDMESH_HD Vec3d RigidOmega(const RigidState& r) {
  const Mat3d R = QuatToMat(r.q);
  return (R * (r.I0inv * Transpose(R))) * r.L;
}

/// Half kick of the momenta by the last net force and torque.
SHARDMESH_HD void RigidKick(RigidState* r, double half) {
  r->P = r->P + half * r->F;
  r->L = r->L + half * r->tau;
}

/// First half of a step: half kick, then drift of the centre and the orientation
/// (q += dt/2 (0, w) q, renormalised).
SHARDMESH_HD void RigidKickDrift(RigidState* r, double dt) {
  const double half = 0.5 * dt;
  RigidKick(r, half);
  const Vec3d w = RigidOmega(*r);
  r->com = r->com + (dt / r->mass) * r->P;
  const double q[4] = {r->q[0], r->q[1], r->q[2], r->q[3]};
  r->q[0] = q[0] + half * (-w.x * q[1] - w.y * q[2] - w.z * q[3]);
  r->q[1] = q[1] + half * (w.x * q[0] + w.y * q[3] - w.z * q[2]);
  r->q[2] = q[2] + half * (-w.x * q[3] + w.y * q[0] + w.z * q[1]);
  r->q[3] = q[3] + half * (w.x * q[2] - w.y * q[1] + w.z * q[0]);
  const double qn = std::sqrt(r->q[0] * r->q[0] + r->q[1] * r->q[1] + r->q[2] * r->q[2] + r->q[3] * r->q[3]);
  for (int c = 0; c < 4; ++c) r->q[c] /= qn;
}

/// A rigid body's particle: position from its rest offset (X_i - rest centroid).
SHARDMESH_HD Vec3d RigidPosition(const RigidState& r, Vec3d rest_offset) { return r.com + QuatToMat(r.q) * rest_offset; }
/// A rigid body's particle at x: velocity v_c + w x (x - com).
SHARDMESH_HD Vec3d RigidVelocity(const RigidState& r, Vec3d w, Vec3d x) {
  return (1.0 / r.mass) * r.P + Cross(w, x - r.com);
}

/// Net force and torque on a rigid body in a fixed order: particle first + c + kRigidChunks t
/// goes to chunk c (summed in ascending order); chunks combine by the tree of ChunkTreeSum.
/// The CPU runs the chunks in turn, the CUDA kernel one block per body, a thread per chunk.
constexpr int32_t kRigidChunks = 256;
SHARDMESH_HD void RigidChunkSum(int32_t chunk, int32_t first, int32_t count, const Vec3d* x, const Vec3d* f, Vec3d com,
                                Vec3d* F, Vec3d* tau) {
  Vec3d a{0, 0, 0}, t{0, 0, 0};
  for (int32_t i = first + chunk; i < first + count; i += kRigidChunks) {
    a = a + f[i];
    t = t + Cross(x[i] - com, f[i]);
  }
  *F = a;
  *tau = t;
}
/// p[c] += p[c + s] for c < s, s = n/2, ..., 1 (n a power of two); returns p[0].
SHARDMESH_HD Vec3d ChunkTreeSum(Vec3d* p, int32_t n) {
  for (int32_t s = n / 2; s >= 1; s /= 2)
    for (int32_t c = 0; c < s; ++c) p[c] = p[c] + p[c + s];
  return p[0];
}

/// A kinematic body's pose for one step (computed on the host from its keyframes): the
/// particle with rest offset r sits at c + o0 + R0 r and moves to c + o1 + R1 r by the next
/// step (c: rest centroid; o0, R0 at time t, o1, R1 at t + dt).
struct KinematicPose {
  Vec3d c, o0, o1;
  Mat3d R0, R1;
};
/// Places a kinematic particle: position now, velocity (next - now) / dt.
SHARDMESH_HD void PlaceKinematicParticle(const KinematicPose& p, Vec3d rest_offset, double dt, Vec3d* x, Vec3d* v) {
  const Vec3d a = p.c + p.o0 + p.R0 * rest_offset, nx = p.c + p.o1 + p.R1 * rest_offset;
  *x = a;
  *v = (1.0 / dt) * (nx - a);
}

/// Half kick and drift of a dynamic particle.
SHARDMESH_HD void KickDrift(Vec3d* x, Vec3d* v, Vec3d f, double mass, double dt) {
  *v = *v + (0.5 * dt / mass) * f;
  *x = *x + dt * *v;
}
/// Half kick of a dynamic particle.
SHARDMESH_HD void Kick(Vec3d* v, Vec3d f, double mass, double dt) { *v = *v + (0.5 * dt / mass) * f; }

}  // namespace shardmesh::sim
