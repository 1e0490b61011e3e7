// shardmesh sim: the peridynamic brittle-fracture simulator (CPU with OpenMP, or CUDA).
//
//   SHARDMESH_ASSIGN_OR_RETURN(auto sim, Simulator::Create(model, params));
//   while (sim->frame() < frames) {
//     SHARDMESH_RETURN_IF_ERROR(sim->StepFrame());
//     sim->PositionsFloat(&xyz);                        // N x 3 float32
//     const auto& broken = sim->broken_edges_last_frame();  // ids into Model::bonds
//   }
//
// Integration is velocity Verlet (kick, drift, forces, kick) with `substeps` steps of
// dt = 1 / (fps * substeps) per frame. The stable step comes from the PMB bound of Silling &
// Askari (2005), dt_i < sqrt(2 m_i / K_i) with K_i = sum over i's bonds of c V_i V_j / |xi|,
// plus the contact springs i may feel, times a safety factor; Create warns (notes()) when the
// requested step is larger and picks substeps itself when params.substeps == 0. Kernel
// bodies live in PeridynamicsImpl.h; both backends run them (the CPU loops here, the CUDA
// kernels in CudaSim.cu), in the same order, so they give the same bits (docs/simulator.md).
// Deterministic: same model and params, same bits, whatever the thread count.
//
// Backend (SimParams::backend, chosen by ChooseDevice as the extractor's is): auto takes CUDA
// when the build has it and a GPU is present, else the CPU; the reason is the first note. On
// CUDA the state lives on the device; a frame downloads the positions and the bonds broken in
// it, velocities come down only when asked for (velocities(), Momentum(), ComputeEnergy()).
#pragma once

#include "core/common/Status.h"
#include "core/extract/Backend.h"
#include "sim/Model.h"
#include "sim/PeridynamicsImpl.h"

#include <memory>
#include <string>
#include <vector>

namespace shardmesh::sim {

struct Collider {
  enum class Kind : uint8_t { Plane = 0, Box = 1 };
  Kind kind = Kind::Plane;
  Vec3d point{0, 0, 0};   ///< plane: a point on it; box: centre
  Vec3d normal{0, 1, 0};  ///< plane: outward normal (normalised by Create)
  Vec3d size{1, 1, 1};    ///< box: full extents (axis-aligned)
  double friction = 0.5;
};

struct SimParams {
  double fps = 60;             ///< frames per second of simulated time
  int32_t substeps = 0;        ///< steps per frame; 0 = the smallest stable count
  double safety = 0.5;         ///< fraction of the stable step used when substeps == 0
  Vec3d gravity{0, -9.81, 0};  ///< m/s^2
  double damping = 0;          ///< viscous damping of dynamic particles, 1/s (f -= d m v)
  double contact_radius = 0.9;     ///< see ContactParams
  double contact_stiffness = 15;   ///< see ContactParams
  double contact_damping = 0.2;    ///< collider damping ratio
  /// Skin of the contact candidate lists, spacings (ContactParams::skin, ContactLists): a
  /// particle lists the others within (contact_radius + contact_skin) (h_i + h_j) / 2, and the
  /// lists are rebuilt only once some particle has moved more than contact_skin h / 2. 0.5:
  /// measured against 0.3 and 0.8 on the CPU (docs/simulator.md, "Contact candidate lists").
  double contact_skin = 0.5;
  /// Candidates stored per particle; 0 = grown as needed. Where a particle has more, the rest
  /// are enumerated again from the grid (same force, slower): tests pin it to check that.
  int32_t contact_list_capacity = 0;
  std::vector<Collider> colliders;
  BackendChoice backend = BackendChoice::Auto;  ///< auto | cpu | cuda
};

/// Energies of the current state, joules.
struct Energy {
  double kinetic = 0, gravity = 0, bonds = 0, contact = 0;
  double total() const { return kinetic + gravity + bonds + contact; }
};

namespace cuda {
class Session;
}

/// Device time per step of the CUDA backend, from CUDA events (Simulator::ProfileDevice).
struct DeviceStepTimes {
  int64_t steps = 0;         ///< steps profiled
  double begin_grid_ms = 0;  ///< per step: kick/drift, placement, contact grid (sort on the device)
  double force_ms = 0;       ///< per step: the force kernel
  double step_ms = 0;        ///< per step: all of it
};

class Simulator {
 public:
  ~Simulator();
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;
  static StatusOr<std::unique_ptr<Simulator>> Create(Model model, SimParams params);

  /// Advances one frame. Internal error (naming the particle) if the state stops being finite.
  Status StepFrame();
  /// Advances a single step of dt (tests). On CUDA it downloads the state after the step; a
  /// device error is returned by the next StepFrame.
  void Step();
  /// Replaces positions and velocities (N each; restarts and tests), then re-evaluates the
  /// forces, which breaks every bond stretched past s0 there (reported with the next frame).
  Status SetState(const std::vector<Vec3d>& x, const std::vector<Vec3d>& v);

  int64_t frame() const { return frame_; }
  double time() const { return time_; }
  double dt() const { return dt_; }
  double stable_dt() const { return stable_dt_; }
  int32_t substeps() const { return substeps_; }
  const std::vector<std::string>& notes() const { return notes_; }

  const Model& model() const { return model_; }
  const SimParams& params() const { return params_; }
  const std::vector<Vec3d>& positions() const { return x_; }
  const std::vector<Vec3d>& velocities() const;
  /// Positions as N x 3 float32 (what a frame carries).
  void PositionsFloat(std::vector<float>* out) const;

  /// Per bond: 1 once broken.
  const std::vector<uint8_t>& broken() const { return broken_; }
  /// Per bond: the frame in whose simulation it broke (1-based: frame k covers (k-1, k]], or
  /// -1 while intact.
  const std::vector<int32_t>& break_frame() const { return break_frame_; }
  /// The mesh-edge bonds that broke during the last StepFrame, ascending ids.
  const std::vector<int32_t>& broken_edges_last_frame() const { return broken_edges_last_; }
  /// Every bond (mesh edge or not) that broke during the last StepFrame, ascending ids.
  const std::vector<int32_t>& broken_bonds_last_frame() const { return broken_last_; }
  int64_t num_broken() const { return num_broken_; }
  int64_t num_broken_edges() const { return num_broken_edges_; }
  /// Bond updates done so far (an intact bond evaluated once per step, both ends).
  int64_t bond_updates() const { return bond_updates_; }
  /// Contact candidate list builds so far (creation and SetState included; on CUDA as of the
  /// last frame downloaded). The same count on both backends.
  int64_t contact_list_builds() const { return list_builds_; }
  /// CPU backend: particle i's contact candidates of the last list build, in list order (the
  /// ones past the capacity included). Empty on CUDA (the lists stay on the device).
  std::vector<int32_t> ContactCandidates(int32_t i) const;
  /// Slots per particle of the contact candidate lists now (on CUDA, on the device).
  int32_t contact_list_capacity() const;
  /// Where it runs, and why (the backend choice's reason).
  Device device() const { return device_; }
  const std::string& backend_reason() const { return backend_reason_; }
  /// Device memory held by the CUDA backend, bytes (0 on the CPU).
  size_t device_bytes() const;
  /// CUDA only: with profiling on, every step waits for the device and is timed (slower);
  /// device_step_times() gives the means since it was turned on. No-op on the CPU.
  void ProfileDevice(bool on);
  DeviceStepTimes device_step_times() const;

  /// Connected components of the intact bonds: label per particle (0..count-1, numbered by
  /// their smallest particle), and the count.
  int32_t Fragments(std::vector<int32_t>* label = nullptr) const;
  Energy ComputeEnergy() const;
  Vec3d Momentum() const;

 private:
  Simulator() = default;
  Status StartDevice();
  void StepOnce();
  void CpuStep();
  void ComputeForces();
  void BuildGrid();
  /// CPU: rebuilds the grid and the contact candidate lists when stale (a particle moved past
  /// half the skin, or lists_stale_).
  void UpdateContactLists();
  void BuildContactLists();
  ForceArgs CpuForceArgs();
  void BuildSkin();  ///< slot_s0_ from the materials' skins (Material::skin_factor)
  void PlaceKinematic(double t);
  KinematicPose PoseAt(size_t body, double t) const;
  /// CUDA: fetches positions and the bonds broken since the last sync into the host state.
  Status SyncFromDevice();
  void RecordBreak(int32_t b);

  Model model_;
  SimParams params_;
  std::vector<BodyParams> bp_;
  std::vector<ColliderParams> colliders_;
  ContactParams cp_{};
  // Bond CSR.
  std::vector<int32_t> off_, nbr_, slot_bond_;
  std::vector<double> slot_len_;
  std::vector<uint8_t> slot_broken_;  ///< per slot: 1 once its bond broke (BondCsr::broken)
  std::vector<double> slot_s0_;       ///< per slot: its bond's critical stretch (BondCsr::s0); empty: no skin
  std::vector<int32_t> bond_slot_;    ///< per bond: its two slots (2 b: the lower end's, 2 b + 1)
  // State.
  std::vector<Vec3d> x_, f_;
  mutable std::vector<Vec3d> v_;  // on CUDA, fetched when asked for (v_stale_)
  std::vector<double> mass_;
  std::vector<uint8_t> broken_, broken_new_;
  std::vector<int32_t> break_frame_, broken_edges_last_, broken_last_;
  // Grid.
  double cell_ = 0;
  std::vector<int32_t> grid_start_, grid_items_;
  std::vector<int64_t> grid_key_;
  std::vector<uint32_t> grid_hash_;
  std::vector<int32_t> grid_cursor_;
  // Contact candidate lists (ContactLists).
  int32_t list_cap_ = 0;
  bool list_cap_fixed_ = false, lists_stale_ = true;
  std::vector<int32_t> list_count_, list_j_;
  std::vector<Vec3d> x_build_;
  int64_t list_builds_ = 0;
  // Rigid bodies (indexed by body; unused entries for other motions).
  std::vector<RigidState> rigid_;
  std::vector<Vec3d> rest_offset_;  // X_i - body centroid (rigid and kinematic bodies)
  std::vector<Vec3d> centroid_;     // rest centroid per body

  int64_t frame_ = 0;
  double time_ = 0, dt_ = 0, stable_dt_ = 0;
  int32_t substeps_ = 1;
  int64_t num_broken_ = 0, num_broken_edges_ = 0, bond_updates_ = 0;
  std::vector<std::string> notes_;
  // Backend.
  Device device_ = Device::Cpu;
  std::string backend_reason_;
  cuda::Session* gpu_ = nullptr;  // owned; CUDA builds only
  mutable bool v_stale_ = false;
  mutable Status device_status_;
};

/// The kinematic path's pose at time t: offset and rotation (XYZ Euler, degrees).
void PathPose(const std::vector<Keyframe>& path, double t, Vec3d* offset, Vec3d* rotation_deg);
/// R = Rz * Ry * Rx from XYZ Euler angles in degrees.
Mat3d EulerXYZ(Vec3d degrees);

}  // namespace shardmesh::sim
