// shardmesh sim: the CUDA backend of the simulator, behind a plain C++ interface.
//
// Shared by CudaSim.cu and Simulator.cpp, so it includes only PeridynamicsImpl.h (plain structs
// and the kernel bodies) and the standard library: no absl, spdlog, CGAL or gRPC. Errors come
// back as a code (kOk, kResourceExhausted, kInternal) with a message (error()); Simulator turns
// them into a Status.
//
// Device-resident state: positions, velocities and forces (double), per-particle body ids and
// rest offsets, the body table, the bond CSR (offsets, neighbour, bond id, rest length), the
// broken flags, the contact grid (cell keys, hash buckets of the particles sorted by bucket with
// CUB's stable radix sort, bucket starts), the contact candidate lists (ContactLists: slots,
// counts, build positions), the rigid-body states and the kinematic poses of the steps to come.
// Each step runs the kernels of the CPU loop (Simulator.cpp) over the same bodies
// (PeridynamicsImpl.h): kick and drift / rigid drift / kinematic placement, the rebuild test
// (MovedPastHalfSkin, into one device word), the grid and the lists (both skipped on the device
// unless that word is set), the forces (one warp per particle, a lane per kLanes share), the
// commit of the bonds broken in the step, the rigid sums (one block per rigid body) and the
// closing kick. Nothing goes to the host during a step; Download fetches positions and the
// bonds broken since the last Download, and grows the lists' capacity when a build overflowed
// it (the overflowed candidates are enumerated again meanwhile: the same force, slower).
#pragma once

#include "core/common/CudaError.h"
#include "sim/PeridynamicsImpl.h"

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace shardmesh::sim::cuda {

using ::shardmesh::cuda::Code;  // core/common/CudaError.h: the codes both CUDA sessions report
using ::shardmesh::cuda::kInternal;
using ::shardmesh::cuda::kOk;
using ::shardmesh::cuda::kResourceExhausted;

/// Host views of what the device holds (N particles, B bonds, A = 2B slots, NB bodies).
struct SimArrays {
  int32_t N = 0, NB = 0, num_colliders = 0;
  int64_t B = 0;
  const Vec3d* x = nullptr;            ///< N, m
  const Vec3d* v = nullptr;            ///< N, m/s
  const double* mass = nullptr;        ///< N, kg
  const int32_t* body = nullptr;       ///< N
  const Vec3d* rest_offset = nullptr;  ///< N: X_i - rest centroid of its body
  const BodyParams* bodies = nullptr;  ///< NB
  const RigidState* rigid = nullptr;   ///< NB (used for Motion::Rigid bodies only)
  const int32_t* first = nullptr;      ///< NB: first particle of each body
  const int32_t* count = nullptr;      ///< NB: particles of each body
  const int32_t* kin_slot = nullptr;   ///< NB: index among the kinematic bodies, or -1
  int32_t num_kinematic = 0;
  const int32_t* off = nullptr;        ///< N + 1 bond CSR offsets
  const int32_t* nbr = nullptr;        ///< A
  const int32_t* bond = nullptr;       ///< A
  const double* rest_len = nullptr;    ///< A, m
  const double* slot_s0 = nullptr;     ///< A: each slot's critical stretch (BondCsr::s0), or null
  const int32_t* bond_slot = nullptr;  ///< 2B: each bond's two slots (the lower end's first)
  const ColliderParams* colliders = nullptr;
  ContactParams cp{};
  Vec3d gravity{0, 0, 0};
  double damping = 0, dt = 0;
  int64_t dynamic_bonds = 0;  ///< bonds of dynamic bodies (the ones a step evaluates)
  double inv_cell = 0;     ///< 1 / contact cell side, 1/m
  uint32_t grid_mask = 0;  ///< hash table size - 1 (a power of two >= 2N)
  int32_t list_cap = 0;    ///< contact candidate slots per particle to start with (ContactLists)
  bool list_cap_fixed = false;  ///< false: grown at Download once a build needed more
};

/// A bond that broke, as Download returns it: the step it broke in (counted from the
/// session's creation, Forces() calls included) and its id.
struct BreakEvent {
  int64_t step;
  int32_t bond;
};

/// Device time of the profiled steps (CUDA events; SetProfiling), ms summed over `steps`.
struct StepTimes {
  int64_t steps = 0;
  double begin_grid_ms = 0;  ///< kick/drift, placement, the rebuild test, the grid and lists
  double force_ms = 0;       ///< the force kernel (KForces)
  double step_ms = 0;        ///< the whole step
};

class Session {
 public:
  /// Uploads everything. Returns null with *code / *err set on failure (no device, memory).
  static Session* Create(const SimArrays& a, int* code, std::string* err);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  /// Replaces positions and velocities (N each, host).
  int SetState(const Vec3d* x, const Vec3d* v);
  /// Poses of the kinematic bodies for the next `steps` steps ([steps][num_kinematic], host);
  /// step k of them is used by the k-th Step (or Place) after this call.
  int SetKinematicPoses(const KinematicPose* poses, int32_t steps);
  /// Places the kinematic bodies at the next pose without stepping (creation).
  int Place();
  /// Evaluates the forces at the current state and commits the bonds found broken.
  int Forces();
  /// One velocity-Verlet step of dt (async on the session's stream).
  int Step();
  /// Waits for the stream and fetches: positions (N, host; null to skip), the bonds broken
  /// since the last Download in (step, id) order, the bond updates done since the last
  /// Download, and the lowest particle whose position or velocity is not finite (-1: none).
  /// Bond updates are not counted on the device (one counter hit by every particle would
  /// serialise): a step evaluates every intact bond of the dynamic bodies except those that
  /// break in it (both ends see the same stretch), so a step's count is dynamic_bonds minus
  /// the bonds broken up to and including it, which the break list gives exactly.
  int Download(Vec3d* x, std::vector<BreakEvent>* breaks, int64_t* bond_updates, int32_t* first_bad);
  /// Fetches velocities (N, host).
  int DownloadVelocities(Vec3d* v);
  /// Contact candidate list builds so far, as of the last Download.
  int64_t ListBuilds() const;
  /// Contact candidate slots per particle now.
  int32_t ListCapacity() const;

  /// Device memory held (bytes).
  size_t DeviceBytes() const;
  /// Whether the grid's sort is skipped in the steps that rebuild no list (a conditional CUDA
  /// graph node; false where it could not be built or SHARDMESH_SIM_SORT_GRAPH=0).
  bool SortSkipsUnchangedGrid() const;
  /// Profiling on: every Step waits for the device and adds its times to Times() (reset here).
  void SetProfiling(bool on);
  StepTimes Times() const;
  const std::string& error() const;

 private:
  struct Impl;
  explicit Session(Impl* d) : d_(d) {}
  Impl* d_;
};

}  // namespace shardmesh::sim::cuda
