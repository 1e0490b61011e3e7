// shardmesh sim: the simulator (see Simulator.h). The CPU loops here and the CUDA kernels of
// CudaSim.cu are the only places that launch work; their bodies are PeridynamicsImpl.h's.
#include "sim/Simulator.h"
#include "core/common/DisjointSets.h"
#include "sim/Analysis.h"
#include "sim/PointHash.h"
#ifdef SHARDMESH_HAVE_CUDA
#include "sim/CudaSim.h"
#endif

#include <algorithm>
#include <cmath>
#include <numeric>

namespace shardmesh::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Below this many particles the loops run on one thread: a parallel region costs more than
// the work (and spinning threads hurt on a shared 2-core machine).
constexpr int32_t kParallelMin = 1024;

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
  if (!(params.contact_skin >= 0 && params.contact_skin <= 1))
    return InvalidArgument("contact skin {} spacings: must be in [0, 1]", params.contact_skin);
  if (params.contact_list_capacity < 0)
    return InvalidArgument("contact list capacity {}: must be >= 0 (0 = automatic)", params.contact_list_capacity);

  std::string reason;
  SHARDMESH_ASSIGN_OR_RETURN(const Device device, ChooseDevice(params.backend, &reason));
  std::unique_ptr<Simulator> s(new Simulator());
  s->device_ = device;
  s->backend_reason_ = reason;
  s->notes_.push_back(reason);
  s->cp_ = {params.contact_radius, params.contact_stiffness, params.contact_damping, params.contact_skin};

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
  s->slot_broken_.assign(size_t(2 * B), 0);
  s->bond_slot_.resize(size_t(2 * B));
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
        s->bond_slot_[size_t(2 * b + side)] = k;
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

  // Grid: cells as large as the largest reach of the candidate lists (contact distance plus
  // skin), so a particle's candidates lie in its 27 cells.
  double hmax = 0;
  for (auto& p : s->bp_) hmax = std::max(hmax, p.spacing);
  s->cell_ = (params.contact_radius + params.contact_skin) * hmax;
  uint32_t T = 1;
  while (T < uint32_t(2 * N)) T <<= 1;
  s->grid_start_.assign(size_t(T) + 1, 0);
  s->grid_items_.resize(size_t(N));
  s->grid_key_.resize(size_t(N));
  s->grid_hash_.resize(size_t(N));
  s->list_cap_fixed_ = params.contact_list_capacity > 0;
  s->list_cap_ = s->list_cap_fixed_ ? params.contact_list_capacity : kInitialListCapacity;

  s->model_ = std::move(model);
  s->params_ = std::move(params);
  s->BuildSkin();
  if (s->device_ == Device::Cuda) {
    SHARDMESH_RETURN_IF_ERROR(s->StartDevice());
  } else {
    s->PlaceKinematic(0);
    s->ComputeForces();
  }
  s->broken_edges_last_.clear();
  s->broken_last_.clear();
  return s;
}

// ---- CUDA backend ------------------------------------------------------------------------------

#ifdef SHARDMESH_HAVE_CUDA
namespace {
Status DeviceError(int code, const std::string& err) {
  return code == cuda::kResourceExhausted ? ResourceExhausted("{}", err) : Internal("{}", err);
}
}  // namespace

Simulator::~Simulator() { delete gpu_; }

size_t Simulator::device_bytes() const { return gpu_ ? gpu_->DeviceBytes() : 0; }
int32_t Simulator::contact_list_capacity() const { return gpu_ ? gpu_->ListCapacity() : list_cap_; }

void Simulator::ProfileDevice(bool on) {
  if (gpu_) gpu_->SetProfiling(on);
}

DeviceStepTimes Simulator::device_step_times() const {
  DeviceStepTimes t;
  if (!gpu_) return t;
  const cuda::StepTimes c = gpu_->Times();
  t.steps = c.steps;
  if (c.steps > 0) {
    t.begin_grid_ms = c.begin_grid_ms / double(c.steps);
    t.force_ms = c.force_ms / double(c.steps);
    t.step_ms = c.step_ms / double(c.steps);
  }
  return t;
}

Status Simulator::StartDevice() {
  const int32_t N = model_.num_particles();
  const int32_t NB = int32_t(model_.bodies.size());
  std::vector<int32_t> first(static_cast<size_t>(NB), 0), count(static_cast<size_t>(NB), 0),
      kin_slot(static_cast<size_t>(NB), -1);
  int32_t nk = 0;
  for (int32_t b = 0; b < NB; ++b) {
    first[size_t(b)] = model_.bodies[size_t(b)].first;
    count[size_t(b)] = model_.bodies[size_t(b)].count;
    if (model_.bodies[size_t(b)].motion == Motion::Kinematic) kin_slot[size_t(b)] = nk++;
  }
  cuda::SimArrays a;
  a.N = N;
  a.NB = NB;
  a.B = model_.num_bonds();
  a.x = x_.data();
  a.v = v_.data();
  a.mass = mass_.data();
  a.body = model_.body.data();
  a.rest_offset = rest_offset_.data();
  a.bodies = bp_.data();
  a.rigid = rigid_.data();
  a.first = first.data();
  a.count = count.data();
  a.kin_slot = kin_slot.data();
  a.num_kinematic = nk;
  a.off = off_.data();
  a.nbr = nbr_.data();
  a.bond = slot_bond_.data();
  a.rest_len = slot_len_.data();
  a.slot_s0 = slot_s0_.empty() ? nullptr : slot_s0_.data();
  a.bond_slot = bond_slot_.data();
  a.colliders = colliders_.data();
  a.num_colliders = int32_t(colliders_.size());
  a.cp = cp_;
  a.gravity = params_.gravity;
  a.damping = params_.damping;
  a.dt = dt_;
  for (const auto& e : model_.bonds) a.dynamic_bonds += bp_[size_t(model_.body[size_t(e[0])])].motion == 0;
  a.inv_cell = 1.0 / cell_;
  a.grid_mask = uint32_t(grid_start_.size() - 2);
  a.list_cap = list_cap_;
  a.list_cap_fixed = list_cap_fixed_;
  int code = 0;
  std::string err;
  gpu_ = cuda::Session::Create(a, &code, &err);
  if (!gpu_) return DeviceError(code, err);
  // The CPU's Create: kinematic bodies at t = 0, then the forces there.
  std::vector<KinematicPose> poses;
  for (size_t b = 0; b < model_.bodies.size(); ++b)
    if (model_.bodies[b].motion == Motion::Kinematic) poses.push_back(PoseAt(b, 0));
  if (gpu_->SetKinematicPoses(poses.data(), 1) || gpu_->Place() || gpu_->Forces())
    return DeviceError(code, gpu_->error());
  SHARDMESH_RETURN_IF_ERROR(SyncFromDevice());
  notes_.push_back(fmt::format("cuda: {:.1f} MiB of device memory; grid sort {}", double(gpu_->DeviceBytes()) / (1 << 20),
                               gpu_->SortSkipsUnchangedGrid() ? "only in the steps that rebuild the contact lists"
                                                              : "every step"));
  return absl::OkStatus();
}

Status Simulator::SyncFromDevice() {
  std::vector<cuda::BreakEvent> breaks;
  int64_t updates = 0;
  int32_t bad = -1;
  if (gpu_->Download(x_.data(), &breaks, &updates, &bad)) return DeviceError(cuda::kInternal, gpu_->error());
  v_stale_ = true;
  bond_updates_ += updates;
  list_builds_ = gpu_->ListBuilds();
  for (const auto& e : breaks) RecordBreak(e.bond);
  if (bad >= 0) {
    const auto& b = model_.bodies[size_t(model_.body[size_t(bad)])];
    return Internal("particle {} (body '{}') is no longer finite at frame {}: the step {:.3g} s is unstable", bad,
                    b.name, frame_ + 1, dt_);
  }
  return absl::OkStatus();
}

const std::vector<Vec3d>& Simulator::velocities() const {
  if (gpu_ && v_stale_) {
    if (gpu_->DownloadVelocities(v_.data())) {
      if (device_status_.ok()) device_status_ = DeviceError(cuda::kInternal, gpu_->error());
    } else {
      v_stale_ = false;
    }
  }
  return v_;
}
#else
Simulator::~Simulator() = default;
size_t Simulator::device_bytes() const { return 0; }
int32_t Simulator::contact_list_capacity() const { return list_cap_; }
void Simulator::ProfileDevice(bool) {}
DeviceStepTimes Simulator::device_step_times() const { return {}; }
Status Simulator::StartDevice() { return FailedPrecondition("this build has no CUDA"); }
Status Simulator::SyncFromDevice() { return absl::OkStatus(); }
const std::vector<Vec3d>& Simulator::velocities() const { return v_; }
#endif

KinematicPose Simulator::PoseAt(size_t b, double t) const {
  const auto& body = model_.bodies[b];
  Vec3d r0, r1;
  KinematicPose p;
  PathPose(body.path, t, &p.o0, &r0);
  PathPose(body.path, t + dt_, &p.o1, &r1);
  p.R0 = EulerXYZ(r0);
  p.R1 = EulerXYZ(r1);
  p.c = centroid_[b];
  return p;
}

void Simulator::RecordBreak(int32_t b) {
  broken_[size_t(b)] = 1;
  slot_broken_[size_t(bond_slot_[size_t(2 * b)])] = 1;
  slot_broken_[size_t(bond_slot_[size_t(2 * b + 1)])] = 1;
  break_frame_[size_t(b)] = int32_t(frame_ + 1);
  ++num_broken_;
  broken_last_.push_back(b);
  if (model_.bond_edge[size_t(b)]) {
    ++num_broken_edges_;
    broken_edges_last_.push_back(b);
  }
}

// ---- CPU backend -------------------------------------------------------------------------------

void Simulator::PlaceKinematic(double t) {
  for (size_t b = 0; b < model_.bodies.size(); ++b) {
    const auto& body = model_.bodies[b];
    if (body.motion != Motion::Kinematic) continue;
    const KinematicPose p = PoseAt(b, t);
    for (int32_t i = body.first; i < body.first + body.count; ++i)
      PlaceKinematicParticle(p, rest_offset_[size_t(i)], dt_, &x_[size_t(i)], &v_[size_t(i)]);
  }
}

void Simulator::BuildGrid() {
  const int32_t N = model_.num_particles();
  const double inv = 1.0 / cell_;
  const uint32_t mask = uint32_t(grid_start_.size() - 2);
#pragma omp parallel for schedule(static) if (N >= kParallelMin)
  for (int32_t i = 0; i < N; ++i) GridCell(x_[size_t(i)], inv, mask, &grid_key_[size_t(i)], &grid_hash_[size_t(i)]);
  std::fill(grid_start_.begin(), grid_start_.end(), 0);
  for (int32_t i = 0; i < N; ++i) grid_start_[size_t(grid_hash_[size_t(i)]) + 1]++;
  for (size_t h = 1; h < grid_start_.size(); ++h) grid_start_[h] += grid_start_[h - 1];
  // Stable fill: items of a bucket in ascending particle id.
  grid_cursor_.assign(grid_start_.begin(), grid_start_.end() - 1);
  for (int32_t i = 0; i < N; ++i) grid_items_[size_t(grid_cursor_[grid_hash_[size_t(i)]]++)] = i;
}

void Simulator::BuildContactLists() {
  const int32_t N = model_.num_particles();
  const GridView g{1.0 / cell_, uint32_t(grid_start_.size() - 2), grid_start_.data(), grid_items_.data(),
                   grid_key_.data()};
  list_count_.resize(size_t(N));
  for (;;) {
    list_j_.resize(size_t(N) * size_t(list_cap_));
    int32_t most = 0;
#pragma omp parallel for schedule(static) reduction(max : most) if (N >= kParallelMin)
    for (int32_t i = 0; i < N; ++i) {
      const int32_t n = BuildContactList(i, x_.data(), model_.body.data(), bp_.data(), g, cp_, list_cap_, list_j_.data());
      list_count_[size_t(i)] = n;
      most = std::max(most, n);
    }
    if (most <= list_cap_ || list_cap_fixed_) break;
    list_cap_ = GrownListCapacity(most);  // the same lists again, all stored
  }
  x_build_ = x_;
  ++list_builds_;
}

void Simulator::UpdateContactLists() {
  const int32_t N = model_.num_particles();
  bool moved = lists_stale_;
  if (!moved) {
    const int32_t* body = model_.body.data();
#pragma omp parallel for schedule(static) reduction(|| : moved) if (N >= kParallelMin)
    for (int32_t i = 0; i < N; ++i)
      moved = moved || MovedPastHalfSkin(x_[size_t(i)], x_build_[size_t(i)], bp_[size_t(body[i])].spacing, cp_.skin);
  }
  if (!moved) return;
  BuildGrid();
  BuildContactLists();
  lists_stale_ = false;
}

void Simulator::BuildSkin() {
  slot_s0_.clear();
  bool any = false;
  for (const auto& b : model_.bodies)
    any = any || (b.motion == Motion::Dynamic && model_.materials[size_t(b.material)].skin_factor != 1);
  if (!any) return;
  // Skin particles: a body's rest-surface particles and those within skin_depth of one (the
  // surface particles hashed in cells of that side).
  const std::vector<uint8_t> surface = RestSurfaceParticles(model_);
  std::vector<uint8_t> skin(surface);
  for (const auto& b : model_.bodies) {
    const Material& m = model_.materials[size_t(b.material)];
    const double d = m.skin_depth;
    if (b.motion != Motion::Dynamic || m.skin_factor == 1 || !(d > 0)) continue;
    PointHash near(d);
    for (int32_t i = b.first; i < b.first + b.count; ++i)
      if (surface[size_t(i)]) near.Add(model_.X[size_t(i)]);
    for (int32_t i = b.first; i < b.first + b.count; ++i)
      if (!surface[size_t(i)] && near.AnyWithin(model_.X[size_t(i)])) skin[size_t(i)] = 1;
  }
  slot_s0_.resize(slot_len_.size());
  for (int32_t i = 0; i < model_.num_particles(); ++i) {
    const int32_t bi = model_.body[size_t(i)];
    const BodyParams& p = bp_[size_t(bi)];
    const double f = model_.materials[size_t(model_.bodies[size_t(bi)].material)].skin_factor;
    for (int32_t k = off_[size_t(i)]; k < off_[size_t(i) + 1]; ++k)
      slot_s0_[size_t(k)] = (skin[size_t(i)] || skin[size_t(nbr_[size_t(k)])]) ? f * p.s0 : p.s0;
  }
}

ForceArgs Simulator::CpuForceArgs() {
  return ForceArgs{x_.data(),
                   v_.data(),
                   model_.body.data(),
                   bp_.data(),
                   BondCsr{off_.data(), nbr_.data(), slot_bond_.data(), slot_len_.data(), slot_broken_.data(),
                          slot_s0_.empty() ? nullptr : slot_s0_.data()},
                   broken_new_.data(),
                   GridView{1.0 / cell_, uint32_t(grid_start_.size() - 2), grid_start_.data(), grid_items_.data(),
                            grid_key_.data()},
                   ContactLists{list_cap_, list_count_.data(), list_j_.data(), x_build_.data()},
                   cp_,
                   colliders_.data(),
                   int32_t(colliders_.size()),
                   params_.gravity,
                   params_.damping,
                   dt_};
}

std::vector<int32_t> Simulator::ContactCandidates(int32_t i) const {
  std::vector<int32_t> out;
  if (gpu_ || i < 0 || size_t(i) >= list_count_.size()) return out;
  ForceArgs a{};
  a.body = model_.body.data();
  a.bodies = bp_.data();
  a.grid = GridView{1.0 / cell_, uint32_t(grid_start_.size() - 2), grid_start_.data(), grid_items_.data(),
                    grid_key_.data()};
  a.lists = ContactLists{list_cap_, list_count_.data(), list_j_.data(), x_build_.data()};
  a.cp = cp_;
  ForEachListedContact(i, a, [&](int32_t j) { out.push_back(j); });
  return out;
}

void Simulator::ComputeForces() {
  UpdateContactLists();
  const int32_t N = model_.num_particles();
  const ForceArgs a = CpuForceArgs();
  int64_t nbreaks = 0, nintact = 0;
#pragma omp parallel for schedule(static) reduction(+ : nbreaks, nintact) if (N >= kParallelMin)
  for (int32_t i = 0; i < N; ++i) {
    Vec3d lanes[kLanes];
    int32_t nb = 0, ni = 0;
    ForceLanesInOrder(i, a, lanes, &nb, &ni);
    nbreaks += nb;
    nintact += ni;
    f_[size_t(i)] = FinishForce(i, LaneTreeSum(lanes), a);
  }
  bond_updates_ += nintact / 2;
  if (nbreaks > 0) {
    const int64_t B = model_.num_bonds();
    for (int64_t b = 0; b < B; ++b) {
      if (!broken_new_[size_t(b)]) continue;
      broken_new_[size_t(b)] = 0;
      RecordBreak(int32_t(b));
    }
  }
  // Net force and torque on each rigid body, in RigidChunkSum's fixed order.
  for (size_t b = 0; b < model_.bodies.size(); ++b) {
    const auto& body = model_.bodies[b];
    if (body.motion != Motion::Rigid) continue;
    auto& r = rigid_[b];
    Vec3d F[kRigidChunks], tau[kRigidChunks];
    for (int32_t c = 0; c < kRigidChunks; ++c)
      RigidChunkSum(c, body.first, body.count, x_.data(), f_.data(), r.com, &F[c], &tau[c]);
    r.F = ChunkTreeSum(F, kRigidChunks);
    r.tau = ChunkTreeSum(tau, kRigidChunks);
  }
}

void Simulator::CpuStep() {
  const int32_t N = model_.num_particles();
  const double dt = dt_, half = 0.5 * dt_;
  const int32_t* body = model_.body.data();
  // Kick and drift the dynamic particles.
#pragma omp parallel for schedule(static) if (N >= kParallelMin)
  for (int32_t i = 0; i < N; ++i) {
    if (bp_[size_t(body[i])].motion != int32_t(Motion::Dynamic)) continue;
    KickDrift(&x_[size_t(i)], &v_[size_t(i)], f_[size_t(i)], mass_[size_t(i)], dt);
  }
  // Rigid bodies: kick momenta, drift centre and orientation, place particles.
  for (size_t b = 0; b < model_.bodies.size(); ++b) {
    const auto& bd = model_.bodies[b];
    if (bd.motion != Motion::Rigid) continue;
    auto& r = rigid_[b];
    RigidKickDrift(&r, dt);
    const Vec3d w = RigidOmega(r);
    for (int32_t i = bd.first; i < bd.first + bd.count; ++i) {
      x_[size_t(i)] = RigidPosition(r, rest_offset_[size_t(i)]);
      v_[size_t(i)] = RigidVelocity(r, w, x_[size_t(i)]);
    }
  }
  PlaceKinematic(time_ + dt);
  ComputeForces();
#pragma omp parallel for schedule(static) if (N >= kParallelMin)
  for (int32_t i = 0; i < N; ++i) {
    if (bp_[size_t(body[i])].motion != int32_t(Motion::Dynamic)) continue;
    Kick(&v_[size_t(i)], f_[size_t(i)], mass_[size_t(i)], dt);
  }
  for (size_t b = 0; b < model_.bodies.size(); ++b) {
    const auto& bd = model_.bodies[b];
    if (bd.motion != Motion::Rigid) continue;
    auto& r = rigid_[b];
    RigidKick(&r, half);
    const Vec3d w = RigidOmega(r);
    for (int32_t i = bd.first; i < bd.first + bd.count; ++i) v_[size_t(i)] = RigidVelocity(r, w, x_[size_t(i)]);
  }
}

// ---- both --------------------------------------------------------------------------------------

// One step on the current backend; time advances by dt.
void Simulator::StepOnce() {
#ifdef SHARDMESH_HAVE_CUDA
  if (gpu_) {
    if (gpu_->Step() && device_status_.ok()) device_status_ = DeviceError(cuda::kInternal, gpu_->error());
    time_ += dt_;
    return;
  }
#endif
  CpuStep();
  time_ += dt_;
}

void Simulator::Step() {
#ifdef SHARDMESH_HAVE_CUDA
  if (gpu_) {
    std::vector<KinematicPose> poses;
    for (size_t b = 0; b < model_.bodies.size(); ++b)
      if (model_.bodies[b].motion == Motion::Kinematic) poses.push_back(PoseAt(b, time_ + dt_));
    if (gpu_->SetKinematicPoses(poses.data(), 1) && device_status_.ok())
      device_status_ = DeviceError(cuda::kInternal, gpu_->error());
    StepOnce();
    Status st = SyncFromDevice();
    if (!st.ok() && device_status_.ok()) device_status_ = st;
    return;
  }
#endif
  StepOnce();
}

Status Simulator::StepFrame() {
  SHARDMESH_RETURN_IF_ERROR(device_status_);
  broken_edges_last_.clear();
  broken_last_.clear();
#ifdef SHARDMESH_HAVE_CUDA
  if (gpu_) {
    // Every step's kinematic poses go up at once; time advances as StepOnce advances it.
    std::vector<KinematicPose> poses;
    double t = time_;
    for (int32_t s = 0; s < substeps_; ++s) {
      t += dt_;
      for (size_t b = 0; b < model_.bodies.size(); ++b)
        if (model_.bodies[b].motion == Motion::Kinematic) poses.push_back(PoseAt(b, t));
    }
    if (gpu_->SetKinematicPoses(poses.data(), substeps_)) return DeviceError(cuda::kInternal, gpu_->error());
    for (int32_t s = 0; s < substeps_; ++s) StepOnce();
    SHARDMESH_RETURN_IF_ERROR(device_status_);
    SHARDMESH_RETURN_IF_ERROR(SyncFromDevice());
    ++frame_;
    return absl::OkStatus();
  }
#endif
  for (int32_t s = 0; s < substeps_; ++s) StepOnce();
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
  lists_stale_ = true;
#ifdef SHARDMESH_HAVE_CUDA
  if (gpu_) {
    if (gpu_->SetState(x.data(), v.data()) || gpu_->Forces()) return DeviceError(cuda::kInternal, gpu_->error());
    return SyncFromDevice();
  }
#endif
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
    if (bp_[size_t(model_.body[i])].motion != int32_t(Motion::Kinematic)) p = p + mass_[i] * velocities()[i];
  return p;
}

Energy Simulator::ComputeEnergy() const {
  Energy e;
  const int32_t N = model_.num_particles();
  const std::vector<Vec3d>& v = velocities();
  for (int32_t i = 0; i < N; ++i) {
    const auto& p = bp_[size_t(model_.body[size_t(i)])];
    if (p.motion == int32_t(Motion::Kinematic)) continue;
    e.kinetic += 0.5 * p.mass * Dot(v[size_t(i)], v[size_t(i)]);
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
      const BondCsr csr{off_.data(), nbr_.data(), slot_bond_.data(), slot_len_.data(), slot_broken_.data()};
      if (bi == bj && IntactBond(i, j, csr)) continue;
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
