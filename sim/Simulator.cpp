// shardmesh sim: the CPU simulator (see Simulator.h). Loops here are the only place that
// launches work; their bodies are the kernels of PeridynamicsImpl.h.
#include "sim/Simulator.h"
#include "core/common/DisjointSets.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace shardmesh::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Below this many particles the loops run on one thread: a parallel region costs more than
// the work (and spinning threads hurt on a shared 2-core machine).
constexpr int32_t kParallelMin = 1024;

Mat3d QuatToMat(const double q[4]) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  return {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
           2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
           2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
}

bool Inverse(const Mat3d& A, Mat3d* out) {
  const double det = Determinant(A);
  if (!(std::abs(det) > 0)) return false;
  const auto& m = A.m;
  Mat3d r;
  r.m[0] = (m[4] * m[8] - m[5] * m[7]) / det;
  r.m[1] = (m[2] * m[7] - m[1] * m[8]) / det;
  r.m[2] = (m[1] * m[5] - m[2] * m[4]) / det;
  r.m[3] = (m[5] * m[6] - m[3] * m[8]) / det;
  r.m[4] = (m[0] * m[8] - m[2] * m[6]) / det;
  r.m[5] = (m[2] * m[3] - m[0] * m[5]) / det;
  r.m[6] = (m[3] * m[7] - m[4] * m[6]) / det;
  r.m[7] = (m[1] * m[6] - m[0] * m[7]) / det;
  r.m[8] = (m[0] * m[4] - m[1] * m[3]) / det;
  *out = r;
  return true;
}

bool Finite(Vec3d a) { return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z); }

}  // namespace

const char* MotionName(Motion m) {
  switch (m) {
    case Motion::Dynamic: return "dynamic";
    case Motion::Rigid: return "rigid";
    case Motion::Kinematic: return "kinematic";
  }
  return "?";
}

Mat3d EulerXYZ(Vec3d deg) {
  const double a = deg.x * kPi / 180, b = deg.y * kPi / 180, c = deg.z * kPi / 180;
  Mat3d Rx{{1, 0, 0, 0, std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a)}};
  Mat3d Ry{{std::cos(b), 0, std::sin(b), 0, 1, 0, -std::sin(b), 0, std::cos(b)}};
  Mat3d Rz{{std::cos(c), -std::sin(c), 0, std::sin(c), std::cos(c), 0, 0, 0, 1}};
  return Rz * (Ry * Rx);
}

void PathPose(const std::vector<Keyframe>& path, double t, Vec3d* offset, Vec3d* rot) {
  if (path.empty()) {
    *offset = {0, 0, 0};
    *rot = {0, 0, 0};
    return;
  }
  if (t <= path.front().t) {
    *offset = path.front().offset;
    *rot = path.front().rotation_deg;
    return;
  }
  for (size_t k = 1; k < path.size(); ++k) {
    if (t <= path[k].t) {
      const auto& a = path[k - 1];
      const auto& b = path[k];
      const double s = (t - a.t) / std::max(1e-300, b.t - a.t);
      *offset = a.offset + s * (b.offset - a.offset);
      *rot = a.rotation_deg + s * (b.rotation_deg - a.rotation_deg);
      return;
    }
  }
  *offset = path.back().offset;
  *rot = path.back().rotation_deg;
}

StatusOr<std::unique_ptr<Simulator>> Simulator::Create(Model model, SimParams params) {
  const int32_t N = model.num_particles();
  const int64_t B = model.num_bonds();
  if (N == 0) return InvalidArgument("model: no particles");
  if (model.v0.size() != size_t(N) || model.body.size() != size_t(N))
    return InvalidArgument("model: X has {} particles but v0 {} and body {}", N, model.v0.size(), model.body.size());
  if (model.bond_edge.size() != size_t(B))
    return InvalidArgument("model: {} bonds but {} bond_edge flags", B, model.bond_edge.size());
  if (!(params.fps > 0)) return InvalidArgument("fps {}: must be positive", params.fps);
  if (params.substeps < 0) return InvalidArgument("substeps {}: must be >= 0 (0 = automatic)", params.substeps);
  if (!(params.safety > 0 && params.safety <= 1)) return InvalidArgument("safety {}: must be in (0, 1]", params.safety);
  if (!(params.damping >= 0)) return InvalidArgument("damping {}: must be >= 0", params.damping);
  if (!(params.contact_radius > 0 && params.contact_radius <= 1.5))
    return InvalidArgument("contact radius {} spacings: must be in (0, 1.5]", params.contact_radius);
  if (!(params.contact_damping >= 0 && params.contact_damping <= 1))
    return InvalidArgument("contact damping {}: must be in [0, 1]", params.contact_damping);

  std::unique_ptr<Simulator> s(new Simulator());
  s->cp_ = {params.contact_radius, params.contact_stiffness, params.contact_damping};

  // Bodies.
  const int32_t nb = int32_t(model.bodies.size());
  int32_t expect = 0;
  for (int32_t b = 0; b < nb; ++b) {
    const auto& body = model.bodies[size_t(b)];
    if (body.first != expect || body.count <= 0)
      return InvalidArgument("body {} '{}': particle range [{}, {}) does not follow the previous body", b, body.name,
                             body.first, body.first + body.count);
    expect += body.count;
    if (body.material < 0 || body.material >= int32_t(model.materials.size()))
      return InvalidArgument("body {} '{}': material {} out of range", b, body.name, body.material);
    const auto& m = model.materials[size_t(body.material)];
    if (!(m.density > 0) || !(m.bulk_modulus > 0))
      return InvalidArgument("material '{}': density and stiffness must be positive", m.name);
    if (!(body.spacing > 0) || !(body.horizon > body.spacing))
      return InvalidArgument("body '{}': spacing {} and horizon {} must be positive, horizon > spacing", body.name,
                             body.spacing, body.horizon);
    BodyParams p;
    p.delta = body.horizon;
    p.c = 18.0 * m.bulk_modulus / (kPi * std::pow(p.delta, 4));
    p.s0 = body.motion == Motion::Dynamic ? CriticalStretch(m, p.delta) : 0.0;
    p.volume = body.particle_volume > 0 ? body.particle_volume : std::pow(body.spacing, 3);
    p.mass = m.density * p.volume;
    p.spacing = body.spacing;
    p.friction = m.friction;
    p.motion = int32_t(body.motion);
    s->bp_.push_back(p);
  }
  if (expect != N) return InvalidArgument("model: bodies cover {} particles, X has {}", expect, N);
  for (int32_t i = 0; i < N; ++i) {
    if (model.body[size_t(i)] < 0 || model.body[size_t(i)] >= nb)
      return InvalidArgument("particle {}: body {} out of range", i, model.body[size_t(i)]);
    if (!Finite(model.X[size_t(i)]) || !Finite(model.v0[size_t(i)]))
      return InvalidArgument("particle {}: position or velocity not finite", i);
  }

  // Bond CSR; bonds sorted (lo, hi) make each particle's neighbour list ascending.
  s->off_.assign(size_t(N) + 1, 0);
  for (int64_t b = 0; b < B; ++b) {
    auto e = model.bonds[size_t(b)];
    if (e[0] < 0 || e[1] >= N || e[0] >= e[1])
      return InvalidArgument("bond {} ({}, {}): ids must satisfy 0 <= lo < hi < {}", b, e[0], e[1], N);
    if (b > 0 && !(model.bonds[size_t(b - 1)] < e))
      return InvalidArgument("bond {} ({}, {}): bonds must be sorted and unique", b, e[0], e[1]);
    if (model.body[size_t(e[0])] != model.body[size_t(e[1])])
      return InvalidArgument("bond {} ({}, {}): joins two bodies", b, e[0], e[1]);
    s->off_[size_t(e[0]) + 1]++;
    s->off_[size_t(e[1]) + 1]++;
  }
  for (int32_t i = 0; i < N; ++i) s->off_[size_t(i) + 1] += s->off_[size_t(i)];
  s->nbr_.resize(size_t(2 * B));
  s->slot_bond_.resize(size_t(2 * B));
  s->slot_len_.resize(size_t(2 * B));
  {
    std::vector<int32_t> fill(s->off_.begin(), s->off_.end() - 1);
    for (int64_t b = 0; b < B; ++b) {
      auto e = model.bonds[size_t(b)];
      const double L = Norm(model.X[size_t(e[1])] - model.X[size_t(e[0])]);
      if (!(L > 0)) return InvalidArgument("bond {} ({}, {}): zero rest length", b, e[0], e[1]);
      for (int side = 0; side < 2; ++side) {
        int32_t a = e[size_t(side)], o = e[size_t(1 - side)];
        int32_t k = fill[size_t(a)]++;
        s->nbr_[size_t(k)] = o;
        s->slot_bond_[size_t(k)] = int32_t(b);
        s->slot_len_[size_t(k)] = L;
      }
    }
  }

  // Colliders.
  for (size_t c = 0; c < params.colliders.size(); ++c) {
    auto& col = params.colliders[c];
    ColliderParams cp{};
    cp.kind = int32_t(col.kind);
    cp.p = col.point;
    cp.friction = col.friction;
    if (col.kind == Collider::Kind::Plane) {
      const double n = Norm(col.normal);
      if (!(n > 0)) return InvalidArgument("collider {}: plane normal is zero", c);
      cp.n = (1.0 / n) * col.normal;
      col.normal = cp.n;
    } else {
      if (!(col.size.x > 0 && col.size.y > 0 && col.size.z > 0))
        return InvalidArgument("collider {}: box size must be positive", c);
      cp.half = 0.5 * col.size;
    }
    s->colliders_.push_back(cp);
  }

  // State.
  s->x_ = model.X;
  s->v_ = model.v0;
  s->f_.assign(size_t(N), {0, 0, 0});
  s->mass_.resize(size_t(N));
  for (int32_t i = 0; i < N; ++i) s->mass_[size_t(i)] = s->bp_[size_t(model.body[size_t(i)])].mass;
  s->broken_.assign(size_t(B), 0);
  s->broken_new_.assign(size_t(B), 0);
  s->break_frame_.assign(size_t(B), -1);
  s->breaks_.assign(size_t(N), 0);
  s->intact_.assign(size_t(N), 0);

  // Rigid and kinematic bodies.
  s->rigid_.resize(size_t(nb));
  s->centroid_.assign(size_t(nb), {0, 0, 0});
  s->rest_offset_.assign(size_t(N), {0, 0, 0});
  for (int32_t b = 0; b < nb; ++b) {
    const auto& body = model.bodies[size_t(b)];
    Vec3d c{0, 0, 0};
    for (int32_t i = body.first; i < body.first + body.count; ++i) c = c + model.X[size_t(i)];
    c = (1.0 / double(body.count)) * c;
    s->centroid_[size_t(b)] = c;
    for (int32_t i = body.first; i < body.first + body.count; ++i) s->rest_offset_[size_t(i)] = model.X[size_t(i)] - c;
    if (body.motion != Motion::Rigid) continue;
    auto& r = s->rigid_[size_t(b)];
    const double m = s->bp_[size_t(b)].mass;
    Mat3d I = Mat3d::Zero();
    r.com = c;
    for (int32_t i = body.first; i < body.first + body.count; ++i) {
      const Vec3d o = s->rest_offset_[size_t(i)], vi = model.v0[size_t(i)];
      r.mass += m;
      r.P = r.P + m * vi;
      r.L = r.L + m * Cross(o, vi);
      const double oo = Dot(o, o);
      for (int a = 0; a < 3; ++a)
        for (int bb = 0; bb < 3; ++bb) I(a, bb) += m * ((a == bb ? oo : 0.0) - o[a] * o[bb]);
    }
    if (!Inverse(I, &r.I0inv)) return InvalidArgument("body '{}': rigid body has a singular inertia tensor", body.name);
  }

  // Stable step: Silling & Askari's bound per particle, bonds plus the contacts it may feel.
  double stable = 1e300;
  for (int32_t i = 0; i < N; ++i) {
    const int32_t b = model.body[size_t(i)];
    const auto& p = s->bp_[size_t(b)];
    if (p.motion == int32_t(Motion::Kinematic)) continue;
    double K = 0;
    if (p.motion == int32_t(Motion::Dynamic))
      for (int32_t k = s->off_[size_t(i)]; k < s->off_[size_t(i) + 1]; ++k)
        K += p.c * p.volume * p.volume / s->slot_len_[size_t(k)];
    double kc = 0;
    for (const auto& q : s->bp_) {
      const double k1 = params.contact_stiffness * std::min(p.c, q.c) * p.volume * q.volume / std::min(p.delta, q.delta);
      kc = std::max(kc, k1 * std::max(1.0, (p.spacing / q.spacing) * (p.spacing / q.spacing)));
    }
    K += 12 * kc + 2.0 * params.contact_stiffness * p.c * p.volume * p.volume / p.delta;
    stable = std::min(stable, std::sqrt(2 * p.mass / K));
  }
  s->stable_dt_ = stable;
  const double frame_dt = 1.0 / params.fps;
  if (params.substeps == 0) {
    s->substeps_ = int32_t(std::max(1.0, std::ceil(frame_dt / (params.safety * stable) - 1e-9)));
  } else {
    s->substeps_ = params.substeps;
  }
  s->dt_ = frame_dt / double(s->substeps_);
  if (s->dt_ > stable)
    s->notes_.push_back(fmt::format("warning: step {:.3g} s (fps {}, {} substeps) exceeds the stable step {:.3g} s; "
                                    "use at least {} substeps",
                                    s->dt_, params.fps, s->substeps_, stable, int64_t(std::ceil(frame_dt / stable))));
  s->notes_.push_back(fmt::format("dt {:.3g} s, {} substeps per frame (stable dt {:.3g} s)", s->dt_, s->substeps_, stable));

  // Grid: cells as large as the largest contact distance.
  double hmax = 0;
  for (auto& p : s->bp_) hmax = std::max(hmax, p.spacing);
  s->cell_ = params.contact_radius * hmax;
  uint32_t T = 1;
  while (T < uint32_t(2 * N)) T <<= 1;
  s->grid_start_.assign(size_t(T) + 1, 0);
  s->grid_items_.resize(size_t(N));
  s->grid_key_.resize(size_t(N));
  s->grid_hash_.resize(size_t(N));

  s->model_ = std::move(model);
  s->params_ = std::move(params);
  s->PlaceKinematic(0);
  s->ComputeForces();
  s->broken_edges_last_.clear();
  s->broken_last_.clear();
  return s;
}

void Simulator::PlaceKinematic(double t) {
  for (size_t b = 0; b < model_.bodies.size(); ++b) {
    const auto& body = model_.bodies[b];
    if (body.motion != Motion::Kinematic) continue;
    Vec3d o0, r0, o1, r1;
    PathPose(body.path, t, &o0, &r0);
    PathPose(body.path, t + dt_, &o1, &r1);
    const Mat3d R0 = EulerXYZ(r0), R1 = EulerXYZ(r1);
    const Vec3d c = centroid_[b];
    for (int32_t i = body.first; i < body.first + body.count; ++i) {
      const Vec3d r = rest_offset_[size_t(i)];
      const Vec3d a = c + o0 + R0 * r, nx = c + o1 + R1 * r;
      x_[size_t(i)] = a;
      v_[size_t(i)] = (1.0 / dt_) * (nx - a);
    }
  }
}

void Simulator::BuildGrid() {
  const int32_t N = model_.num_particles();
  const double inv = 1.0 / cell_;
  const uint32_t mask = uint32_t(grid_start_.size() - 2);
#pragma omp parallel for schedule(static) if (N >= kParallelMin)
  for (int32_t i = 0; i < N; ++i) {
    const Vec3d p = x_[size_t(i)];
    const int64_t cx = GridCoord(p.x, inv), cy = GridCoord(p.y, inv), cz = GridCoord(p.z, inv);
    grid_key_[size_t(i)] = PackCell(cx, cy, cz);
    grid_hash_[size_t(i)] = HashCell(cx, cy, cz, mask);
  }
  std::fill(grid_start_.begin(), grid_start_.end(), 0);
  for (int32_t i = 0; i < N; ++i) grid_start_[size_t(grid_hash_[size_t(i)]) + 1]++;
  for (size_t h = 1; h < grid_start_.size(); ++h) grid_start_[h] += grid_start_[h - 1];
  // Stable fill: items of a bucket in ascending particle id.
  grid_cursor_.assign(grid_start_.begin(), grid_start_.end() - 1);
  for (int32_t i = 0; i < N; ++i) grid_items_[size_t(grid_cursor_[grid_hash_[size_t(i)]]++)] = i;
}

void Simulator::ComputeForces() {
  BuildGrid();
  const int32_t N = model_.num_particles();
  const BondCsr csr{off_.data(), nbr_.data(), slot_bond_.data(), slot_len_.data()};
  const GridView g{1.0 / cell_, uint32_t(grid_start_.size() - 2), grid_start_.data(), grid_items_.data(), grid_key_.data()};
  const Vec3d* x = x_.data();
  const int32_t* body = model_.body.data();
  const BodyParams* bp = bp_.data();
  const ColliderParams* cols = colliders_.data();
  const int32_t ncol = int32_t(colliders_.size());
  const Vec3d gvec = params_.gravity;
  const double damping = params_.damping;
  int64_t nbreaks = 0, nintact = 0;
#pragma omp parallel for schedule(static) reduction(+ : nbreaks, nintact) if (N >= kParallelMin)
  for (int32_t i = 0; i < N; ++i) {
    const BodyParams p = bp[body[i]];
    Vec3d f{0, 0, 0};
    if (p.motion != int32_t(Motion::Kinematic)) {
      if (p.motion == int32_t(Motion::Dynamic)) {
        int32_t nb = 0, ni = 0;
        f = BondForce(i, x, csr, broken_.data(), p, broken_new_.data(), &nb, &ni);
        nbreaks += nb;
        nintact += ni;
      }
      f = f + ContactForce(i, x, body, bp, csr, broken_.data(), g, cp_);
      f = f + ColliderForce(x[i], v_[size_t(i)], p, cols, ncol, cp_, dt_);
      f = f + p.mass * gvec;
      if (p.motion == int32_t(Motion::Dynamic)) f = f - (damping * p.mass) * v_[size_t(i)];
    }
    f_[size_t(i)] = f;
  }
  bond_updates_ += nintact / 2;
  if (nbreaks > 0) {
    const int64_t B = model_.num_bonds();
    for (int64_t b = 0; b < B; ++b) {
      if (!broken_new_[size_t(b)]) continue;
      broken_new_[size_t(b)] = 0;
      broken_[size_t(b)] = 1;
      break_frame_[size_t(b)] = int32_t(frame_ + 1);
      ++num_broken_;
      broken_last_.push_back(int32_t(b));
      if (model_.bond_edge[size_t(b)]) {
        ++num_broken_edges_;
        broken_edges_last_.push_back(int32_t(b));
      }
    }
  }
  // Net force and torque on each rigid body, summed in particle order.
  for (size_t b = 0; b < model_.bodies.size(); ++b) {
    const auto& body = model_.bodies[b];
    if (body.motion != Motion::Rigid) continue;
    auto& r = rigid_[b];
    r.F = {0, 0, 0};
    r.tau = {0, 0, 0};
    for (int32_t i = body.first; i < body.first + body.count; ++i) {
      r.F = r.F + f_[size_t(i)];
      r.tau = r.tau + Cross(x_[size_t(i)] - r.com, f_[size_t(i)]);
    }
  }
}

void Simulator::Step() {
  const int32_t N = model_.num_particles();
  const double dt = dt_, half = 0.5 * dt_;
  const int32_t* body = model_.body.data();
  // Kick and drift the dynamic particles.
#pragma omp parallel for schedule(static) if (N >= kParallelMin)
  for (int32_t i = 0; i < N; ++i) {
    if (bp_[size_t(body[i])].motion != int32_t(Motion::Dynamic)) continue;
    v_[size_t(i)] = v_[size_t(i)] + (half / mass_[size_t(i)]) * f_[size_t(i)];
    x_[size_t(i)] = x_[size_t(i)] + dt * v_[size_t(i)];
  }
  // Rigid bodies: kick momenta, drift centre and orientation, place particles.
  auto rigid_velocities = [&](size_t b) {
    const auto& body = model_.bodies[b];
    auto& r = rigid_[b];
    const Mat3d R = QuatToMat(r.q);
    const Mat3d Iinv = R * (r.I0inv * Transpose(R));
    const Vec3d w = Iinv * r.L, vc = (1.0 / r.mass) * r.P;
    for (int32_t i = body.first; i < body.first + body.count; ++i)
      v_[size_t(i)] = vc + Cross(w, x_[size_t(i)] - r.com);
    return w;
  };
  for (size_t b = 0; b < model_.bodies.size(); ++b) {
    const auto& body = model_.bodies[b];
    if (body.motion != Motion::Rigid) continue;
    auto& r = rigid_[b];
    r.P = r.P + half * r.F;
    r.L = r.L + half * r.tau;
    const Mat3d R = QuatToMat(r.q);
    const Vec3d w = (R * (r.I0inv * Transpose(R))) * r.L;
    r.com = r.com + (dt / r.mass) * r.P;
    double q[4] = {r.q[0], r.q[1], r.q[2], r.q[3]};
    // q += dt/2 (0, w) q
    r.q[0] = q[0] + half * (-w.x * q[1] - w.y * q[2] - w.z * q[3]);
    r.q[1] = q[1] + half * (w.x * q[0] + w.y * q[3] - w.z * q[2]);
    r.q[2] = q[2] + half * (-w.x * q[3] + w.y * q[0] + w.z * q[1]);
    r.q[3] = q[3] + half * (w.x * q[2] - w.y * q[1] + w.z * q[0]);
    const double qn = std::sqrt(r.q[0] * r.q[0] + r.q[1] * r.q[1] + r.q[2] * r.q[2] + r.q[3] * r.q[3]);
    for (double& c : r.q) c /= qn;
    const Mat3d R1 = QuatToMat(r.q);
    for (int32_t i = body.first; i < body.first + body.count; ++i)
      x_[size_t(i)] = r.com + R1 * rest_offset_[size_t(i)];
    rigid_velocities(b);
  }
  time_ += dt;
  PlaceKinematic(time_);
  ComputeForces();
#pragma omp parallel for schedule(static) if (N >= kParallelMin)
  for (int32_t i = 0; i < N; ++i) {
    if (bp_[size_t(body[i])].motion != int32_t(Motion::Dynamic)) continue;
    v_[size_t(i)] = v_[size_t(i)] + (half / mass_[size_t(i)]) * f_[size_t(i)];
  }
  for (size_t b = 0; b < model_.bodies.size(); ++b) {
    if (model_.bodies[b].motion != Motion::Rigid) continue;
    auto& r = rigid_[b];
    r.P = r.P + half * r.F;
    r.L = r.L + half * r.tau;
    rigid_velocities(b);
  }
}

Status Simulator::StepFrame() {
  broken_edges_last_.clear();
  broken_last_.clear();
  for (int32_t s = 0; s < substeps_; ++s) Step();
  ++frame_;
  const int32_t N = model_.num_particles();
  for (int32_t i = 0; i < N; ++i)
    if (!Finite(x_[size_t(i)]) || !Finite(v_[size_t(i)])) {
      const auto& b = model_.bodies[size_t(model_.body[size_t(i)])];
      return Internal("particle {} (body '{}') is no longer finite at frame {}: the step {:.3g} s is unstable", i,
                      b.name, frame_, dt_);
    }
  return absl::OkStatus();
}

Status Simulator::SetState(const std::vector<Vec3d>& x, const std::vector<Vec3d>& v) {
  const size_t N = x_.size();
  if (x.size() != N || v.size() != N)
    return InvalidArgument("state: {} positions and {} velocities for {} particles", x.size(), v.size(), N);
  for (size_t i = 0; i < N; ++i)
    if (!Finite(x[i]) || !Finite(v[i])) return InvalidArgument("state: particle {} not finite", i);
  x_ = x;
  v_ = v;
  ComputeForces();
  return absl::OkStatus();
}

void Simulator::PositionsFloat(std::vector<float>* out) const {
  out->resize(3 * x_.size());
  for (size_t i = 0; i < x_.size(); ++i) {
    (*out)[3 * i] = float(x_[i].x);
    (*out)[3 * i + 1] = float(x_[i].y);
    (*out)[3 * i + 2] = float(x_[i].z);
  }
}

int32_t Simulator::Fragments(std::vector<int32_t>* label) const {
  const int32_t N = model_.num_particles();
  const std::vector<int32_t> root = PairComponents(N, model_.bonds, broken_);
  std::vector<int32_t> id(size_t(N), -1);
  int32_t count = 0;
  if (label) label->resize(size_t(N));
  for (int32_t i = 0; i < N; ++i) {
    const int32_t r = root[size_t(i)];
    if (id[size_t(r)] < 0) id[size_t(r)] = count++;
    if (label) (*label)[size_t(i)] = id[size_t(r)];
  }
  return count;
}

Vec3d Simulator::Momentum() const {
  Vec3d p{0, 0, 0};
  for (size_t i = 0; i < x_.size(); ++i)
    if (bp_[size_t(model_.body[i])].motion != int32_t(Motion::Kinematic)) p = p + mass_[i] * v_[i];
  return p;
}

Energy Simulator::ComputeEnergy() const {
  Energy e;
  const int32_t N = model_.num_particles();
  for (int32_t i = 0; i < N; ++i) {
    const auto& p = bp_[size_t(model_.body[size_t(i)])];
    if (p.motion == int32_t(Motion::Kinematic)) continue;
    e.kinetic += 0.5 * p.mass * Dot(v_[size_t(i)], v_[size_t(i)]);
    e.gravity -= p.mass * Dot(params_.gravity, x_[size_t(i)]);
    const double rp = 0.5 * cp_.radius * p.spacing;
    const double kw = 2.0 * cp_.stiffness * p.c * p.volume * p.volume / p.delta;
    for (const auto& c : colliders_) {
      Vec3d n;
      const double pen = rp - ColliderDistance(c, x_[size_t(i)], &n);
      if (pen > 0) e.contact += 0.5 * kw * pen * pen;
    }
    // Particle contacts, each pair once (j > i), brute force: diagnostics only.
    for (int32_t j = i + 1; j < N; ++j) {
      const auto& q = bp_[size_t(model_.body[size_t(j)])];
      const int32_t bi = model_.body[size_t(i)], bj = model_.body[size_t(j)];
      if (bi == bj && p.motion != 0) continue;
      const double rc = cp_.radius * 0.5 * (p.spacing + q.spacing);
      const Vec3d d = x_[size_t(i)] - x_[size_t(j)];
      const double r2 = Dot(d, d);
      if (r2 >= rc * rc) continue;
      const BondCsr csr{off_.data(), nbr_.data(), slot_bond_.data(), slot_len_.data()};
      if (bi == bj && IntactBond(i, j, csr, broken_.data())) continue;
      const double kc = cp_.stiffness * std::min(p.c, q.c) * p.volume * q.volume / std::min(p.delta, q.delta);
      const double pen = rc - std::sqrt(r2);
      e.contact += 0.5 * kc * pen * pen;
    }
  }
  for (size_t b = 0; b < model_.bonds.size(); ++b) {
    if (broken_[b]) continue;
    const auto& p = bp_[size_t(model_.body[size_t(model_.bonds[b][0])])];
    if (p.motion != int32_t(Motion::Dynamic)) continue;
    const Vec3d d = x_[size_t(model_.bonds[b][1])] - x_[size_t(model_.bonds[b][0])];
    const double L = Norm(model_.X[size_t(model_.bonds[b][1])] - model_.X[size_t(model_.bonds[b][0])]);
    const double s = (Norm(d) - L) / L;
    e.bonds += 0.5 * p.c * p.volume * p.volume * s * s * L;
  }
  return e;
}

}  // namespace shardmesh::sim
