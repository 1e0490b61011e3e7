// shardmesh sim: the CUDA backend of the simulator (CudaSim.h). The kernels are launchers
// only: every piece of physics is a body of PeridynamicsImpl.h, the one the CPU loops call.
#include "sim/CudaSim.h"

#include <cub/device/device_radix_sort.cuh>
#include <cuda_runtime.h>

#include <algorithm>
#include <climits>
#include <cstdlib>
#include <string>
#include <vector>

namespace shardmesh::sim::cuda {
namespace {

constexpr int kBlock = 256;
inline unsigned Blocks(int64_t n) { return unsigned(std::max<int64_t>(1, (n + kBlock - 1) / kBlock)); }

/// Device pointers of the per-particle and per-body state.
struct Dev {
  int32_t N = 0;
  Vec3d *x = nullptr, *v = nullptr, *f = nullptr;
  const double* mass = nullptr;
  const int32_t* body = nullptr;
  const Vec3d* rest_offset = nullptr;
  const BodyParams* bodies = nullptr;
  RigidState* rigid = nullptr;
  const int32_t* kin_slot = nullptr;
  const KinematicPose* poses = nullptr;
  int32_t num_kinematic = 0;
  double dt = 0;
};

// First half of a step (mode 0): dynamic particles kick and drift, rigid ones take their
// body's drifted pose (KRigidDrift ran before), kinematic ones their pose `pose_step`.
// Mode 1: kinematic placement only (creation).
__global__ void KBegin(Dev d, int32_t pose_step, int mode) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i >= d.N) return;
  const int32_t b = d.body[i];
  const int32_t motion = d.bodies[b].motion;
  if (motion == 2) {
    const KinematicPose& p = d.poses[int64_t(pose_step) * d.num_kinematic + d.kin_slot[b]];
    PlaceKinematicParticle(p, d.rest_offset[i], d.dt, &d.x[i], &d.v[i]);
  } else if (mode == 1) {
    return;
  } else if (motion == 0) {
    KickDrift(&d.x[i], &d.v[i], d.f[i], d.mass[i], d.dt);
  } else {
    const RigidState& r = d.rigid[b];
    const Vec3d x = RigidPosition(r, d.rest_offset[i]);
    d.x[i] = x;
    d.v[i] = RigidVelocity(r, RigidOmega(r), x);
  }
}

__global__ void KRigidDrift(RigidState* rigid, const int32_t* ids, int32_t n, double dt) {
  const int32_t k = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (k < n) RigidKickDrift(&rigid[ids[k]], dt);
}
__global__ void KRigidKick(RigidState* rigid, const int32_t* ids, int32_t n, double half) {
  const int32_t k = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (k < n) RigidKick(&rigid[ids[k]], half);
}

// Closing half kick: dynamic particles; rigid particles take their body's velocity.
__global__ void KEnd(Dev d) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i >= d.N) return;
  const int32_t b = d.body[i];
  const int32_t motion = d.bodies[b].motion;
  if (motion == 0) {
    Kick(&d.v[i], d.f[i], d.mass[i], d.dt);
  } else if (motion == 1) {
    const RigidState& r = d.rigid[b];
    d.v[i] = RigidVelocity(r, RigidOmega(r), d.x[i]);
  }
}

// The contact grid and lists are rebuilt only in the steps whose rebuild word (KMoved) is set;
// in the others these kernels return at once, so the grid stays the one of the last build (the
// sort between them runs every step, re-sorting unchanged keys into the same order), which the
// force's enumeration of overflowed candidates needs (ContactLists).
// KGridKeys' thread 0 also empties the list of overflowed particles that KBuildLists refills.
__global__ void KGridKeys(const Vec3d* x, int32_t N, double inv_cell, uint32_t mask, int64_t* key, uint32_t* hash,
                          int32_t* ids, const int32_t* rebuild, int32_t* overflow_count) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i >= N || !*rebuild) return;
  if (i == 0) *overflow_count = 0;
  GridCell(x[i], inv_cell, mask, &key[i], &hash[i]);
  ids[i] = i;
}
// start[h] = first sorted position whose bucket is >= h, for h in [0, T].
__global__ void KBucketStarts(const uint32_t* sorted, int32_t N, uint32_t T, int32_t* start, const int32_t* rebuild) {
  const int32_t k = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (k > N || !*rebuild) return;
  const uint32_t lo = k == 0 ? 0u : sorted[k - 1] + 1u;
  const uint32_t hi = k == N ? T : sorted[k];
  for (uint32_t h = lo; h <= hi; ++h) start[h] = k;
}

// The condition of the sort graph's IF node (Impl::MakeSortGraph): the grid is sorted only in
// the steps whose rebuild word is set.
__global__ void KSortIfRebuild(cudaGraphConditionalHandle h, const int32_t* rebuild) {
  cudaGraphSetConditional(h, *rebuild ? 1u : 0u);
}

// Sets *rebuild when some particle has moved more than half its skin since the last list build
// (MovedPastHalfSkin): a vote per warp, one atomic per warp that saw one. Whole warps (kBlock is
// a multiple of 32 and no thread leaves early), so the full-mask vote is valid.
__global__ void KMoved(const Vec3d* x, const Vec3d* x_build, const int32_t* body, const BodyParams* bodies,
                       double skin, int32_t N, int32_t* rebuild) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  const bool moved = i < N && MovedPastHalfSkin(x[i], x_build[i], bodies[body[i]].spacing, skin);
  if (__any_sync(0xffffffffu, moved) && threadIdx.x % 32 == 0) atomicOr(rebuild, 1);
}
__global__ void KRequestRebuild(int32_t* rebuild) { *rebuild = 1; }

// A thread per particle: its candidate list (BuildContactList, the CPU's body) at positions xs
// from the grid built there. A build (rebuild non-null; a no-op unless *rebuild is set): xs = x,
// copied to x_build. A refill after the capacity grew (rebuild null): xs = x_build, the same
// lists again, x_build null. A particle with more candidates than cap goes to
// overflow_ids[atomicAdd(overflow_count, 1)] (emptied before: KGridKeys, or the refill's caller;
// at most N), in no fixed order: each of those particles' force is computed alone
// (KForcesOverflow). The largest count of each warp goes into *max_count (when non-null) by
// one atomic. Writes list[i cap .. i cap + cap) only (the body stores n < cap).
__global__ void KBuildLists(const Vec3d* xs, int32_t N, const int32_t* body, const BodyParams* bodies, GridView g,
                            ContactParams cp, int32_t cap, int32_t* list, int32_t* count, Vec3d* x_build,
                            const int32_t* rebuild, int32_t* overflow_ids, int32_t* overflow_count,
                            int32_t* max_count) {
  if (rebuild && !*rebuild) return;  // the same word for every thread: whole warps leave
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  int32_t n = 0;
  if (i < N) {
    n = BuildContactList(i, xs, body, bodies, g, cp, cap, list);
    count[i] = n;
    if (x_build) x_build[i] = xs[i];
    if (n > cap) overflow_ids[atomicAdd(overflow_count, 1)] = i;
  }
  if (!max_count) return;
  for (int s = 16; s >= 1; s /= 2) n = max(n, __shfl_down_sync(0xffffffffu, n, s));
  if (threadIdx.x % 32 == 0 && n > 0) atomicMax(max_count, n);
}

// Particle i's force by one warp, this thread being lane `lane`: ForceLane(i, lane), the warp
// combines the partials in LaneTreeSum's order (lane l adds lane l + s for s = 16, ..., 1),
// lane 0 finishes the force. Bonds found broken are listed as (step << 32 | bond) for the
// commit and the host. Every lane of the warp must call it for the same i.
template <bool kWithOverflow>
__device__ __forceinline__ void WarpForce(const ForceArgs& a, int32_t i, int32_t lane, Vec3d* f, int64_t* list,
                                          int32_t* list_count, int64_t step) {
  int32_t nb = 0, ni = 0;
  Vec3d p = ForceLane<kWithOverflow>(i, lane, a, &nb, &ni);
  if (nb > 0)
    ForEachNewBreakOfLane(i, lane, a.csr, a.broken_new, [&](int32_t b) {
      const int32_t k = atomicAdd(list_count, 1);
      list[k] = (step << 32) | int64_t(b);
    });
  for (int s = kLanes / 2; s >= 1; s /= 2) {
    p.x = p.x + __shfl_down_sync(0xffffffffu, p.x, s);
    p.y = p.y + __shfl_down_sync(0xffffffffu, p.y, s);
    p.z = p.z + __shfl_down_sync(0xffffffffu, p.z, s);
  }
  if (lane == 0) f[i] = FinishForce(i, p, a);
}

// One warp per particle (WarpForce), for every particle whose candidate list holds all its
// candidates; the others (count > cap, listed by KBuildLists) are KForcesOverflow's. So this
// kernel leaves out the re-enumeration past the capacity (ForceLane<false>), which would raise
// its registers.
// kMinBlocks: 1 lets ptxas use the registers it wants (3 blocks of 256 per SM); 4 caps them at
// 64 (some spills) for more warps in flight, and is the default: the faster of the two at
// every size measured (docs/benchmarks/sim.md). SHARDMESH_SIM_FORCE_MIN_BLOCKS=1 in the
// environment picks the first (a benchmark knob; register allocation does not change the
// arithmetic, so both give the same bits).
template <int kMinBlocks>
__global__ void __launch_bounds__(kBlock, kMinBlocks) KForces(ForceArgs a, int32_t N, Vec3d* f, int64_t* list, int32_t* list_count,
                                                  int64_t step) {
  static_assert(kLanes == 32, "one warp per particle");
  const int32_t i = int32_t((blockIdx.x * int64_t(blockDim.x) + threadIdx.x) / kLanes);
  const int32_t lane = int32_t(threadIdx.x % kLanes);
  if (i >= N) return;                          // whole warps leave together
  if (a.lists.count[i] > a.lists.cap) return;  // KForcesOverflow's (the whole warp)
  WarpForce<false>(a, i, lane, f, list, list_count, step);
}

// The particles whose candidates overflowed the lists' capacity at the last build
// (ids[0 .. *num), KBuildLists): a warp per particle, grid-stride over the warps; ForceLane
// with the candidates past the capacity enumerated again. Launched every step with a fixed
// grid (the host does not know *num); with none it only reads *num.
constexpr int kOverflowBlocks = 64;
__global__ void __launch_bounds__(kBlock) KForcesOverflow(ForceArgs a, const int32_t* ids, const int32_t* num, Vec3d* f,
                                                          int64_t* list, int32_t* list_count, int64_t step) {
  const int32_t n = *num;
  const int32_t lane = int32_t(threadIdx.x % kLanes);
  const int64_t warps = int64_t(gridDim.x) * blockDim.x / kLanes;
  for (int64_t w = (blockIdx.x * int64_t(blockDim.x) + threadIdx.x) / kLanes; w < n; w += warps)
    WarpForce<true>(a, ids[w], lane, f, list, list_count, step);
}

// Commits the bonds listed since the last commit: both slots of each marked broken, and their
// new marks cleared.
__global__ void KCommit(const int64_t* list, const int32_t* list_count, const int32_t* committed,
                        const int32_t* bond_slot, uint8_t* slot_broken, uint8_t* broken_new) {
  const int32_t end = *list_count;
  for (int32_t k = *committed + int32_t(blockIdx.x * blockDim.x + threadIdx.x); k < end;
       k += int32_t(gridDim.x * blockDim.x)) {
    const int32_t b = int32_t(list[k] & 0xffffffffll);
    slot_broken[bond_slot[2 * int64_t(b)]] = 1;
    slot_broken[bond_slot[2 * int64_t(b) + 1]] = 1;
    broken_new[b] = 0;
  }
}
// End of a force evaluation: the breaks listed so far are committed; a list build that ran is
// counted and the rebuild word cleared.
__global__ void KStepDone(const int32_t* list_count, int32_t* committed, int32_t* rebuild, int32_t* builds) {
  *committed = *list_count;
  if (*rebuild) {
    ++*builds;
    *rebuild = 0;
  }
}

// Net force and torque of each rigid body: one block per body, a thread per chunk, the chunks
// combined in ChunkTreeSum's order.
__global__ void __launch_bounds__(kRigidChunks) KRigidSums(const Vec3d* x, const Vec3d* f, RigidState* rigid,
                                                           const int32_t* ids, const int32_t* first,
                                                           const int32_t* count) {
  __shared__ Vec3d F[kRigidChunks], T[kRigidChunks];
  const int32_t b = ids[blockIdx.x];
  const int32_t c = int32_t(threadIdx.x);
  RigidChunkSum(c, first[b], count[b], x, f, rigid[b].com, &F[c], &T[c]);
  __syncthreads();
  for (int32_t s = kRigidChunks / 2; s >= 1; s /= 2) {
    if (c < s) {
      F[c] = F[c] + F[c + s];
      T[c] = T[c] + T[c + s];
    }
    __syncthreads();
  }
  if (c == 0) {
    rigid[b].F = F[0];
    rigid[b].tau = T[0];
  }
}

__device__ bool FiniteVec(Vec3d a) { return isfinite(a.x) && isfinite(a.y) && isfinite(a.z); }
__global__ void KFinite(const Vec3d* x, const Vec3d* v, int32_t N, int32_t* bad) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i < N && !(FiniteVec(x[i]) && FiniteVec(v[i]))) atomicMin(bad, i);
}

}  // namespace

struct Session::Impl : ::shardmesh::cuda::ErrorState {
  Impl() { prefix = "cuda sim: "; }
  SimArrays a;
  size_t bytes = 0;
  cudaStream_t stream = nullptr;
  Dev d;
  ForceArgs fa{};
  uint32_t T = 0;
  int hash_bits = 1;
  int32_t pose_cursor = 0, pose_cap = 0;
  int64_t step = 0;  // force evaluations so far
  int32_t downloaded = 0;
  int64_t steps_seen = 0, broken_seen = 0;
  std::vector<int32_t> rigid_ids;
  std::vector<void*> allocs;

  // device arrays
  Vec3d *x = nullptr, *v = nullptr, *f = nullptr, *rest_offset = nullptr;
  double *mass = nullptr, *rest_len = nullptr, *slot_s0 = nullptr;
  int32_t *body = nullptr, *off = nullptr, *nbr = nullptr, *bond = nullptr, *bond_slot = nullptr, *kin_slot = nullptr,
          *first = nullptr, *count = nullptr, *d_rigid_ids = nullptr;
  BodyParams* bodies = nullptr;
  RigidState* rigid = nullptr;
  ColliderParams* colliders = nullptr;
  KinematicPose* poses = nullptr;
  uint8_t *slot_broken = nullptr, *broken_new = nullptr;
  int64_t *list = nullptr, *grid_key = nullptr;
  // [0] break list count, [1] committed, [2] first non-finite, [3] rebuild word (KMoved),
  // [4] list builds, [5] most candidates of a particle in the builds since the last Download,
  // [6] particles with more candidates than the capacity at the last build (overflow_ids)
  int32_t* counters = nullptr;
  static constexpr int kCounters = 7;
  // contact candidate lists (ContactLists)
  int32_t *list_j = nullptr, *list_count = nullptr, *overflow_ids = nullptr;
  Vec3d* x_build = nullptr;
  int32_t list_cap = 0;
  int64_t list_builds = 0;
  uint32_t *hash = nullptr, *hash_sorted = nullptr;
  int32_t *ids = nullptr, *items = nullptr, *start = nullptr;
  void* cub_tmp = nullptr;
  size_t cub_bytes = 0;
  // The CUB sort of the grid keys inside a CUDA graph's conditional (IF) node whose condition
  // is the rebuild word, so that the steps that rebuild nothing skip it (MakeSortGraph); null
  // where that could not be built (the sort then runs every step, on unchanged keys).
  cudaGraphExec_t sort_exec = nullptr;
  // profiling (SetProfiling): events around the grid, the force kernel and the whole step
  bool profile = false;
  int force_min_blocks = 4;
  cudaEvent_t ev[4] = {};
  StepTimes times;

  template <class T>
  bool Alloc(T*& p, size_t n, const char* what) {
    const size_t b = std::max<size_t>(n, 1) * sizeof(T);
    void* q = nullptr;
    const cudaError_t c = cudaMalloc(&q, b);
    if (c != cudaSuccess) return Fail(c, what);
    allocs.push_back(q);
    bytes += b;
    p = static_cast<T*>(q);
    return true;
  }
  template <class T>
  bool Upload(T*& p, const T* h, size_t n, const char* what) {
    if (!Alloc(p, n, what)) return false;
    if (n && h) {
      const cudaError_t c = cudaMemcpy(p, h, n * sizeof(T), cudaMemcpyHostToDevice);
      if (c != cudaSuccess) return Fail(c, what);
    }
    return true;
  }

  GridView Grid() const { return GridView{a.inv_cell, a.grid_mask, start, items, grid_key}; }
  cudaError_t SortKeys() {
    size_t tb = cub_bytes;
    return cub::DeviceRadixSort::SortPairs(cub_tmp, tb, hash, hash_sorted, ids, items, a.N, 0, hash_bits, stream);
  }
  // Builds sort_exec: a kernel that reads the rebuild word into the condition, then an IF node
  // whose body is the sort, captured from CUB (cudaStreamBeginCaptureToGraph). Any failure
  // leaves sort_exec null and clears the error: the sort then runs unconditionally, which gives
  // the same grid (the keys only change in the steps that rebuild).
  bool MakeSortGraph() {
    cudaGraph_t g = nullptr;
    if (cudaGraphCreate(&g, 0) != cudaSuccess) return cudaGetLastError(), false;
    cudaGraphConditionalHandle h{};
    bool ok = cudaGraphConditionalHandleCreate(&h, g, 0, cudaGraphCondAssignDefault) == cudaSuccess;
    cudaGraphNode_t kn = nullptr, cn = nullptr;
    if (ok) {
      const int32_t* rebuild = counters + 3;
      void* args[] = {&h, &rebuild};
      cudaKernelNodeParams kp{};
      kp.func = reinterpret_cast<void*>(KSortIfRebuild);
      kp.gridDim = dim3(1);
      kp.blockDim = dim3(1);
      kp.kernelParams = args;
      ok = cudaGraphAddKernelNode(&kn, g, nullptr, 0, &kp) == cudaSuccess;
    }
    cudaGraphNodeParams np{};
    if (ok) {
      np.type = cudaGraphNodeTypeConditional;
      np.conditional.handle = h;
      np.conditional.type = cudaGraphCondTypeIf;
      np.conditional.size = 1;
      ok = cudaGraphAddNode(&cn, g, &kn, nullptr, 1, &np) == cudaSuccess;
    }
    if (ok) {
      cudaGraph_t body = np.conditional.phGraph_out[0];
      ok = cudaStreamBeginCaptureToGraph(stream, body, nullptr, nullptr, 0, cudaStreamCaptureModeThreadLocal) ==
           cudaSuccess;
      if (ok) {
        const cudaError_t sorted = SortKeys();  // captured into the IF node's body
        const cudaError_t ended = cudaStreamEndCapture(stream, &body);
        ok = sorted == cudaSuccess && ended == cudaSuccess;
      }
    }
    if (ok) ok = cudaGraphInstantiate(&sort_exec, g, 0) == cudaSuccess;
    cudaGraphDestroy(g);
    // One launch to prove it runs (the rebuild word is set: it sorts the zeroed keys).
    if (ok) ok = cudaGraphLaunch(sort_exec, stream) == cudaSuccess && cudaStreamSynchronize(stream) == cudaSuccess;
    if (!ok) {
      if (sort_exec) cudaGraphExecDestroy(sort_exec);
      sort_exec = nullptr;
      cudaGetLastError();
    }
    return ok;
  }
  // The rebuild test, then the grid and the lists where it asked for them (device-side: the
  // host never waits for the word).
  void UpdateLists() {
    const int32_t N = a.N;
    int32_t* rebuild = counters + 3;
    KMoved<<<Blocks(N), kBlock, 0, stream>>>(x, x_build, body, bodies, a.cp.skin, N, rebuild);
    KGridKeys<<<Blocks(N), kBlock, 0, stream>>>(x, N, a.inv_cell, a.grid_mask, grid_key, hash, ids, rebuild,
                                                counters + 6);
    if (sort_exec) cudaGraphLaunch(sort_exec, stream);
    else SortKeys();
    KBucketStarts<<<Blocks(int64_t(N) + 1), kBlock, 0, stream>>>(hash_sorted, N, T, start, rebuild);
    KBuildLists<<<Blocks(N), kBlock, 0, stream>>>(x, N, body, bodies, Grid(), a.cp, list_cap, list_j, list_count,
                                                  x_build, rebuild, overflow_ids, counters + 6, counters + 5);
  }
  // After a Download found a build that needed more than list_cap slots (the stream is idle):
  // a larger list array, refilled from the build's grid and positions (the same lists). If the
  // allocation fails the capacity stays (the force enumerates the overflow again: same result).
  void GrowLists(int32_t cap) {
    int32_t* grown = nullptr;
    const size_t n = size_t(a.N) * size_t(cap);
    if (cudaMalloc(&grown, n * sizeof(int32_t)) != cudaSuccess) {
      cudaGetLastError();  // not sticky: clear it
      return;
    }
    cudaFree(list_j);
    bytes -= size_t(a.N) * size_t(list_cap) * sizeof(int32_t);
    std::replace(allocs.begin(), allocs.end(), static_cast<void*>(list_j), static_cast<void*>(grown));
    bytes += n * sizeof(int32_t);
    list_j = grown;
    list_cap = cap;
    fa.lists = ContactLists{list_cap, list_count, list_j, x_build};
    cudaMemsetAsync(counters + 6, 0, sizeof(int32_t), stream);
    KBuildLists<<<Blocks(a.N), kBlock, 0, stream>>>(x_build, a.N, body, bodies, Grid(), a.cp, list_cap, list_j,
                                                    list_count, nullptr, nullptr, overflow_ids, counters + 6, nullptr);
  }
  void ForcesNow() {
    UpdateLists();
    if (profile) cudaEventRecord(ev[1], stream);
    const int64_t threads = int64_t(a.N) * kLanes;
    if (force_min_blocks == 4)
      KForces<4><<<Blocks(threads), kBlock, 0, stream>>>(fa, a.N, f, list, counters, step);
    else
      KForces<1><<<Blocks(threads), kBlock, 0, stream>>>(fa, a.N, f, list, counters, step);
    KForcesOverflow<<<kOverflowBlocks, kBlock, 0, stream>>>(fa, overflow_ids, counters + 6, f, list, counters, step);
    if (profile) cudaEventRecord(ev[2], stream);
    KCommit<<<32, kBlock, 0, stream>>>(list, counters, counters + 1, bond_slot, slot_broken, broken_new);
    KStepDone<<<1, 1, 0, stream>>>(counters, counters + 1, counters + 3, counters + 4);
    ++step;
    const int32_t nr = int32_t(rigid_ids.size());
    if (nr) KRigidSums<<<nr, kRigidChunks, 0, stream>>>(x, f, rigid, d_rigid_ids, first, count);
  }
};

Session* Session::Create(const SimArrays& a, int* code, std::string* err) {
  auto* d = new Impl();
  d->a = a;
  const size_t N = size_t(a.N), A = size_t(2 * a.B), NB = size_t(a.NB), B = size_t(a.B);
  cudaError_t c = cudaStreamCreateWithFlags(&d->stream, cudaStreamNonBlocking);
  if (c != cudaSuccess) d->Fail(c, "stream");
  for (int32_t b = 0; b < a.NB; ++b)
    if (a.bodies[b].motion == 1) d->rigid_ids.push_back(b);
  d->T = a.grid_mask + 1u;
  while ((1u << d->hash_bits) < d->T) ++d->hash_bits;
  d->pose_cap = 1;
  d->list_cap = std::max(1, a.list_cap);
  if (const char* e = std::getenv("SHARDMESH_SIM_FORCE_MIN_BLOCKS")) d->force_min_blocks = std::atoi(e) == 1 ? 1 : 4;
  bool ok = d->code == kOk && d->Upload(d->x, a.x, N, "positions") && d->Upload(d->v, a.v, N, "velocities") &&
            d->Alloc(d->f, N, "forces") && d->Upload(d->rest_offset, a.rest_offset, N, "rest offsets") &&
            d->Upload(d->mass, a.mass, N, "masses") && d->Upload(d->body, a.body, N, "body ids") &&
            d->Upload(d->bodies, a.bodies, NB, "bodies") && d->Upload(d->rigid, a.rigid, NB, "rigid bodies") &&
            d->Upload(d->first, a.first, NB, "body ranges") && d->Upload(d->count, a.count, NB, "body ranges") &&
            d->Upload(d->kin_slot, a.kin_slot, NB, "kinematic slots") &&
            d->Upload(d->d_rigid_ids, d->rigid_ids.data(), d->rigid_ids.size(), "rigid ids") &&
            d->Upload(d->off, a.off, N + 1, "bond offsets") && d->Upload(d->nbr, a.nbr, A, "bond neighbours") &&
            d->Upload(d->bond, a.bond, A, "bond ids") && d->Upload(d->rest_len, a.rest_len, A, "rest lengths") &&
            d->Upload(d->bond_slot, a.bond_slot, A, "bond slots") &&
            (!a.slot_s0 || d->Upload(d->slot_s0, a.slot_s0, A, "critical stretches (per slot)")) &&
            d->Upload(d->colliders, a.colliders, size_t(a.num_colliders), "colliders") &&
            d->Alloc(d->poses, size_t(std::max(1, a.num_kinematic)), "kinematic poses") &&
            d->Alloc(d->slot_broken, A, "broken flags (per slot)") && d->Alloc(d->broken_new, B, "new broken flags") &&
            d->Alloc(d->list, B, "broken bond list") && d->Alloc(d->counters, Impl::kCounters, "counters") &&
            d->Alloc(d->grid_key, N, "grid keys") &&
            d->Alloc(d->hash, N, "grid buckets") && d->Alloc(d->hash_sorted, N, "grid buckets (sorted)") &&
            d->Alloc(d->ids, N, "grid ids") && d->Alloc(d->items, N, "grid items") &&
            d->Alloc(d->start, size_t(d->T) + 1, "grid starts") &&
            d->Alloc(d->list_j, N * size_t(d->list_cap), "contact candidate lists") &&
            d->Alloc(d->list_count, N, "contact candidate counts") &&
            d->Alloc(d->overflow_ids, N, "contact list overflow ids") &&
            d->Upload(d->x_build, a.x, N, "contact list build positions");
  if (ok) {
    cub::DeviceRadixSort::SortPairs(nullptr, d->cub_bytes, d->hash, d->hash_sorted, d->ids, d->items, a.N, 0,
                                    d->hash_bits, d->stream);
    ok = d->Alloc(reinterpret_cast<uint8_t*&>(d->cub_tmp), d->cub_bytes, "radix sort scratch");
  }
  if (ok) {
    cudaMemsetAsync(d->slot_broken, 0, A ? A : 1, d->stream);
    cudaMemsetAsync(d->broken_new, 0, B ? B : 1, d->stream);
    cudaMemsetAsync(d->counters, 0, Impl::kCounters * sizeof(int32_t), d->stream);
    KRequestRebuild<<<1, 1, 0, d->stream>>>(d->counters + 3);  // the first evaluation builds the lists
    cudaMemsetAsync(d->hash, 0, N * sizeof(uint32_t), d->stream);
    for (auto& e : d->ev)
      if (ok && (c = cudaEventCreate(&e)) != cudaSuccess) ok = d->Fail(c, "events");
    // The uploads ran on the legacy stream, the memsets on ours: wait for both.
    if (ok && (c = cudaDeviceSynchronize()) != cudaSuccess) ok = d->Fail(c, "initialise");
    ok = ok && d->Check("initialise");
    const char* sg = std::getenv("SHARDMESH_SIM_SORT_GRAPH");
    if (ok && !(sg && std::atoi(sg) == 0)) d->MakeSortGraph();
  }
  if (!ok) {
    *code = d->code;
    *err = d->err;
    Session tmp(d);  // frees what was allocated
    return nullptr;
  }
  d->d = Dev{a.N,         d->x,      d->v,        d->f,      d->mass,         d->body, d->rest_offset,
             d->bodies,   d->rigid,  d->kin_slot, d->poses,  a.num_kinematic, a.dt};
  d->fa = ForceArgs{d->x,      d->v,          d->body,
                    d->bodies, BondCsr{d->off, d->nbr, d->bond, d->rest_len, d->slot_broken, d->slot_s0},
                    d->broken_new,
                    d->Grid(), ContactLists{d->list_cap, d->list_count, d->list_j, d->x_build},
                    a.cp,  d->colliders, a.num_colliders, a.gravity, a.damping, a.dt};
  *code = kOk;
  return new Session(d);
}

Session::~Session() {
  if (!d_) return;
  cudaStreamSynchronize(d_->stream);
  if (d_->sort_exec) cudaGraphExecDestroy(d_->sort_exec);
  for (void* p : d_->allocs) cudaFree(p);
  for (auto& e : d_->ev)
    if (e) cudaEventDestroy(e);
  if (d_->stream) cudaStreamDestroy(d_->stream);
  delete d_;
}

int Session::SetState(const Vec3d* x, const Vec3d* v) {
  Impl& d = *d_;
  if (d.code != kOk) return d.code;
  cudaError_t c = cudaMemcpyAsync(d.x, x, size_t(d.a.N) * sizeof(Vec3d), cudaMemcpyHostToDevice, d.stream);
  if (c == cudaSuccess) c = cudaMemcpyAsync(d.v, v, size_t(d.a.N) * sizeof(Vec3d), cudaMemcpyHostToDevice, d.stream);
  if (c == cudaSuccess) KRequestRebuild<<<1, 1, 0, d.stream>>>(d.counters + 3);  // the particles jumped
  if (c == cudaSuccess) c = cudaStreamSynchronize(d.stream);
  if (c != cudaSuccess) d.Fail(c, "upload state");
  return d.code;
}

int Session::SetKinematicPoses(const KinematicPose* poses, int32_t steps) {
  Impl& d = *d_;
  if (d.code != kOk) return d.code;
  d.pose_cursor = 0;
  const int32_t nk = d.a.num_kinematic;
  if (nk == 0 || steps <= 0) return d.code;
  if (steps > d.pose_cap) {
    // The stream may still read the old poses: wait before replacing them.
    cudaError_t c = cudaStreamSynchronize(d.stream);
    if (c != cudaSuccess) return d.Fail(c, "poses"), d.code;
    cudaFree(d.poses);
    d.bytes -= size_t(d.pose_cap) * nk * sizeof(KinematicPose);
    std::replace(d.allocs.begin(), d.allocs.end(), static_cast<void*>(d.poses), static_cast<void*>(nullptr));
    d.poses = nullptr;
    if (!d.Alloc(d.poses, size_t(steps) * nk, "kinematic poses")) return d.code;
    d.pose_cap = steps;
    d.d.poses = d.poses;
  }
  // Pageable source: the copy is done when the call returns, in stream order.
  const cudaError_t c =
      cudaMemcpyAsync(d.poses, poses, size_t(steps) * nk * sizeof(KinematicPose), cudaMemcpyHostToDevice, d.stream);
  if (c == cudaSuccess) {
    const cudaError_t s = cudaStreamSynchronize(d.stream);
    if (s != cudaSuccess) d.Fail(s, "upload poses");
  } else {
    d.Fail(c, "upload poses");
  }
  return d.code;
}

int Session::Place() {
  Impl& d = *d_;
  if (d.code != kOk) return d.code;
  if (d.a.num_kinematic) KBegin<<<Blocks(d.a.N), kBlock, 0, d.stream>>>(d.d, d.pose_cursor++, 1);
  d.Check("place");
  return d.code;
}

int Session::Forces() {
  Impl& d = *d_;
  if (d.code != kOk) return d.code;
  d.ForcesNow();
  d.Check("forces");
  return d.code;
}

int Session::Step() {
  Impl& d = *d_;
  if (d.code != kOk) return d.code;
  const int32_t nr = int32_t(d.rigid_ids.size());
  if (d.profile) cudaEventRecord(d.ev[0], d.stream);
  if (nr) KRigidDrift<<<Blocks(nr), kBlock, 0, d.stream>>>(d.rigid, d.d_rigid_ids, nr, d.a.dt);
  const int32_t pose = d.a.num_kinematic ? d.pose_cursor++ : 0;
  KBegin<<<Blocks(d.a.N), kBlock, 0, d.stream>>>(d.d, pose, 0);
  d.ForcesNow();
  if (nr) KRigidKick<<<Blocks(nr), kBlock, 0, d.stream>>>(d.rigid, d.d_rigid_ids, nr, 0.5 * d.a.dt);
  KEnd<<<Blocks(d.a.N), kBlock, 0, d.stream>>>(d.d);
  if (d.profile) {
    cudaEventRecord(d.ev[3], d.stream);
    const cudaError_t c = cudaEventSynchronize(d.ev[3]);
    if (c != cudaSuccess) return d.Fail(c, "profile"), d.code;
    float ms[3] = {0, 0, 0};
    cudaEventElapsedTime(&ms[0], d.ev[0], d.ev[1]);
    cudaEventElapsedTime(&ms[1], d.ev[1], d.ev[2]);
    cudaEventElapsedTime(&ms[2], d.ev[0], d.ev[3]);
    d.times.steps += 1;
    d.times.begin_grid_ms += ms[0];
    d.times.force_ms += ms[1];
    d.times.step_ms += ms[2];
  }
  d.Check("step");
  return d.code;
}

int Session::Download(Vec3d* x, std::vector<BreakEvent>* breaks, int64_t* bond_updates, int32_t* first_bad) {
  Impl& d = *d_;
  if (d.code != kOk) return d.code;
  cudaMemsetAsync(d.counters + 2, 0x7f, sizeof(int32_t), d.stream);
  KFinite<<<Blocks(d.a.N), kBlock, 0, d.stream>>>(d.x, d.v, d.a.N, d.counters + 2);
  int32_t h[Impl::kCounters] = {};
  cudaError_t c = cudaMemcpyAsync(h, d.counters, sizeof h, cudaMemcpyDeviceToHost, d.stream);
  if (c == cudaSuccess && x)
    c = cudaMemcpyAsync(x, d.x, size_t(d.a.N) * sizeof(Vec3d), cudaMemcpyDeviceToHost, d.stream);
  if (c == cudaSuccess) c = cudaStreamSynchronize(d.stream);
  if (c != cudaSuccess) return d.Fail(c, "download"), d.code;
  const int32_t n = h[0] - d.downloaded;
  std::vector<int64_t> raw(size_t(std::max(0, n)));
  if (n > 0) {
    c = cudaMemcpy(raw.data(), d.list + d.downloaded, size_t(n) * sizeof(int64_t), cudaMemcpyDeviceToHost);
    if (c != cudaSuccess) return d.Fail(c, "download breaks"), d.code;
  }
  d.downloaded = h[0];
  d.list_builds = h[4];
  if (h[5] > 0) {
    c = cudaMemsetAsync(d.counters + 5, 0, sizeof(int32_t), d.stream);
    if (c != cudaSuccess) return d.Fail(c, "download"), d.code;
    if (h[5] > d.list_cap && !d.a.list_cap_fixed) d.GrowLists(GrownListCapacity(h[5]));
    if (!d.Check("grow contact lists")) return d.code;
  }
  std::sort(raw.begin(), raw.end());
  breaks->clear();
  for (int64_t e : raw) breaks->push_back(BreakEvent{e >> 32, int32_t(e & 0xffffffffll)});
  // Bond updates of the steps since the last Download (see the header).
  int64_t updates = 0, broken = d.broken_seen;
  size_t e = 0;
  for (int64_t s = d.steps_seen; s < d.step; ++s) {
    while (e < breaks->size() && (*breaks)[e].step == s) ++broken, ++e;
    updates += d.a.dynamic_bonds - broken;
  }
  d.broken_seen = broken;
  d.steps_seen = d.step;
  *bond_updates = updates;
  *first_bad = h[2] < d.a.N ? h[2] : -1;
  return d.code;
}

int Session::DownloadVelocities(Vec3d* v) {
  Impl& d = *d_;
  if (d.code != kOk) return d.code;
  cudaError_t c = cudaMemcpyAsync(v, d.v, size_t(d.a.N) * sizeof(Vec3d), cudaMemcpyDeviceToHost, d.stream);
  if (c == cudaSuccess) c = cudaStreamSynchronize(d.stream);
  if (c != cudaSuccess) d.Fail(c, "download velocities");
  return d.code;
}

size_t Session::DeviceBytes() const { return d_->bytes; }
bool Session::SortSkipsUnchangedGrid() const { return d_->sort_exec != nullptr; }
int64_t Session::ListBuilds() const { return d_->list_builds; }
int32_t Session::ListCapacity() const { return d_->list_cap; }
void Session::SetProfiling(bool on) {
  d_->profile = on;
  d_->times = StepTimes{};
}
StepTimes Session::Times() const { return d_->times; }
const std::string& Session::error() const { return d_->err; }

}  // namespace shardmesh::sim::cuda
