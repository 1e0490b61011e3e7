// shardmesh: the CUDA topology and transform steps of one session (CudaSession.h).
// Kernel bodies are the CPU's: EmitImpl.h (emission, key owner and rest point), TableImpl.h
// (face topologies, packed case table), TransformImpl.h (rotations, vertex transform).
//
// Two streams per session: `topo` runs the topology step and the topology download, `xfer`
// the positions upload, the rotations, the vertex positions and the frame download. A frame
// (ExtractorCUDA) puts the upload and the rotations on `xfer` first, then runs the topology
// step on `topo` meanwhile; the vertex transform waits for the topology (an event), and the
// topology download overlaps it and the frame download.
#include "core/extract/CudaSession.h"

#include "core/extract/BreakInferenceCUDA.h"

#include "core/cases/TableImpl.h"
#include "core/extract/EmitImpl.h"
#include "core/extract/TransformImpl.h"

#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_scan.cuh>
#include <cub/block/block_reduce.cuh>
#include <cub/block/block_scan.cuh>
#include <cub/device/device_reduce.cuh>
#include <thrust/iterator/counting_iterator.h>
#include <thrust/iterator/transform_iterator.h>
#include <cuda.h>  // the driver's types for the virtual-memory entry points (no link to libcuda)
#include <cudaTypedefs.h>
#include <cuda_runtime.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace shardmesh::cuda {
namespace {

constexpr int kBlock = 256;
inline unsigned Grid(int64_t n) { return unsigned(std::max<int64_t>(1, (n + kBlock - 1) / kBlock)); }

// ---- kernels -------------------------------------------------------------------------------

// A frame's broken bonds: each bond's flag, and the flag bit of its two list entries in the
// fit's FlaggedLists copy (slots: the entries of bond b are slots[2b], slots[2b + 1]).
__global__ void KBreakBonds(uint8_t* flags, const int32_t* slots, int32_t* flagged, const int32_t* idx, int64_t n) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  const int32_t b = idx[i];
  flags[b] = 1;
  for (int e = 0; e < 2; ++e)
    if (const int32_t k = slots[2 * b + e]; k >= 0) flagged[k] |= int32_t(FlaggedLists::kBroken);
}
__global__ void KIota(int32_t* out, int64_t n) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) out[i] = int32_t(i);
}
// ---- topology: each emitter's run of triangles in a pool ---------------------------------------
//
// Emitter e's triangles are the run pool[em_start[e], em_start[e] + em_cnt[e]), in the order
// EmitTriangle writes them. A step allocates the changed emitters' new runs at the pool's top
// (`top`; the old runs become garbage), so it never moves an unchanged triangle. Compact()
// gathers every run in emitter order, which is the documented order (boundary faces in ascending
// face id, then tets in ascending tet id), into the other pool: before a download of the
// triangles, before a full recompute of the rest normals, and when the top runs out of room.
//
// Device counters (int64, `ctr`): the changed emitters of the step, the pool's top, the
// new keys of the step, the live triangles. One small read of them is the step's only host
// round trip (two for a large step, which learns its exact sizes first).
constexpr int kMaxRun = kMaxInteriorTris;  // the longest run (kMaxFaceTris <= it)
static_assert(kMaxInteriorTris <= 32 && kMaxFaceTris <= kMaxInteriorTris && kMaxInteriorTris < 256, "a run fits a warp");
enum Counter { kNch = 0, kTop = 1, kFresh = 2, kLive = 3, kNumCounters = 4 };
using u64 = unsigned long long;
constexpr unsigned kFull = 0xffffffffu;

__device__ inline unsigned LaneMaskLt() {
  unsigned m;
  asm("mov.u32 %0, %%lanemask_lt;" : "=r"(m));
  return m;
}
__device__ inline int Lane() { return int(threadIdx.x & 31); }
// Appends v (where `take`) to list[] at a warp-aggregated place: one atomic per warp. Every
// lane of the warp must call it.
template <class T>
__device__ inline void WarpAppend(bool take, T v, T* list, u64* counter) {
  const unsigned mask = __ballot_sync(kFull, take);
  if (!mask) return;
  const int leader = __ffs(mask) - 1;
  u64 base = 0;
  if (Lane() == leader) base = atomicAdd(counter, u64(__popc(mask)));
  base = __shfl_sync(kFull, base, leader);
  if (take) list[base + __popc(mask & LaneMaskLt())] = v;
}

__global__ void KBeginStep(u64* ctr, int64_t nch) {
  ctr[kNch] = u64(nch);
  ctr[kFresh] = 0;
}
__global__ void KSetCounter(u64* ctr, int which, int64_t v) { ctr[which] = u64(v); }

// The new edges are marked broken and each emitter on them (CSR edge -> emitters) joins the
// changed list once: the first lane to flag it appends it (so the list is in no particular order).
__global__ void KMarkEdges(const int32_t* edges, int64_t n, const int32_t* off, const int32_t* em, uint8_t* edge_broken,
                           uint32_t* flag, int32_t* changed, u64* ctr) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  const bool act = i < n;
  const int32_t e = act ? edges[i] : 0;
  const int32_t b = act ? off[e] : 0, len = act ? off[e + 1] - b : 0;
  if (act) edge_broken[e] = 1;
  const int trips = int(__reduce_max_sync(kFull, unsigned(len)));
  for (int j = 0; j < trips; ++j) {
    int32_t x = 0;
    bool won = false;
    if (j < len) {
      x = em[b + j];
      won = atomicExch(&flag[x], 1u) == 0u;
    }
    WarpAppend(won, x, changed, &ctr[kNch]);
  }
}

// Per changed emitter c (c < ctr[kNch]; the grid covers an upper bound): its new pattern (tets),
// its new count, its old run (kept in ch_old / ch_cnt for the normals) and its new run at the
// pool's top (one allocation a block: a full re-derive has every emitter changed, and an
// atomic a warp on the same counter would serialise); the live count moves by the change.
__global__ void KChanged(EmitMesh m, uint8_t* tet_pattern, uint32_t* em_flag, const int32_t* changed, int64_t ub,
                         uint32_t* em_start, uint8_t* em_cnt, uint32_t* ch_old, uint32_t* ch_new, uint32_t* ch_cnt,
                         u64* ctr) {
  const int64_t c = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  const bool act = c < ub && c < int64_t(ctr[kNch]);
  int k = 0, k0 = 0;
  int32_t e = 0;
  if (act) {
    e = changed[c];
    em_flag[e] = 0;  // ready for the next step
    if (e >= m.num_boundary_faces) {
      const int32_t t = e - m.num_boundary_faces;
      tet_pattern[t] = TetPatternOf(t, m.tet_edges, m.edge_broken);
    }
    k = EmitterCount(m, e);
    k0 = em_cnt[e];
    ch_old[c] = em_start[e];
  }
  using BS = cub::BlockScan<int, kBlock>;
  using BR = cub::BlockReduce<int, kBlock>;
  __shared__ typename BS::TempStorage scan_tmp;
  __shared__ typename BR::TempStorage red_tmp;
  __shared__ u64 block_base;
  int ex = 0, total = 0;
  BS(scan_tmp).ExclusiveSum(k, ex, total);
  const int d = BR(red_tmp).Sum(k - k0);  // valid in thread 0
  if (threadIdx.x == 0) {
    block_base = total ? atomicAdd(&ctr[kTop], u64(total)) : 0;
    if (d) atomicAdd(&ctr[kLive], u64(int64_t(d)));  // two's complement: adds d < 0 too
  }
  __syncthreads();
  const u64 base = block_base;
  if (act) {
    const uint32_t s = uint32_t(base + u64(ex));
    ch_new[c] = s;
    ch_cnt[c] = uint32_t(k) | uint32_t(k0) << 8;
    em_start[e] = s;
    em_cnt[e] = uint8_t(k);
  }
}

// A full re-derive (every emitter, in emitter order): each emitter's new pattern and count
// (ch_cnt as KChanged writes it; the old count is not needed, the normals are recomputed).
// The runs are then numbered by a scan of the counts in emitter order (KTotals), so they land
// in the documented order, packed from 0 in the other pool: no compaction afterwards.
__global__ void KCountAll(EmitMesh m, uint8_t* tet_pattern, int64_t nem, uint8_t* em_cnt, uint32_t* ch_cnt) {
  const int64_t e = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (e >= nem) return;
  if (e >= m.num_boundary_faces) {
    const int32_t t = int32_t(e - m.num_boundary_faces);
    tet_pattern[t] = TetPatternOf(t, m.tet_edges, m.edge_broken);
  }
  const int k = EmitterCount(m, int32_t(e));
  em_cnt[e] = uint8_t(k);
  ch_cnt[e] = uint32_t(k);
}
// The counters after a full re-derive's scan: every emitter changed, the top and the live
// count the total.
__global__ void KTotals(const uint8_t* em_cnt, const uint32_t* em_start, int64_t nem, u64* ctr) {
  const u64 total = nem > 0 ? u64(em_start[nem - 1]) + em_cnt[nem - 1] : 0;
  ctr[kNch] = u64(nem);
  ctr[kTop] = total;
  ctr[kLive] = total;
}
struct ByteToU32 {
  __host__ __device__ uint32_t operator()(uint8_t v) const { return uint32_t(v); }
};

// A group of g lanes per changed emitter (g a power of two <= 32); lane k of a group takes
// triangles k, k + g, ... of the emitter's run. Wide groups suit a few changed emitters; a
// full re-derive, where most emitters emit nothing, wants a thread per emitter (EmitGroupLog2).
inline unsigned GroupGrid(int64_t n, int g) {
  return unsigned(std::max<int64_t>(1, (n * g + kBlock - 1) / kBlock));
}
__device__ inline void GroupLane(int log2g, int64_t* c, int* k) {
  const int64_t t = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  *c = t >> log2g;
  *k = int(t & ((int64_t(1) << log2g) - 1));
}

// The integer in environment variable `name` (benchmarking switches), or `fallback` where unset.
int EnvInt(const char* name, int fallback) {
  const char* e = std::getenv(name);
  return e ? std::atoi(e) : fallback;
}
// Whether the fit and the vertex kernel read the positions in 16-byte rows (KPositionRows) or as
// uploaded. As uploaded is the default: with FlaggedLists the row pass costs more than its
// single loads save; the rows stay behind SHARDMESH_CUDA_FIT_ROWS=1, for benchmarking.
bool FitRows() {
  static const bool rows = EnvInt("SHARDMESH_CUDA_FIT_ROWS", 0) != 0;
  return rows;
}

// log2 of the group size: 1 lane (a thread per emitter) for a (near) full re-derive, 4 for an
// incremental step. SHARDMESH_CUDA_EMIT_GROUPS="FULL,INCR" (powers of two up to 32) overrides
// both, for benchmarking.
int EmitGroupLog2(bool incremental) {
  static const std::pair<int, int> groups = [] {
    std::pair<int, int> g{0, 2};
    if (const char* e = std::getenv("SHARDMESH_CUDA_EMIT_GROUPS")) {
      int f = 0, i = 0;
      if (std::sscanf(e, "%d,%d", &f, &i) == 2) {
        auto lg = [](int n, int dflt) {
          for (int l = 0; l <= 5; ++l)
            if (n == 1 << l) return l;
          return dflt;
        };
        g = {lg(f, g.first), lg(i, g.second)};
      }
    }
    return g;
  }();
  return incremental ? groups.second : groups.first;
}

// The new keys' ranks come from a bitmap over the key space and a count per chunk of
// 2^kRankChunkLog2 keys (32 of the bitmap's words), both kept by KEmit: a step scans the chunk
// counts (a 32nd of the bitmap's words) and each new key adds the bits before its own in its
// chunk.
constexpr int kRankChunkLog2 = 10;
// The changed emitters' triangles as keys (keys[3 (run start - top0 + k) ..]) and interior
// flags (straight into the pool); keys with no vertex yet are claimed once each (-1 -> -2,
// atomic), appended to `fresh` (in no particular order), marked in the bitmap `fresh_bits`
// over the key space and counted in their chunk's `fresh_cnt`. Every lane of a warp runs the
// same trips (warp appends).
__global__ void KEmit(EmitMesh m, const int32_t* changed, int64_t ub, const uint32_t* ch_new, const uint32_t* ch_cnt,
                      uint32_t top0, int64_t* keys, uint8_t* pool_int, int32_t* key_to_vid, int64_t* fresh,
                      uint32_t* fresh_bits, uint32_t* fresh_cnt, u64* ctr, int log2g) {
  int64_t c;
  int k0;
  GroupLane(log2g, &c, &k0);
  const bool act = c < ub && c < int64_t(ctr[kNch]);
  int cnt = 0;
  uint32_t s = 0;
  int32_t e = 0;
  if (act) {
    cnt = int(ch_cnt[c] & 0xffu);
    s = ch_new[c];
    e = changed[c];
  }
  const int g = 1 << log2g;
  const int trips = (int(__reduce_max_sync(kFull, unsigned(cnt))) + g - 1) >> log2g;
  for (int it = 0; it < trips; ++it) {
    const int k = k0 + (it << log2g);
    const bool on = k < cnt;
    int64_t kk[3] = {0, 0, 0};
    if (on) {
      uint8_t in = 0;
      EmitTriangle(m, e, k, kk, &in);
      const size_t at = size_t(s - top0) + size_t(k);
      for (int j = 0; j < 3; ++j) keys[3 * at + j] = kk[j];
      pool_int[size_t(s) + size_t(k)] = in;
    }
    for (int j = 0; j < 3; ++j) {
      const bool won = on && key_to_vid[kk[j]] == -1 && atomicCAS(&key_to_vid[kk[j]], -1, -2) == -1;
      if (won) {
        atomicOr(&fresh_bits[kk[j] >> 5], 1u << (kk[j] & 31));
        atomicAdd(&fresh_cnt[kk[j] >> kRankChunkLog2], 1u);
      }
      WarpAppend(won, kk[j], fresh, &ctr[kFresh]);
    }
  }
}

struct VertexArrays {
  int64_t* key;
  int32_t* owner;
  float *offset, *rest, *normal, *pos, *nrm;
  double* rest_d;
  int64_t* nacc;  ///< running rest-normal sums, fixed point: nx, ny, nz, doubled area, triangle count (5 a vertex)
};
struct AppendArgs {
  KeySpace ks;
  const double* X;
  const int32_t *tets, *edges, *faces;
  const float* cut_t;
  double bary[4];
  int32_t* key_to_vid;
  VertexArrays va;
};
// Vertex v for key k: its id in the key map, owner, rest offset and point, zero normal sums.
__device__ void AppendVertex(int64_t k, int64_t v, const AppendArgs& a) {
  const KeySpace& ks = a.ks;
  const double* X = a.X;
  const int32_t *tets = a.tets, *edges = a.edges, *faces = a.faces;
  const float* cut_t = a.cut_t;
  const double* bary = a.bary;
  int32_t* key_to_vid = a.key_to_vid;
  const VertexArrays& va = a.va;
  key_to_vid[k] = int32_t(v);
  va.key[v] = k;
  const int32_t o = KeyOwnerOf(ks, k, tets, edges, faces);
  va.owner[v] = o;
  const Vec3d p = KeyRestPointOf(ks, k, X, tets, edges, faces, cut_t, bary);
  const Vec3d d{p.x - X[3 * o], p.y - X[3 * o + 1], p.z - X[3 * o + 2]};
  for (int c = 0; c < 3; ++c) {
    va.offset[3 * v + c] = float(d[c]);
    va.rest[3 * v + c] = float(p[c]);
    va.rest_d[3 * v + c] = p[c];
  }
  for (int c = 0; c < 5; ++c) va.nacc[5 * v + c] = 0;
}
// Keys in a given order (a restored session's): ids v0 + i.
__global__ void KAppend(const int64_t* keys, int64_t n, int64_t v0, AppendArgs a) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) AppendVertex(keys[i], v0 + i, a);
}
// A step's new keys (in no particular order): ids v0 + the key's rank among them, so in
// ascending key order as the CPU numbers them. The rank is the exclusive prefix count of the
// chunk counts (rank) plus the bits before the key's in its chunk (the words of its chunk
// before its own: one 128-byte line).
__global__ void KAppendRanked(const int64_t* fresh, int64_t n, int64_t v0, const uint32_t* bits, const uint32_t* rank,
                              AppendArgs a) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  const int64_t k = fresh[i], w = k >> 5;
  int64_t r = rank[k >> kRankChunkLog2];
  for (int64_t j = (k >> kRankChunkLog2) << (kRankChunkLog2 - 5); j < w; ++j) r += __popc(bits[j]);
  r += __popc(bits[w] & ((1u << (k & 31)) - 1u));
  AppendVertex(k, v0 + r, a);
}
// Clears the new keys' words of the bitmap and their chunks' counts (after KAppendRanked has
// read them).
__global__ void KClearBits(const int64_t* fresh, int64_t n, uint32_t* bits, uint32_t* cnt) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  bits[fresh[i] >> 5] = 0u;
  cnt[fresh[i] >> kRankChunkLog2] = 0u;
}

// The fixed-point terms (RestNormalTerm, TopologyImpl.h) of triangle (a, b, c) over the rest
// points: n (3) and |n|.
__device__ inline void TriTerm(uint32_t a, uint32_t b, uint32_t c, const double* rest, int normal_exp, int64_t out[4]) {
  const Vec3d pa{rest[3 * size_t(a)], rest[3 * size_t(a) + 1], rest[3 * size_t(a) + 2]};
  const Vec3d pb{rest[3 * size_t(b)], rest[3 * size_t(b) + 1], rest[3 * size_t(b) + 2]};
  const Vec3d pc{rest[3 * size_t(c)], rest[3 * size_t(c) + 1], rest[3 * size_t(c) + 2]};
  RestNormalTerm(pa, pb, pc, normal_exp, out);
}
// Adds 64-bit integers (two's complement: negative ones too) to a vertex's sums; integer
// atomics add exactly, so the order in which threads arrive does not matter.
__device__ inline void AtomicAddSum(int64_t* at, int64_t v) {
  atomicAdd(reinterpret_cast<unsigned long long*>(at), static_cast<unsigned long long>(v));
}
// Adds triangle (a, b, c)'s terms and a count of 1 to its vertices' sums.
__device__ void AccumulateTri(uint32_t a, uint32_t b, uint32_t c, const double* rest, int normal_exp, int64_t* acc) {
  int64_t t[4];
  TriTerm(a, b, c, rest, normal_exp, t);
  const uint32_t vs[3] = {a, b, c};
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 4; ++k) AtomicAddSum(&acc[5 * size_t(vs[i]) + k], t[k]);
    AtomicAddSum(&acc[5 * size_t(vs[i]) + 4], 1);
  }
}
__device__ void FinishVertex(const int64_t* acc, uint32_t v, float* normal) {
  FinishRestNormal(&acc[5 * size_t(v)], acc[5 * size_t(v) + 3], acc[5 * size_t(v) + 4], &normal[3 * size_t(v)]);
}

// The changed emitters' new runs as vertex ids (a full re-derive's; an incremental step's are
// KWriteSums', which also updates the running normal sums).
__global__ void KWrite(int64_t nch, const uint32_t* ch_new, const uint32_t* ch_cnt, uint32_t top0, const int64_t* keys,
                       const int32_t* key_to_vid, uint32_t* pool_tri, int log2g) {
  int64_t c;
  int k0;
  GroupLane(log2g, &c, &k0);
  if (c >= nch) return;
  const uint32_t s = ch_new[c];
  const int cnt = int(ch_cnt[c] & 0xffu);
  for (int k = k0; k < cnt; k += 1 << log2g) {
    const size_t at = size_t(s - top0) + size_t(k), t = size_t(s) + size_t(k);
    for (int j = 0; j < 3; ++j) pool_tri[3 * t + j] = uint32_t(key_to_vid[keys[3 * at + j]]);
  }
}
// The five sums s of vertex v added over the lanes of the warp that hold the same v (`on`):
// the lowest such lane adds their total to acc (five atomics for the group instead of five a
// lane), unless the total is zero (an old triangle and its unchanged new copy cancel). Every
// lane of the warp calls it.
__device__ void AddToVertex(bool on, uint32_t v, int64_t s[5], int64_t* acc) {
  const unsigned act = __ballot_sync(kFull, on);
  if (!act) return;
  unsigned peers = 0;
  if (on) peers = __match_any_sync(act, v);
  const int lane = Lane();
  int rel = __popc(peers & LaneMaskLt());  // rank among the peers
  const bool lead = on && rel == 0;
  unsigned above = peers & ~((2u << lane) - 1u);  // lane 31: (2u << 31) - 1 = all ones
  if (lane == 31) above = 0;
  while (__any_sync(kFull, above != 0)) {  // a tree over the peers (lowest lane ends with the total)
    const int next = __ffs(above);
    for (int q = 0; q < 5; ++q) {
      const int64_t t = __shfl_sync(kFull, s[q], next > 0 ? next - 1 : lane);
      if (next) s[q] += t;
    }
    above &= __ballot_sync(kFull, !(rel & 1));
    rel >>= 1;
  }
  const bool add = lead && (s[0] != 0 || s[1] != 0 || s[2] != 0 || s[3] != 0 || s[4] != 0);
  if (add)
    for (int q = 0; q < 5; ++q) AtomicAddSum(&acc[5 * size_t(v) + q], s[q]);
}
// An incremental step's write with the running normal sums: a warp per changed emitter. Lane
// k writes new triangle k as vertex ids and takes the normals of new triangle k and old
// triangle k (into the warp's shared rows); then the run's vertex slots (3 a triangle, new then
// old) go 32 at a time through AddToVertex, so that a vertex shared by several of the
// emitter's triangles, old or new, takes one set of atomics.
constexpr int kWriteWarps = kBlock / 32;
__global__ void __launch_bounds__(kBlock) KWriteSums(int64_t nch, const uint32_t* ch_old, const uint32_t* ch_new,
                                                     const uint32_t* ch_cnt, uint32_t top0, const int64_t* keys,
                                                     const int32_t* key_to_vid, uint32_t* pool_tri, const double* rest,
                                                     int normal_exp, int64_t* acc) {
  __shared__ uint32_t sv[kWriteWarps][2 * kMaxRun][3];
  __shared__ int64_t sn[kWriteWarps][2 * kMaxRun][4];
  const int w = int(threadIdx.x >> 5), lane = Lane();
  const int64_t c = blockIdx.x * int64_t(kWriteWarps) + w;
  if (c >= nch) return;  // the whole warp
  const uint32_t cc = ch_cnt[c], s = ch_new[c], o = ch_old[c];
  const int cnt = int(cc & 0xffu), old = int(cc >> 8);
  if (lane < cnt) {
    const size_t at = size_t(s - top0) + size_t(lane), t = size_t(s) + size_t(lane);
    uint32_t v[3];
    for (int j = 0; j < 3; ++j) {
      v[j] = uint32_t(key_to_vid[keys[3 * at + j]]);
      pool_tri[3 * t + j] = v[j];
      sv[w][lane][j] = v[j];
    }
    TriTerm(v[0], v[1], v[2], rest, normal_exp, sn[w][lane]);
  }
  if (lane < old) {
    const size_t t = size_t(o) + size_t(lane);
    uint32_t v[3];
    for (int j = 0; j < 3; ++j) {
      v[j] = pool_tri[3 * t + j];
      sv[w][cnt + lane][j] = v[j];
    }
    TriTerm(v[0], v[1], v[2], rest, normal_exp, sn[w][cnt + lane]);
  }
  __syncwarp();
  const int slots = 3 * (cnt + old);
  for (int b = 0; b < slots; b += 32) {
    const int k = b + lane;
    const bool on = k < slots;
    const int tri = on ? k / 3 : 0;
    const int64_t sign = tri < cnt ? 1 : -1;
    int64_t sum[5] = {0, 0, 0, 0, 0};
    uint32_t v = 0;
    if (on) {
      v = sv[w][tri][k - 3 * tri];
      for (int q = 0; q < 4; ++q) sum[q] = sign * sn[w][tri][q];
      sum[4] = sign;
    }
    AddToVertex(on, v, sum, acc);
  }
}
// The normals of every vertex the changed emitters touched (old or new triangles).
__global__ void KNormalTouched(int64_t nch, const uint32_t* ch_old, const uint32_t* ch_new, const uint32_t* ch_cnt,
                               const uint32_t* pool_tri, const int64_t* acc, float* normal, int log2g) {
  int64_t c;
  int k0;
  GroupLane(log2g, &c, &k0);
  if (c >= nch) return;
  const uint32_t cc = ch_cnt[c], s = ch_new[c], o = ch_old[c];
  const int cnt = int(cc & 0xffu), old = int(cc >> 8);
  for (int k = k0; k < old; k += 1 << log2g)
    for (int j = 0; j < 3; ++j) FinishVertex(acc, pool_tri[3 * (size_t(o) + size_t(k)) + j], normal);
  for (int k = k0; k < cnt; k += 1 << log2g)
    for (int j = 0; j < 3; ++j) FinishVertex(acc, pool_tri[3 * (size_t(s) + size_t(k)) + j], normal);
}

// Compaction into the documented order: blocks of kCompactEm emitters (kCompactPer a thread).
// KBlockCounts sums each block's counts; after a scan of those, KGather scans its block's
// counts, moves its emitters' starts to their ordered places and copies the block's triangles
// (consecutive output triangles per thread: coalesced writes).
constexpr int kCompactPer = 4, kCompactEm = kBlock * kCompactPer;
__global__ void KBlockCounts(const uint8_t* em_cnt, int64_t nem, uint32_t* bsum) {
  using BR = cub::BlockReduce<uint32_t, kBlock>;
  __shared__ typename BR::TempStorage tmp;
  const int64_t e0 = int64_t(blockIdx.x) * kCompactEm + int64_t(threadIdx.x) * kCompactPer;
  uint32_t s = 0;
  for (int j = 0; j < kCompactPer; ++j)
    if (e0 + j < nem) s += em_cnt[e0 + j];
  s = BR(tmp).Sum(s);
  if (threadIdx.x == 0) bsum[blockIdx.x] = s;
}
__global__ void KGather(const uint8_t* em_cnt, uint32_t* em_start, int64_t nem, const uint32_t* boff,
                        const uint32_t* src_tri, const uint8_t* src_int, uint32_t* dst_tri, uint8_t* dst_int) {
  using BS = cub::BlockScan<uint32_t, kBlock>;
  __shared__ typename BS::TempStorage tmp;
  __shared__ uint32_t loff[kCompactEm + 1], sstart[kCompactEm];
  const int64_t b0 = int64_t(blockIdx.x) * kCompactEm;
  uint32_t cnt[kCompactPer], s = 0;
  for (int j = 0; j < kCompactPer; ++j) {
    const int64_t e = b0 + int64_t(threadIdx.x) * kCompactPer + j;
    cnt[j] = e < nem ? em_cnt[e] : 0u;
    s += cnt[j];
  }
  uint32_t ex = 0, total = 0;
  BS(tmp).ExclusiveSum(s, ex, total);
  const uint32_t base = boff[blockIdx.x];
  for (int j = 0; j < kCompactPer; ++j) {
    const int l = int(threadIdx.x) * kCompactPer + j;
    const int64_t e = b0 + l;
    loff[l] = ex;
    sstart[l] = 0;
    if (e < nem) {
      sstart[l] = em_start[e];
      em_start[e] = base + ex;
    }
    ex += cnt[j];
  }
  if (threadIdx.x == 0) loff[kCompactEm] = total;
  __syncthreads();
  for (uint32_t t = threadIdx.x; t < total; t += kBlock) {
    int lo = 0, hi = kCompactEm - 1;  // the last emitter whose run starts at or before t
    while (lo < hi) {
      const int mid = (lo + hi + 1) >> 1;
      if (loff[mid] <= t) lo = mid;
      else hi = mid - 1;
    }
    const size_t src = size_t(sstart[lo]) + (t - loff[lo]), dst = size_t(base) + t;
    for (int j = 0; j < 3; ++j) dst_tri[3 * dst + j] = src_tri[3 * src + j];
    dst_int[dst] = src_int[src];
  }
}

// Every rest normal from scratch (over a compact pool).
__global__ void KNormalAcc(const uint32_t* tri, int64_t nt, const double* rest, int normal_exp, int64_t* acc) {
  const int64_t t = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (t < nt) AccumulateTri(tri[3 * t], tri[3 * t + 1], tri[3 * t + 2], rest, normal_exp, acc);
}
__global__ void KNormalFinish(const int64_t* acc, int64_t nv, float* normal) {
  const int64_t v = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (v < nv) FinishVertex(acc, uint32_t(v), normal);
}
// The per-particle fit in two kernels, the result FitParticleRotation's bit for bit: KFitNewton
// takes the covariance and the first Newton steps (NewtonFirstSteps) of every particle and
// writes the rotations that converge there; the others (more steps, or Horn's closed form: a
// rank-deficient neighbourhood, a large turn) go to a list that KFitDeferred re-fits from the
// start (FitParticleRotation), so the rare long paths neither stall the main kernel's warps nor
// cost it registers. KFitDeferred's grid is fixed and strides over the list's length on the device.
// Pos reads the positions: Positions3 (x as uploaded, three loads) or PositionRows (x in
// 16-byte rows, KPositionRows: a neighbour's point in one vector load; FitRows()).
// Links reads the bond lists: FlaggedLists (the neighbour and its bond's flag in one word,
// KBreakBonds) or BondIdLists (neighbour, bond id and flag; SHARDMESH_CUDA_FIT_LINKS=0).
template <int kMinBlocks, class Links, class Pos>
__global__ void __launch_bounds__(kBlock, kMinBlocks) KFitNewton(int32_t N, const int32_t* __restrict__ off,
                                                     const Links bonds, const float* __restrict__ Xr,
                                                     const Pos x, Quatf* __restrict__ rot,
                                                     int32_t* __restrict__ deferred, unsigned long long* ndeferred) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  const int lane = int(threadIdx.x & 31);
  bool defer = false;
  if (i < N) {
    Mat3d M;
    double A[9];
    const bool any = ParticleCovarianceOver<Row4>(i, off[i], off[i + 1], bonds, Xr, x, M.m);
    if (any && NormalizedCovariance(M, A)) {
      Quatf r;
      if (NewtonFirstSteps(A, rot[i], &r)) rot[i] = r;
      else defer = true;
    }  // else no intact bond (or a zero covariance): the rotation stays
  }
  const unsigned mask = __ballot_sync(0xffffffffu, defer);
  if (!mask) return;
  const int leader = __ffs(mask) - 1;
  unsigned long long base = 0;
  if (lane == leader) base = atomicAdd(ndeferred, (unsigned long long)__popc(mask));
  base = __shfl_sync(0xffffffffu, base, leader);
  if (defer) deferred[base + __popc(mask & ((1u << lane) - 1u))] = i;
}
constexpr int kDeferredBlocks = 264;  // blocks of the deferred fits' kernel (2 per SM of an H100)
template <class Links, class Pos>
__global__ void KFitDeferred(const int32_t* off, const Links bonds, const float* Xr, const Pos x, Quatf* rot,
                             const int32_t* deferred, const unsigned long long* ndeferred) {
  const int64_t n = int64_t(*ndeferred);
  for (int64_t c = blockIdx.x * int64_t(blockDim.x) + threadIdx.x; c < n; c += int64_t(gridDim.x) * blockDim.x) {
    const int32_t i = deferred[c];
    rot[i] = FitParticleRotationOf(i, off, bonds, Xr, x, rot[i]);
  }
}
__global__ void KIdentity(int32_t N, Quatf* rot) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i < N) rot[i] = Quatf{1.f, 0.f, 0.f, 0.f};
}
// x (N x 3) into 16-byte rows (the 4th lane 0), for PositionRows.
__global__ void KPositionRows(int32_t N, const float* __restrict__ x, float* __restrict__ x4) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i >= N) return;
  const Row4 r = Positions3{x}.At(i);
  reinterpret_cast<float4*>(x4)[i] = make_float4(r.v[0], r.v[1], r.v[2], r.v[3]);
}
// Anchor: Positions3 (the anchors as 3 floats a particle) or PositionRows (the positions' rows:
// an owner's anchor in one vector load).
template <class Anchor>
__global__ void KTransform(int64_t V, const int32_t* __restrict__ owner, const float* __restrict__ offset,
                           const float* __restrict__ rest_normal, const Quatf* __restrict__ rot, const Anchor anchor,
                           float* __restrict__ pos, float* __restrict__ nrm) {
  const int64_t v = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (v < V) TransformVertexOf(int32_t(v), owner, offset, rest_normal, rot, anchor, pos, nrm);
}

// ---- per-component transforms ---------------------------------------------------------------

// Union-find over the intact bonds. A root is hooked under the smaller root, so every tree's
// root is its smallest particle id: the labels equal the CPU's (BondComponents).
__device__ int32_t FindRoot(const int32_t* parent, int32_t i) {
  const volatile int32_t* p = parent;
  while (p[i] != i) i = p[i];
  return i;
}
__global__ void KHook(int32_t N, const int32_t* off, const int32_t* nbr, const int32_t* bid, const uint8_t* br,
                      int32_t* parent) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i >= N) return;
  for (int32_t k = off[i]; k < off[i + 1]; ++k) {
    const int32_t j = nbr[k];
    if (j <= i || br[bid[k]]) continue;
    int32_t a = i, b = j;
    while (true) {
      a = FindRoot(parent, a);
      b = FindRoot(parent, b);
      if (a == b) break;
      if (a > b) {
        const int32_t t = a;
        a = b;
        b = t;
      }
      if (atomicCAS(&parent[b], b, a) == b) break;  // else b was hooked meanwhile: retry
    }
  }
}
__global__ void KLabel(int32_t N, const int32_t* parent, int32_t* label, int32_t* ids) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i >= N) return;
  label[i] = FindRoot(parent, i);
  ids[i] = i;
}
__global__ void KHeads(int32_t N, const int32_t* lab_sorted, int32_t* head) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i < N) head[i] = i == 0 || lab_sorted[i] != lab_sorted[i - 1] ? 1 : 0;
}
// Segment s = the s-th component in label order; particles sorted by (label, id).
__global__ void KSegments(int32_t N, const int32_t* lab_sorted, const int32_t* perm, int32_t* segid, int32_t* seg_of,
                          int32_t* seg_root) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i >= N) return;
  const int32_t s = segid[i] - 1;  // segid holds the inclusive scan of the heads
  segid[i] = s;
  seg_of[perm[i]] = s;
  if (i == 0 || lab_sorted[i] != lab_sorted[i - 1]) seg_root[s] = lab_sorted[i];
}
struct CompSum {
  double v[9];
};
struct CompAdd {
  __host__ __device__ CompSum operator()(const CompSum& a, const CompSum& b) const {
    CompSum r;
    for (int k = 0; k < 9; ++k) r.v[k] = a.v[k] + b.v[k];
    return r;
  }
};
// Pass 1 term of sorted position `pos`: X (3), x (3), 1.
struct CentroidTerm {
  const int32_t* perm;
  const double* X;
  const float* x;
  __host__ __device__ CompSum operator()(int32_t pos) const {
    const int32_t i = perm[pos];
    CompSum r;
    for (int k = 0; k < 3; ++k) {
      r.v[k] = X[3 * i + k];
      r.v[3 + k] = double(x[3 * i + k]);
    }
    r.v[6] = 1.0;
    r.v[7] = r.v[8] = 0.0;
    return r;
  }
};
// Pass 2 term: q p^T about the component's centroids (cent: X centroid, x centroid, count).
struct CovarianceTerm {
  const int32_t* perm;
  const int32_t* segid;
  const double* X;
  const float* x;
  const CompSum* cent;
  __host__ __device__ CompSum operator()(int32_t pos) const {
    const int32_t i = perm[pos];
    const CompSum& c = cent[segid[pos]];
    double q[3], p[3];
    for (int k = 0; k < 3; ++k) {
      q[k] = double(x[3 * i + k]) - c.v[3 + k];
      p[k] = X[3 * i + k] - c.v[k];
    }
    CompSum r;
    for (int k = 0; k < 9; ++k) r.v[k] = 0.0;
    AddCovariance(q, p, r.v);
    return r;
  }
};
__global__ void KCentroids(int32_t nseg, CompSum* sums) {
  const int32_t s = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (s >= nseg) return;
  for (int k = 0; k < 6; ++k) sums[s].v[k] /= sums[s].v[6];
}
__global__ void KCompRotation(int32_t nseg, const CompSum* cov, const CompSum* cent, const int32_t* seg_root,
                              const Quatf* rot, Quatf* crot) {
  const int32_t s = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (s < nseg) crot[s] = ComponentRotation(cov[s].v, int64_t(cent[s].v[6]), rot[seg_root[s]]);
}
__global__ void KCompApply(int32_t N, const int32_t* seg_of, const Quatf* crot, const CompSum* cent, const double* X,
                           Quatf* rot, float* anchor) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i >= N) return;
  const int32_t s = seg_of[i];
  rot[i] = crot[s];
  ComponentAnchor(crot[s], &X[3 * i], &cent[s].v[0], &cent[s].v[3], &anchor[3 * i]);
}

int BitsFor(int64_t n) {  // bits needed for keys in [0, n)
  int b = 1;
  while (b < 63 && (int64_t(1) << b) < n) ++b;
  return b;
}

}  // namespace

// ---- device memory that grows in place --------------------------------------------------------
//
// CUDA's virtual memory management: a buffer reserves an address range and maps physical memory
// at its end as it grows, so a growth copies nothing and keeps its address (the vertex table
// and the triangle pools grow a few times a session; with cudaMalloc, a copy and a cudaFree,
// which synchronises the device, each growth cost the step it fell in 0.25-0.45 ms at 8M tets).
// The driver's functions come through the runtime (cudaGetDriverEntryPointByVersion), so the
// program does not link libcuda and still starts where there is no driver. Where they are
// missing, or SHARDMESH_CUDA_VMM=0, buffers are cudaMalloc'd and copied on growth as before.
struct Vmm {
  bool ok = false;
  size_t gran = 0;
  CUmemAllocationProp prop{};
  CUmemAccessDesc access{};
  PFN_cuMemAddressReserve_v10020 reserve = nullptr;
  PFN_cuMemAddressFree_v10020 addr_free = nullptr;
  PFN_cuMemCreate_v10020 create = nullptr;
  PFN_cuMemRelease_v10020 release = nullptr;
  PFN_cuMemMap_v10020 map = nullptr;
  PFN_cuMemUnmap_v10020 unmap = nullptr;
  PFN_cuMemSetAccess_v10020 set_access = nullptr;
  bool Init() {
    if (EnvInt("SHARDMESH_CUDA_VMM", 1) == 0) return false;
    int dev = 0, vmm_supported = 0;
    if (cudaGetDevice(&dev) != cudaSuccess) return (cudaGetLastError(), false);
    auto get = [](const char* name, auto& fn) {
      void* f = nullptr;
      cudaDriverEntryPointQueryResult q{};
      if (cudaGetDriverEntryPointByVersion(name, &f, 12000, cudaEnableDefault, &q) != cudaSuccess ||
          q != cudaDriverEntryPointSuccess || !f)
        return (cudaGetLastError(), false);
      fn = reinterpret_cast<std::remove_reference_t<decltype(fn)>>(f);
      return true;
    };
    PFN_cuMemGetAllocationGranularity_v10020 granularity = nullptr;
    PFN_cuDeviceGetAttribute_v2000 attribute = nullptr;
    if (!get("cuDeviceGetAttribute", attribute) ||
        attribute(&vmm_supported, CU_DEVICE_ATTRIBUTE_VIRTUAL_MEMORY_MANAGEMENT_SUPPORTED, CUdevice(dev)) != CUDA_SUCCESS ||
        !vmm_supported)
      return false;
    if (!get("cuMemAddressReserve", reserve) || !get("cuMemAddressFree", addr_free) || !get("cuMemCreate", create) ||
        !get("cuMemRelease", release) || !get("cuMemMap", map) || !get("cuMemUnmap", unmap) ||
        !get("cuMemSetAccess", set_access) || !get("cuMemGetAllocationGranularity", granularity))
      return false;
    prop.type = CU_MEM_ALLOCATION_TYPE_PINNED;
    prop.location.type = CU_MEM_LOCATION_TYPE_DEVICE;
    prop.location.id = dev;
    access.location = prop.location;
    access.flags = CU_MEM_ACCESS_FLAGS_PROT_READWRITE;
    if (granularity(&gran, &prop, CU_MEM_ALLOC_GRANULARITY_MINIMUM) != CUDA_SUCCESS || gran == 0) return false;
    ok = true;
    return true;
  }
  size_t Round(size_t b) const { return (b + gran - 1) / gran * gran; }
};
// A buffer that grows (GrowBuffer below): a cudaMalloc'd one (reserved == 0) or an address
// range of `reserved` bytes whose first `bytes` are mapped, piece by piece (`maps`).
struct GrowBuf {
  void* p = nullptr;
  size_t bytes = 0, reserved = 0;
  std::vector<std::pair<CUmemGenericAllocationHandle, size_t>> maps;
};
// Buffers from 4 MiB on grow in place (smaller ones are cudaMalloc'd; the mapping granularity
// is 2 MiB); SHARDMESH_CUDA_VMM_MIN=bytes changes the threshold (0: every buffer, for tests).
size_t VmmMinBytes() {
  static const size_t b = [] {
    const char* e = std::getenv("SHARDMESH_CUDA_VMM_MIN");
    return e ? size_t(std::strtoull(e, nullptr, 10)) : size_t(4) << 20;
  }();
  return b;
}
// bytes a vertex in each of the vertex table's arrays (VertexArrays: key, owner, offset, rest,
// normal, pos, nrm, rest_d, nacc)
constexpr size_t kVertexElem[9] = {8, 4, 12, 12, 12, 12, 12, 24, 40};

// ---- session state ---------------------------------------------------------------------------

struct Session::Impl : ErrorState {
  MeshArrays m;
  KeySpace ks{};
  int64_t nem = 0;
  size_t max_bytes = 0, bytes = 0;
  cudaStream_t topo = nullptr, xfer = nullptr;
  // Timing events: 0/1 upload, 2/3 rotations, 4/5 positions, 6/7 frame download (xfer);
  // 8/9 topology, 10/11 topology download (topo). `recorded` has bit p for pair p (0..5).
  static constexpr int kEvents = 12;
  cudaEvent_t ev[kEvents] = {};
  cudaEvent_t topo_done = nullptr, staged = nullptr;  // sync points (no timing)
  unsigned recorded = 0;
  StepTimes times;
  uint64_t version = 0;
  int64_t V = 0, vcap = 0;
  // the triangle pool (see the kernels): live triangles, the top, whether the runs are in
  // the documented order and packed from 0 (then top == live)
  int64_t live = 0, top = 0;
  bool ordered = true;
  int cur = 0;  // the pool in use; the other is the compaction's target

  // mesh
  double* X = nullptr;
  float* Xr = nullptr;  // RestRows
  int32_t *tets = nullptr, *tet_edges = nullptr, *tet_faces = nullptr, *edges = nullptr, *faces = nullptr,
          *face_tets = nullptr, *bfaces = nullptr, *bond_off = nullptr, *bond_nbr = nullptr, *bond_id = nullptr,
          *edge_em_off = nullptr, *edge_em = nullptr, *iota = nullptr;
  int64_t max_edge_em = 0;  // the most emitters on one edge: n new edges change at most n x this
  float* cut_t = nullptr;
  PackedTable* table = nullptr;
  // state
  uint8_t *edge_broken = nullptr, *tet_pattern = nullptr, *bond_broken = nullptr, *em_cnt = nullptr;
  uint32_t *em_flag = nullptr, *em_start = nullptr;
  u64* ctr = nullptr;  // kNumCounters device counters
  uint32_t* fresh_bits = nullptr;  // a bit per key: the step's new keys (zero between steps)
  int64_t nwords = 0;              // words of fresh_bits
  uint32_t* fresh_cnt = nullptr;   // new keys a chunk of 2^kRankChunkLog2 keys (zero between steps)
  int64_t nchunks = 0;             // entries of fresh_cnt
  int32_t* key_to_vid = nullptr;
  Quatf* rot = nullptr;
  int32_t* bond_flagged = nullptr;  // the fit's FlaggedLists: bond_nbr with each bond's flag in bit 31
  int32_t* bond_slots = nullptr;    // B x 2: the two list entries of each bond (KBreakBonds)
  float* x4 = nullptr;  // x in 16-byte rows (KPositionRows), made by FitRotations where FitRows()
  int32_t* fit_deferred = nullptr;  // the per-particle fits KFitDeferred finishes (N entries)
  unsigned long long* fit_ndeferred = nullptr;
  float *x = nullptr, *anchor = nullptr;
  // per-component state (allocated by the first FitComponents)
  int32_t *c_parent = nullptr, *c_label = nullptr, *c_ids = nullptr, *c_lab_sorted = nullptr, *c_perm = nullptr,
          *c_segid = nullptr, *c_seg_of = nullptr, *c_seg_root = nullptr;
  Quatf* c_rot = nullptr;
  int32_t c_nseg = -1;  // -1: components not computed yet
  const float* anchor_now = nullptr;  // x (per particle, translation) or anchor (SetTransforms)
  const float* anchor_rows = nullptr; // x4 where anchor_now is x and x4 holds this frame's x, else null
  VertexArrays va{};
  Vmm vmm;
  GrowBuf vbuf[9];  // va's arrays (GrowVertices)
  bool log_growth = false;  // SHARDMESH_CUDA_GROWTH=1: each growth on stderr
  // per-frame uploads (device) and pinned host staging: edges (topo), bonds (xfer)
  int32_t *d_elist = nullptr, *h_elist = nullptr, *d_blist = nullptr, *h_blist = nullptr;
  int64_t elist_cap = 0, blist_cap = 0;
  float* h_x = nullptr;
  int64_t* h_scalar = nullptr;  // pinned, kNumCounters values
  // break inference (allocated by the first InferBreaks): per list entry and per bond flags,
  // the bonds found and their count (device; the count also pinned on the host), CUB scratch
  int64_t nlist = 0;  // bond list entries, bond_off[N]
  uint8_t *inf_entry = nullptr, *inf_bond = nullptr;
  int32_t *inf_found = nullptr, *inf_count = nullptr, *h_inf_count = nullptr;
  uint8_t* inf_scratch = nullptr;
  size_t inf_scratch_bytes = 0;
  // temporaries (grown on demand, with headroom)
  struct Tmp {
    void* p = nullptr;
    size_t bytes = 0;
  } t_changed, t_ch_old, t_ch_new, t_ch_cnt, t_keys, t_fresh, t_sorted, t_rank, t_bsum, t_boff, t_cub,
      t_csum, t_ccov, t_cnruns, t_xcub;
  GrowBuf pool_tri[2], pool_int[2];  // the triangle pools (GrowBuffer)

  // Optional phase timing of the topology step (SHARDMESH_CUDA_PHASES=1): events on `topo`
  // between phases, summed per phase and printed to stderr when the session ends.
  struct Phases {
    bool on = false;
    std::vector<cudaEvent_t> ev;
    std::vector<const char*> label;
    size_t n = 0;
    std::vector<std::pair<std::string, std::pair<double, int>>> sum;
    void Mark(const char* l, cudaStream_t s) {
      if (!on) return;
      if (n == ev.size()) {
        cudaEvent_t e = nullptr;
        if (cudaEventCreate(&e) != cudaSuccess) return;
        ev.push_back(e);
        label.push_back(l);
      }
      label[n] = l;
      cudaEventRecord(ev[n++], s);
    }
    void Collect() {
      if (on && n >= 2 && cudaEventSynchronize(ev[n - 1]) == cudaSuccess)
        for (size_t i = 1; i < n; ++i) {
          float ms = 0;
          cudaEventElapsedTime(&ms, ev[i - 1], ev[i]);
          auto it = std::find_if(sum.begin(), sum.end(), [&](const auto& p) { return p.first == label[i]; });
          if (it == sum.end()) it = sum.insert(sum.end(), {label[i], {0.0, 0}});
          it->second.first += ms;
          it->second.second += 1;
        }
      n = 0;
    }
    void Print(int64_t nem) {
      for (const auto& p : sum)
        std::fprintf(stderr, "phase[%lld emitters] %-22s %9.4f ms avg over %d\n", (long long)nem, p.first.c_str(),
                     p.second.first / std::max(1, p.second.second), p.second.second);
      for (cudaEvent_t e : ev) cudaEventDestroy(e);
      ev.clear();
    }
  } phases;
  void Mark(const char* l) { phases.Mark(l, topo); }

  // -- errors (Fail, Check: ErrorState) --
  bool SyncCheck(cudaStream_t s, const char* what) {
    const cudaError_t c = cudaStreamSynchronize(s);
    return c == cudaSuccess ? Check(what) : Fail(c, what);
  }
  bool SyncBoth(const char* what) { return SyncCheck(topo, what) && SyncCheck(xfer, what); }

  // -- memory --
  template <class T>
  bool Alloc(T*& p, size_t count, const char* what) {
    const size_t b = std::max<size_t>(count, 1) * sizeof(T);
    if (!WithinBound(b, what)) return false;
    void* q = nullptr;
    const cudaError_t c = cudaMalloc(&q, b);
    if (c != cudaSuccess) return Fail(c, what);
    p = static_cast<T*>(q);
    bytes += b;
    return true;
  }
  // Whether b more bytes keep the session within max_bytes; if not, RESOURCE_EXHAUSTED naming
  // `what` (the first such error is kept).
  bool WithinBound(size_t b, const char* what) {
    if (!max_bytes || bytes + b <= max_bytes) return true;
    if (code == kOk) {
      code = kResourceExhausted;
      err = std::string("cuda: ") + what + ": " + std::to_string(b) + " bytes would exceed the session's bound of " +
            std::to_string(max_bytes) + " (holding " + std::to_string(bytes) + ")";
    }
    return false;
  }
  template <class T>
  void Free(T*& p, size_t count) {
    if (!p) return;
    cudaFree(p);
    bytes -= std::max<size_t>(count, 1) * sizeof(T);
    p = nullptr;
  }
  template <class T>
  bool Upload(T*& d, const T* h, size_t count, const char* what) {
    if (!Alloc(d, count, what)) return false;
    if (count && h) {
      const cudaError_t c = cudaMemcpy(d, h, count * sizeof(T), cudaMemcpyHostToDevice);
      if (c != cudaSuccess) return Fail(c, what);
    }
    return true;
  }
  // Grows t to at least b bytes (content not kept), with 50% headroom and at least doubling, so
  // that a session whose surface grows a little every frame reallocates rarely (cudaMalloc and
  // cudaFree of large buffers cost milliseconds, and cudaFree synchronises the device).
  bool Need(Tmp& t, size_t b, const char* what) {
    if (t.bytes >= b && t.p) return true;
    const size_t old = t.bytes;
    if (t.p) {
      cudaFree(t.p);
      bytes -= t.bytes;
      t.p = nullptr;
      t.bytes = 0;
    }
    const size_t nb = std::max<size_t>({b + b / 2, 2 * old, size_t(256)});  // growth at least doubles
    uint8_t* q = nullptr;
    if (!Alloc(q, nb, what)) return false;
    t.p = q;
    t.bytes = nb;
    return true;
  }
  template <class T>
  T* P(Tmp& t) { return static_cast<T*>(t.p); }

  // Grows g to at least `need` bytes (50% headroom, at least doubling), keeping its first `keep`
  // bytes. With VMM (buffers from VmmMinBytes() on) the first growth reserves `hint` bytes of
  // address space (the most the buffer can need) and every later one within it maps more
  // memory at the end: no copy, no free, the address stays. Otherwise (or past the
  // reservation) a new buffer, the kept bytes copied (the device synchronised), the old freed.
  bool GrowBuffer(GrowBuf& g, size_t need, size_t keep, size_t hint, const char* what) {
    if (g.p && g.bytes >= need) return true;
    const auto t0 = std::chrono::steady_clock::now();
    size_t nb = std::max<size_t>({need + need / 2, 2 * g.bytes, size_t(256)});
    const bool use_vmm = vmm.ok && nb >= VmmMinBytes();
    const size_t old_bytes = g.bytes;
    bool in_place = false;
    auto map_more = [&](GrowBuf& b, size_t to) {  // maps [b.bytes, to) of b's range
      const size_t add = to - b.bytes;
      if (!WithinBound(add, what)) return false;
      if (!MapRange(b, to)) return Fail(cudaErrorMemoryAllocation, what);
      bytes += add;
      return true;
    };
    if (use_vmm && g.reserved && need <= g.reserved) {
      if (!map_more(g, std::min(vmm.Round(nb), g.reserved))) return false;
      in_place = true;
    } else {
      GrowBuf n;
      if (use_vmm) {
        n.reserved = vmm.Round(std::max(nb, hint));
        CUdeviceptr base = 0;
        if (vmm.reserve(&base, n.reserved, 0, 0, 0) != CUDA_SUCCESS) return Fail(cudaErrorMemoryAllocation, what);
        n.p = reinterpret_cast<void*>(base);
        if (!map_more(n, vmm.Round(nb))) {
          vmm.addr_free(base, n.reserved);
          return false;
        }
      } else {
        uint8_t* q = nullptr;
        if (!Alloc(q, nb, what)) return false;
        n.p = q;
        n.bytes = nb;
      }
      keep = std::min(keep, g.bytes);
      if (keep > 0) {
        cudaMemcpyAsync(n.p, g.p, keep, cudaMemcpyDeviceToDevice, topo);
        if (!SyncCheck(topo, what)) {
          FreeBuffer(n);
          return false;
        }
      }
      FreeBuffer(g);
      g = std::move(n);
    }
    if (log_growth)
      std::fprintf(stderr, "growth %s: %zu -> %zu bytes (%s, kept %zu), %.3f ms host\n", what, old_bytes, g.bytes,
                   in_place ? "mapped in place" : (g.reserved ? "new reservation" : "cudaMalloc"), in_place ? 0 : keep,
                   std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    return true;
  }
  // Maps [b.bytes, to) of b's reserved range (no accounting: the caller's).
  bool MapRange(GrowBuf& b, size_t to) {
    const size_t add = to - b.bytes;
    CUmemGenericAllocationHandle h{};
    const CUdeviceptr at = CUdeviceptr(b.p) + b.bytes;
    if (vmm.create(&h, add, &vmm.prop, 0) != CUDA_SUCCESS) return false;
    if (vmm.map(at, add, 0, h, 0) != CUDA_SUCCESS) {
      vmm.release(h);
      return false;
    }
    if (vmm.set_access(at, add, &vmm.access, 1) != CUDA_SUCCESS) {
      vmm.unmap(at, add);
      vmm.release(h);
      return false;
    }
    b.maps.push_back({h, add});
    b.bytes = to;
    return true;
  }

  void FreeBuffer(GrowBuf& g) {
    if (!g.p) return;
    if (g.reserved) {
      // nothing may still use the memory (a cudaFree synchronises the device too)
      cudaDeviceSynchronize();
      size_t at = 0;
      for (const auto& m : g.maps) {
        vmm.unmap(CUdeviceptr(g.p) + at, m.second);
        vmm.release(m.first);
        at += m.second;
      }
      vmm.addr_free(CUdeviceptr(g.p), g.reserved);
      bytes -= g.bytes;
    } else {
      cudaFree(g.p);
      bytes -= std::max<size_t>(g.bytes, 1);
    }
    g = GrowBuf{};
  }

  // The vertex table: nine arrays, each a GrowBuf (with VMM they grow in place; their address
  // range is reserved for every key of the key space, the most vertices a session can have).
  bool GrowVertices(int64_t need) {
    if (need <= vcap) return true;
    const int64_t cap = std::max<int64_t>(need, 2 * vcap + 1024);
    const size_t* kElem = kVertexElem;
    static constexpr bool kKeep[9] = {true, true, true, true, true, false, false, true, true};
    static const char* const kWhat[9] = {"vertex keys", "vertex owners", "vertex offsets", "vertex rest points",
                                         "vertex rest normals", "vertex positions", "vertex normals",
                                         "vertex rest points (double)", "vertex normal sums"};
    const size_t most = size_t(std::max<int64_t>(ks.size(), cap));
    int64_t got = INT64_MAX;
    for (int k = 0; k < 9; ++k) {
      if (!GrowBuffer(vbuf[k], size_t(cap) * kElem[k], kKeep[k] ? size_t(V) * kElem[k] : 0, most * kElem[k], kWhat[k]))
        return false;
      got = std::min<int64_t>(got, int64_t(vbuf[k].bytes / kElem[k]));
    }
    va.key = static_cast<int64_t*>(vbuf[0].p);
    va.owner = static_cast<int32_t*>(vbuf[1].p);
    va.offset = static_cast<float*>(vbuf[2].p);
    va.rest = static_cast<float*>(vbuf[3].p);
    va.normal = static_cast<float*>(vbuf[4].p);
    va.pos = static_cast<float*>(vbuf[5].p);
    va.nrm = static_cast<float*>(vbuf[6].p);
    va.rest_d = static_cast<double*>(vbuf[7].p);
    va.nacc = static_cast<int64_t*>(vbuf[8].p);
    vcap = got;
    return true;
  }
  // A device list and its pinned host staging, grown on demand.
  bool GrowList(int32_t*& dl, int32_t*& hl, int64_t& cap_now, int64_t n, const char* what) {
    if (n <= cap_now) return true;
    const int64_t cap = std::max<int64_t>(n, 2 * cap_now + 1024);
    Free(dl, size_t(cap_now));
    if (hl) cudaFreeHost(hl);
    hl = nullptr;
    cap_now = 0;
    if (!Alloc(dl, size_t(cap), what)) return false;
    if (cudaMallocHost(&hl, size_t(cap) * sizeof(int32_t)) != cudaSuccess) return Fail(cudaErrorMemoryAllocation, what);
    cap_now = cap;
    return true;
  }

  EmitMesh View() const {
    EmitMesh e;
    e.ks = ks;
    e.num_boundary_faces = m.NBF;
    e.boundary_faces = bfaces;
    e.face_tets = face_tets;
    e.tets = tets;
    e.tet_edges = tet_edges;
    e.tet_faces = tet_faces;
    e.edges = edges;
    e.faces = faces;
    e.edge_broken = edge_broken;
    e.tet_pattern = tet_pattern;
    e.set = F3Set(m.f3set);
    e.table = table;
    return e;
  }

  // Reads `b` bytes (at most kNumCounters int64 values) on a stream (the topology's by default).
  bool Read(const void* d, size_t b, void* h, cudaStream_t s = nullptr) {
    s = s ? s : topo;
    cudaMemcpyAsync(h_scalar, d, b, cudaMemcpyDeviceToHost, s);
    if (!SyncCheck(s, "reading a count")) return false;
    std::memcpy(h, h_scalar, b);
    return true;
  }
  bool ReadCounters(int64_t* h) { return Read(ctr, kNumCounters * sizeof(int64_t), h); }
  bool CubTemp(size_t b) { return Need(t_cub, b, "CUB temporary storage"); }

  // -- the triangle pool --
  uint32_t* Tri(int i) { return static_cast<uint32_t*>(pool_tri[i].p); }
  uint8_t* Int(int i) { return static_cast<uint8_t*>(pool_int[i].p); }
  int64_t PoolCap(int i) const {
    return pool_tri[i].p ? std::min<int64_t>(int64_t(pool_tri[i].bytes / 12), int64_t(pool_int[i].bytes)) : 0;
  }
  // Pool i with room for n triangles, keeping the first `keep` (with VMM it grows in place,
  // keeping everything; its address range is reserved for twice the most live triangles).
  bool NeedPool(int i, int64_t n, int64_t keep = 0) {
    const size_t n1 = size_t(std::max<int64_t>(n, 1)), k = size_t(std::max<int64_t>(keep, 0));
    const size_t most = 2 * size_t(nem) * kMaxRun;
    return GrowBuffer(pool_tri[i], 12 * n1, 12 * k, 12 * most, "triangles") &&
           GrowBuffer(pool_int[i], n1, k, most, "triangle flags");
  }
  // Every run, in emitter order (the documented order), packed into the other pool, with room
  // for `extra` more triangles at the top (and at least as many as are live, so that a full
  // re-derive, which allocates every run anew, fits); that pool becomes the one in use.
  bool Compact(int64_t extra = 0) {
    const int o = cur ^ 1;
    if (!NeedPool(o, live + std::max(extra, live))) return false;
    const int64_t nb = (nem + kCompactEm - 1) / kCompactEm;
    if (nb > 0) {
      if (!Need(t_bsum, size_t(nb) * 4, "compaction counts") || !Need(t_boff, size_t(nb) * 4, "compaction offsets"))
        return false;
      KBlockCounts<<<unsigned(nb), kBlock, 0, topo>>>(em_cnt, nem, P<uint32_t>(t_bsum));
      size_t tb = 0;
      cub::DeviceScan::ExclusiveSum(nullptr, tb, P<uint32_t>(t_bsum), P<uint32_t>(t_boff), int(nb), topo);
      if (!CubTemp(tb)) return false;
      tb = t_cub.bytes;
      cub::DeviceScan::ExclusiveSum(t_cub.p, tb, P<uint32_t>(t_bsum), P<uint32_t>(t_boff), int(nb), topo);
      KGather<<<unsigned(nb), kBlock, 0, topo>>>(em_cnt, em_start, nem, P<uint32_t>(t_boff), Tri(cur), Int(cur), Tri(o),
                                                 Int(o));
    }
    cur = o;
    top = live;
    KSetCounter<<<1, 1, 0, topo>>>(ctr, kTop, live);
    ordered = true;
    return Check("compaction");
  }
  // A larger pool in use, keeping triangles [0, keep).
  bool GrowKeep(int64_t need, int64_t keep) {
    // in place where the pool in use can grow so (VMM): nothing moves
    if (vmm.ok && pool_tri[cur].reserved && pool_int[cur].reserved && size_t(need) * 12 <= pool_tri[cur].reserved &&
        size_t(need) <= pool_int[cur].reserved)
      return NeedPool(cur, need, keep) && Check("triangle pool growth");
    const int o = cur ^ 1;
    if (!NeedPool(o, need)) return false;
    if (keep > 0) {
      cudaMemcpyAsync(Tri(o), Tri(cur), size_t(keep) * 12, cudaMemcpyDeviceToDevice, topo);
      cudaMemcpyAsync(Int(o), Int(cur), size_t(keep), cudaMemcpyDeviceToDevice, topo);
    }
    cur = o;
    return Check("triangle pool growth");
  }
  // Room for the keys of ntri emitted triangles and the new ones among them.
  bool NeedKeys(int64_t ntri) {
    const size_t n = 3 * size_t(std::max<int64_t>(ntri, 1)) * sizeof(int64_t);
    return Need(t_keys, n, "emitted keys") && Need(t_fresh, n, "new keys");
  }

  // The topology step over the changed emitters: `changed` (device), their count on the
  // device (ctr[kNch], set by KBeginStep or KMarkEdges) and `ub`, an upper bound of it. Work
  // and traffic follow the changed emitters; the host waits once for the counts (twice for a
  // large step, which first learns how many triangles it emits). *nch: emitters re-derived.
  // `all`: every emitter (changed = iota, ub = nem: a full re-derive), whose runs are written
  // in emitter order, packed from 0, into the other pool (KCountAll, a scan of the counts,
  // KTotals), so the triangles come out in the documented order with no compaction.
  bool TopoStep(const int32_t* changed, int64_t ub, int64_t* nch_out, bool all = false) {
    *nch_out = 0;
    if (ub <= 0) return true;
    const EmitMesh em = View();
    // A small step sizes its buffers by the bound (kMaxRun triangles an emitter); a large one
    // reads the counts first (one more host round trip). Without a device-memory bound a bound
    // of up to 4M triangles is taken as small (its emitted and new keys: up to 200 MB), else 1M.
    const int64_t small_tris = std::max<int64_t>(int64_t(1) << (max_bytes ? 20 : 22), live);
    const bool big = all || ub * 8 >= nem || int64_t(kMaxRun) * ub > small_tris;
    const size_t ub4 = size_t(ub) * sizeof(uint32_t);
    if (!Need(t_ch_cnt, ub4, "run counts") ||
        (!all && (!Need(t_ch_old, ub4, "old runs") || !Need(t_ch_new, ub4, "new runs"))))
      return false;
    if (!big) {
      const int64_t bound = int64_t(kMaxRun) * ub;
      // room for the bound at the top: the pool in use grows in place where it can (VMM), or
      // its runs are compacted into the other pool (which then has the room)
      if (top + bound > PoolCap(cur)) {
        const bool grow = pool_tri[cur].reserved && pool_int[cur].reserved &&
                          size_t(top + bound) * 12 <= pool_tri[cur].reserved &&
                          size_t(top + bound) <= pool_int[cur].reserved;
        if (grow ? !NeedPool(cur, top + bound, top) : !Compact(bound)) return false;
      }
      if (!NeedKeys(bound)) return false;
    }
    int64_t top0 = top;
    int dst = cur;  // the pool the new runs go to (set below)
    uint32_t* ch_cnt = P<uint32_t>(t_ch_cnt);
    uint32_t *ch_old = all ? em_start : P<uint32_t>(t_ch_old), *ch_new = all ? em_start : P<uint32_t>(t_ch_new);
    if (all) {
      KCountAll<<<Grid(nem), kBlock, 0, topo>>>(em, tet_pattern, nem, em_cnt, ch_cnt);
      const auto counts = thrust::make_transform_iterator(static_cast<const uint8_t*>(em_cnt), ByteToU32{});
      size_t tb = 0;
      cub::DeviceScan::ExclusiveSum(nullptr, tb, counts, em_start, int(nem), topo);
      if (!CubTemp(tb)) return false;
      tb = t_cub.bytes;
      cub::DeviceScan::ExclusiveSum(t_cub.p, tb, counts, em_start, int(nem), topo);
      KTotals<<<1, 1, 0, topo>>>(em_cnt, em_start, nem, ctr);
    } else {
      KChanged<<<Grid(ub), kBlock, 0, topo>>>(em, tet_pattern, em_flag, changed, ub, em_start, em_cnt, ch_old, ch_new,
                                              ch_cnt, ctr);
    }
    if (!Check("changed emitters")) return false;
    Mark("runs");
    int64_t h[kNumCounters] = {};
    int64_t n_emit = ub;
    bool incr_groups = true;
    if (all) {
      if (!ReadCounters(h)) return false;
      n_emit = nem;
      incr_groups = false;
      dst = cur ^ 1;
      top0 = 0;
      // room for as many again (Compact's rule), so that the next full re-derive fits too
      if (!NeedPool(dst, 2 * h[kTop]) || !NeedKeys(h[kTop])) return false;
      Mark("read sizes");
    } else if (big) {
      if (!ReadCounters(h)) return false;
      n_emit = h[kNch];
      incr_groups = n_emit * 8 < nem;
      if (h[kTop] > PoolCap(cur) && !GrowKeep(h[kTop], top0)) return false;
      if (!NeedKeys(h[kTop] - top0)) return false;
      Mark("read sizes");
    }
    if (!all) dst = cur;  // GrowKeep may have switched the pool in use
    const int lg = EmitGroupLog2(incr_groups), g = 1 << lg;
    int64_t* keys = P<int64_t>(t_keys);
    KEmit<<<GroupGrid(n_emit, g), kBlock, 0, topo>>>(em, changed, n_emit, ch_new, ch_cnt, uint32_t(top0), keys,
                                                     Int(dst), key_to_vid, P<int64_t>(t_fresh), fresh_bits, fresh_cnt, ctr, lg);
    if (!Check("emit")) return false;
    Mark("emit");
    if (!ReadCounters(h)) return false;
    Mark("read counts");
    const int64_t nch = h[kNch], nfresh = h[kFresh];
    *nch_out = nch;
    if (nch == 0) return true;
    // keys not yet mapped: ids appended in ascending key order, each new key's id from its
    // rank (a scan of the chunk counts, 4 bytes per 1024 keys of the key space)
    if (nfresh > 0) {
      if (!GrowVertices(V + nfresh) || !Need(t_rank, size_t(nchunks) * sizeof(uint32_t), "key ranks")) return false;
      size_t tb = 0;
      cub::DeviceScan::ExclusiveSum(nullptr, tb, fresh_cnt, P<uint32_t>(t_rank), int(nchunks), topo);
      if (!CubTemp(tb)) return false;
      tb = t_cub.bytes;
      cub::DeviceScan::ExclusiveSum(t_cub.p, tb, fresh_cnt, P<uint32_t>(t_rank), int(nchunks), topo);
      Mark("rank new keys");
      KAppendRanked<<<Grid(nfresh), kBlock, 0, topo>>>(P<int64_t>(t_fresh), nfresh, V, fresh_bits, P<uint32_t>(t_rank),
                                                       Append());
      KClearBits<<<Grid(nfresh), kBlock, 0, topo>>>(P<int64_t>(t_fresh), nfresh, fresh_bits, fresh_cnt);
      if (!Check("new vertices")) return false;
      V += nfresh;
      Mark("new vertices");
    }
    // the new runs as vertex ids; rest normals: a few changed emitters update the running
    // sums, many a full recompute (the CPU Topology's rule, so both round alike)
    const bool incremental = nch * 8 < nem;
    const bool sums = incremental && V > 0;
    const int lw = EmitGroupLog2(incremental), gw = 1 << lw;
    if (sums) {
      KWriteSums<<<unsigned((nch + kWriteWarps - 1) / kWriteWarps), kBlock, 0, topo>>>(
          nch, ch_old, ch_new, ch_cnt, uint32_t(top0), keys, key_to_vid, Tri(dst), va.rest_d, m.normal_exp, va.nacc);
      KNormalTouched<<<GroupGrid(nch, gw), kBlock, 0, topo>>>(nch, ch_old, ch_new, ch_cnt, Tri(dst), va.nacc,
                                                              va.normal, lw);
    } else
      KWrite<<<GroupGrid(nch, gw), kBlock, 0, topo>>>(nch, ch_new, ch_cnt, uint32_t(top0), keys, key_to_vid, Tri(dst),
                                                      lw);
    if (!Check("write triangles")) return false;
    Mark("write");
    top = h[kTop];
    live = h[kLive];
    cur = dst;
    ordered = all;
    if (!incremental) {
      if (!RestNormals()) return false;
      Mark("compact + normals");
    }
    ++version;
    return true;
  }

  AppendArgs Append() const {
    AppendArgs a{ks, X, tets, edges, faces, cut_t, {}, key_to_vid, va};
    for (int k = 0; k < 4; ++k) a.bary[k] = m.interior_bary[k];
    return a;
  }
  // Vertices for keys in the given order (a restored session's).
  bool AppendDevice(const int64_t* keys, int64_t n) {
    if (!GrowVertices(V + n)) return false;
    KAppend<<<Grid(n), kBlock, 0, topo>>>(keys, n, V, Append());
    if (!Check("append vertices")) return false;
    V += n;
    return true;
  }

  // Every rest normal from scratch (over the compacted pool).
  bool RestNormals() {
    if (!ordered && !Compact()) return false;
    if (V == 0) return true;
    cudaMemsetAsync(va.nacc, 0, size_t(5 * V) * sizeof(int64_t), topo);
    if (live) KNormalAcc<<<Grid(live), kBlock, 0, topo>>>(Tri(cur), live, va.rest_d, m.normal_exp, va.nacc);
    KNormalFinish<<<Grid(V), kBlock, 0, topo>>>(va.nacc, V, va.normal);
    return Check("rest normals");
  }

  // The per-component fit on `xfer`: relabel when the bonds changed, then two segmented sums
  // over the particles sorted by component (centroids, covariances; CUB ReduceByKey), one
  // rotation per component and the anchors (TransformImpl.h bodies, as on the CPU).
  bool FitComponents(bool relabel) {
    const int32_t N = m.N;
    cudaStream_t s = xfer;
    if (!c_parent && (!Alloc(c_parent, N, "component parents") || !Alloc(c_label, N, "component labels") ||
                      !Alloc(c_ids, N, "particle ids") || !Alloc(c_lab_sorted, N, "sorted labels") ||
                      !Alloc(c_perm, N, "particles by component") || !Alloc(c_segid, N, "segment ids") ||
                      !Alloc(c_seg_of, N, "particle segments") || !Alloc(c_seg_root, N, "segment roots") ||
                      !Alloc(c_rot, N, "component rotations")))
      return false;
    if (relabel || c_nseg < 0) {
      KIota<<<Grid(N), kBlock, 0, s>>>(c_parent, N);
      KHook<<<Grid(N), kBlock, 0, s>>>(N, bond_off, bond_nbr, bond_id, bond_broken, c_parent);
      KLabel<<<Grid(N), kBlock, 0, s>>>(N, c_parent, c_label, c_ids);
      size_t tb = 0;
      const int bits = BitsFor(N);
      cub::DeviceRadixSort::SortPairs(nullptr, tb, c_label, c_lab_sorted, c_ids, c_perm, N, 0, bits, s);
      if (!Need(t_xcub, tb, "CUB temporary storage (components)")) return false;
      tb = t_xcub.bytes;
      cub::DeviceRadixSort::SortPairs(t_xcub.p, tb, c_label, c_lab_sorted, c_ids, c_perm, N, 0, bits, s);
      KHeads<<<Grid(N), kBlock, 0, s>>>(N, c_lab_sorted, c_segid);
      tb = 0;
      cub::DeviceScan::InclusiveSum(nullptr, tb, c_segid, c_segid, N, s);
      if (!Need(t_xcub, tb, "CUB temporary storage (components)")) return false;
      tb = t_xcub.bytes;
      cub::DeviceScan::InclusiveSum(t_xcub.p, tb, c_segid, c_segid, N, s);
      KSegments<<<Grid(N), kBlock, 0, s>>>(N, c_lab_sorted, c_perm, c_segid, c_seg_of, c_seg_root);
      int32_t last = 0;
      if (!Check("components") || !Read(c_segid + (N - 1), sizeof(int32_t), &last, s)) return false;
      c_nseg = last + 1;
      if (!Need(t_csum, size_t(c_nseg) * sizeof(CompSum), "component sums") ||
          !Need(t_ccov, size_t(c_nseg) * sizeof(CompSum), "component covariances") ||
          !Need(t_cnruns, sizeof(int64_t), "component count"))
        return false;
    }
    CompSum* cent = P<CompSum>(t_csum);
    CompSum* cov = P<CompSum>(t_ccov);
    // c_label (free after the sort) receives the reductions' unique keys, which are not needed
    auto reduce = [&](auto values, CompSum* out) {
      size_t tb = 0;
      cub::DeviceReduce::ReduceByKey(nullptr, tb, c_segid, c_label, values, out, P<int>(t_cnruns), CompAdd{}, N, s);
      if (!Need(t_xcub, tb, "CUB temporary storage (components)")) return false;
      tb = t_xcub.bytes;
      cub::DeviceReduce::ReduceByKey(t_xcub.p, tb, c_segid, c_label, values, out, P<int>(t_cnruns), CompAdd{}, N, s);
      return Check("component sums");
    };
    const thrust::counting_iterator<int32_t> pos(0);
    if (!reduce(thrust::make_transform_iterator(pos, CentroidTerm{c_perm, X, x}), cent)) return false;
    KCentroids<<<Grid(c_nseg), kBlock, 0, s>>>(c_nseg, cent);
    if (!reduce(thrust::make_transform_iterator(pos, CovarianceTerm{c_perm, c_segid, X, x, cent}), cov)) return false;
    KCompRotation<<<Grid(c_nseg), kBlock, 0, s>>>(c_nseg, cov, cent, c_seg_root, rot, c_rot);
    KCompApply<<<Grid(N), kBlock, 0, s>>>(N, c_seg_of, c_rot, cent, X, rot, anchor);
    anchor_now = anchor;
    anchor_rows = nullptr;
    return Check("component transforms");
  }

  void Record(int i) {
    cudaEventRecord(ev[i], i < 8 ? xfer : topo);
    if (i % 2) recorded |= 1u << (i / 2);
  }
  double Between(int a) {
    float ms = 0;
    if (!(recorded & (1u << (a / 2)))) return 0.0;
    cudaEventElapsedTime(&ms, ev[a], ev[a + 1]);
    return ms;
  }

  void Release() {
    if (topo) cudaStreamSynchronize(topo);
    if (xfer) cudaStreamSynchronize(xfer);
    if (phases.on) phases.Print(nem);
    for (GrowBuf* g : {&pool_tri[0], &pool_tri[1], &pool_int[0], &pool_int[1]}) FreeBuffer(*g);
    for (GrowBuf& g : vbuf) FreeBuffer(g);
    for (Tmp* t : {&t_changed, &t_ch_old, &t_ch_new, &t_ch_cnt,
                   &t_keys, &t_fresh, &t_sorted, &t_rank, &t_bsum, &t_boff, &t_cub, &t_csum, &t_ccov, &t_cnruns, &t_xcub})
      if (t->p) cudaFree(t->p);
    for (void* p : {(void*)X, (void*)Xr, (void*)tets, (void*)tet_edges, (void*)tet_faces, (void*)edges, (void*)faces,
                    (void*)face_tets, (void*)bfaces, (void*)bond_off, (void*)bond_nbr, (void*)bond_id,
                    (void*)edge_em_off, (void*)edge_em, (void*)iota, (void*)cut_t, (void*)table, (void*)edge_broken,
                    (void*)tet_pattern, (void*)bond_broken, (void*)em_flag, (void*)em_start, (void*)em_cnt, (void*)ctr, (void*)fresh_bits, (void*)fresh_cnt,
                    (void*)key_to_vid, (void*)rot, (void*)fit_deferred, (void*)fit_ndeferred, (void*)x, (void*)x4, (void*)bond_flagged, (void*)bond_slots,
                    (void*)anchor, (void*)d_elist, (void*)d_blist,
                    (void*)c_parent, (void*)c_label, (void*)c_ids, (void*)c_lab_sorted, (void*)c_perm, (void*)c_segid,
                    (void*)c_seg_of, (void*)c_seg_root, (void*)c_rot, (void*)inf_entry, (void*)inf_bond,
                    (void*)inf_found, (void*)inf_count, (void*)inf_scratch})
      if (p) cudaFree(p);
    for (void* p : {(void*)h_elist, (void*)h_blist, (void*)h_x, (void*)h_scalar, (void*)h_inf_count})
      if (p) cudaFreeHost(p);
    for (cudaEvent_t e : ev)
      if (e) cudaEventDestroy(e);
    if (topo_done) cudaEventDestroy(topo_done);
    if (staged) cudaEventDestroy(staged);
    if (topo) cudaStreamDestroy(topo);
    if (xfer) cudaStreamDestroy(xfer);
  }
};

// ---- Session ---------------------------------------------------------------------------------

Session* Session::Create(const MeshArrays& m, size_t max_bytes, int* code, std::string* err) {
  auto* d = new Impl;
  d->m = m;
  d->max_bytes = max_bytes;
  d->ks = {m.N, m.E, m.F, m.T};
  d->nem = int64_t(m.NBF) + m.T;
  d->vmm.Init();
  d->log_growth = std::getenv("SHARDMESH_CUDA_GROWTH") != nullptr;
  auto fail = [&]() -> Session* {
    if (code) *code = d->code == kOk ? kInternal : d->code;
    if (err) *err = d->err;
    d->Release();
    delete d;
    return nullptr;
  };
  if (cudaStreamCreateWithFlags(&d->topo, cudaStreamNonBlocking) != cudaSuccess ||
      cudaStreamCreateWithFlags(&d->xfer, cudaStreamNonBlocking) != cudaSuccess) {
    d->Fail(cudaGetLastError(), "streams");
    return fail();
  }
  for (cudaEvent_t& e : d->ev)
    if (cudaEventCreate(&e) != cudaSuccess) {
      d->Fail(cudaGetLastError(), "events");
      return fail();
    }
  if (cudaEventCreateWithFlags(&d->topo_done, cudaEventDisableTiming) != cudaSuccess ||
      cudaEventCreateWithFlags(&d->staged, cudaEventDisableTiming) != cudaSuccess) {
    d->Fail(cudaGetLastError(), "events");
    return fail();
  }
  const size_t N = size_t(m.N), T = size_t(m.T), E = size_t(m.E), F = size_t(m.F), A = size_t(m.bond_off[m.N]);
  const size_t nem = size_t(d->nem);
  d->nlist = int64_t(A);
  d->nwords = (d->ks.size() + 32) / 32;
  d->nchunks = (d->ks.size() >> kRankChunkLog2) + 1;
  std::vector<int32_t> slots(2 * size_t(m.B), -1);  // each bond's two entries in the lists
  for (size_t k = 0; k < A; ++k) {
    int32_t* e = &slots[2 * size_t(m.bond_id[k])];
    e[e[0] >= 0] = int32_t(k);
  }
  for (size_t b = 0; b < size_t(m.B); ++b)
    if (slots[2 * b + 1] < 0) slots[2 * b + 1] = slots[2 * b];  // a bond listed once (or not: -1 twice)
  bool ok = d->Upload(d->X, m.X, 3 * N, "rest positions") && d->Upload(d->Xr, m.rest_rows, 4 * N, "fit rest rows") &&
            d->Upload(d->tets, m.tets, 4 * T, "tets") &&
            d->Upload(d->tet_edges, m.tet_edges, 6 * T, "tet edges") &&
            d->Upload(d->tet_faces, m.tet_faces, 4 * T, "tet faces") && d->Upload(d->edges, m.edges, 2 * E, "edges") &&
            d->Upload(d->faces, m.faces, 3 * F, "faces") && d->Upload(d->face_tets, m.face_tets, 2 * F, "face tets") &&
            d->Upload(d->bfaces, m.boundary_faces, size_t(m.NBF), "boundary faces") &&
            d->Upload(d->bond_off, m.bond_off, N + 1, "bond offsets") &&
            d->Upload(d->bond_nbr, m.bond_nbr, A, "bond neighbours") && d->Upload(d->bond_id, m.bond_id, A, "bond ids") &&
            d->Upload(d->bond_flagged, m.bond_nbr, A, "flagged bond neighbours") &&
            d->Upload(d->bond_slots, slots.data(), slots.size(), "bond list entries") &&
            d->Upload(d->edge_em_off, m.edge_em_off, E + 1, "edge emitter offsets") &&
            d->Upload(d->edge_em, m.edge_em, size_t(m.edge_em_off[m.E]), "edge emitters") &&
            d->Upload(d->table, m.table, 1, "case table") &&
            (m.cut_t == nullptr || d->Upload(d->cut_t, m.cut_t, E, "cut parameters")) &&
            d->Alloc(d->iota, nem, "emitter ids") && d->Alloc(d->edge_broken, E, "edge flags") &&
            d->Alloc(d->tet_pattern, T, "tet patterns") && d->Alloc(d->bond_broken, size_t(m.B), "bond flags") &&
            d->Alloc(d->em_flag, nem, "emitter flags") && d->Alloc(d->em_start, nem, "emitter runs") &&
            d->Alloc(d->em_cnt, nem, "emitter counts") && d->Alloc(d->ctr, kNumCounters, "step counters") &&
            d->Alloc(d->fresh_bits, size_t(d->nwords), "new-key bitmap") &&
            d->Alloc(d->fresh_cnt, size_t(d->nchunks), "new-key chunk counts") &&
            d->Alloc(d->key_to_vid, size_t(d->ks.size()), "key -> vertex id map") && d->Alloc(d->rot, N, "rotations") &&
            d->Alloc(d->fit_deferred, N, "deferred fits") && d->Alloc(d->fit_ndeferred, 1, "deferred fit count") &&
            d->Alloc(d->x, 3 * N, "positions") && (!FitRows() || d->Alloc(d->x4, 4 * N, "position rows")) &&
            d->Alloc(d->anchor, 3 * N, "anchors") && d->NeedPool(0, 1);
  if (!ok) return fail();
  d->anchor_now = d->x;
  for (size_t e = 0; e < E; ++e)
    d->max_edge_em = std::max<int64_t>(d->max_edge_em, m.edge_em_off[e + 1] - m.edge_em_off[e]);
  d->phases.on = std::getenv("SHARDMESH_CUDA_PHASES") != nullptr;
  if (cudaMallocHost(&d->h_x, 3 * N * sizeof(float) + 16) != cudaSuccess ||
      cudaMallocHost(&d->h_scalar, kNumCounters * sizeof(int64_t)) != cudaSuccess) {
    d->Fail(cudaErrorMemoryAllocation, "pinned host buffers");
    return fail();
  }
  cudaStream_t s = d->topo;
  cudaMemsetAsync(d->edge_broken, 0, E, s);
  cudaMemsetAsync(d->tet_pattern, 0, T, s);
  cudaMemsetAsync(d->bond_broken, 0, size_t(m.B), s);
  cudaMemsetAsync(d->em_flag, 0, nem * sizeof(uint32_t), s);
  cudaMemsetAsync(d->em_start, 0, nem * sizeof(uint32_t), s);
  cudaMemsetAsync(d->em_cnt, 0, nem, s);
  cudaMemsetAsync(d->ctr, 0, kNumCounters * sizeof(u64), s);
  cudaMemsetAsync(d->fresh_bits, 0, size_t(d->nwords) * sizeof(uint32_t), s);
  cudaMemsetAsync(d->fresh_cnt, 0, size_t(d->nchunks) * sizeof(uint32_t), s);
  cudaMemsetAsync(d->key_to_vid, 0xff, size_t(d->ks.size()) * sizeof(int32_t), s);  // -1
  KIota<<<Grid(int64_t(nem)), kBlock, 0, s>>>(d->iota, int64_t(nem));
  KIdentity<<<Grid(m.N), kBlock, 0, s>>>(m.N, d->rot);
  if (!d->Check("initialisation")) return fail();
  // The first derivation: every boundary face (the intact surface), as the CPU does.
  int64_t nch = 0;
  if (m.NBF > 0) {
    KBeginStep<<<1, 1, 0, s>>>(d->ctr, m.NBF);
    if (!d->TopoStep(d->iota, m.NBF, &nch)) return fail();
  }
  d->phases.n = 0;
  cudaEventRecord(d->topo_done, s);
  if (!d->SyncCheck(s, "initial topology")) return fail();
  if (code) *code = kOk;
  return new Session(d);
}

Session::~Session() {
  d_->Release();
  delete d_;
}

int Session::BreakEdges(const int32_t* edges, int64_t n, int64_t* rederived) {
  Impl& d = *d_;
  if (rederived) *rederived = 0;
  d.times.topology_ms = 0;
  if (n == 0) return kOk;
  d.Record(8);
  d.Mark("start");
  if (!d.GrowList(d.d_elist, d.h_elist, d.elist_cap, n, "break deltas (edges)")) return d.code;
  std::memcpy(d.h_elist, edges, size_t(n) * sizeof(int32_t));
  // a bound of the changed emitters, O(1) on the host (a loop over the new edges' emitter
  // counts, cache misses in a large table, cost 0.15 ms of idle GPU at 9.4k edges)
  const int64_t ub = std::min(d.nem, n * d.max_edge_em);
  if (!d.Need(d.t_changed, size_t(std::max<int64_t>(ub, 1)) * sizeof(int32_t), "changed emitters")) return d.code;
  cudaMemcpyAsync(d.d_elist, d.h_elist, size_t(n) * sizeof(int32_t), cudaMemcpyHostToDevice, d.topo);
  KBeginStep<<<1, 1, 0, d.topo>>>(d.ctr, 0);
  KMarkEdges<<<Grid(n), kBlock, 0, d.topo>>>(d.d_elist, n, d.edge_em_off, d.edge_em, d.edge_broken, d.em_flag,
                                            d.P<int32_t>(d.t_changed), d.ctr);
  if (!d.Check("changed emitters")) return d.code;
  d.Mark("mark edges");
  int64_t nch = 0;
  if (!d.TopoStep(d.P<int32_t>(d.t_changed), ub, &nch)) return d.code;
  d.Record(9);
  d.Mark("end");
  cudaEventRecord(d.topo_done, d.topo);
  if (!d.SyncCheck(d.topo, "topology step")) return d.code;
  d.phases.Collect();
  d.times.topology_ms = d.Between(8);
  if (rederived) *rederived = nch;
  return kOk;
}

int Session::RederiveAll(int64_t* rederived) {
  Impl& d = *d_;
  d.Record(8);
  d.Mark("start");
  KBeginStep<<<1, 1, 0, d.topo>>>(d.ctr, d.nem);
  int64_t nch = 0;
  if (!d.TopoStep(d.iota, d.nem, &nch, /*all=*/true)) return d.code;
  d.Record(9);
  d.Mark("end");
  cudaEventRecord(d.topo_done, d.topo);
  if (!d.SyncCheck(d.topo, "full topology step")) return d.code;
  d.phases.Collect();
  d.times.topology_ms = d.Between(8);
  if (rederived) *rederived = nch;
  return kOk;
}

int Session::Order() {
  Impl& d = *d_;
  d.times.order_ms = 0;
  if (d.ordered) return kOk;
  d.Record(10);
  if (!d.Compact()) return d.code;
  d.Record(11);
  if (!d.SyncCheck(d.topo, "ordering the triangles")) return d.code;
  d.times.order_ms = d.Between(10);
  d.recorded &= ~(1u << 5);
  return kOk;
}

int Session::AppendKeys(const int64_t* keys, int64_t n) {
  Impl& d = *d_;
  if (n == 0) return kOk;
  if (!d.SyncBoth("restored keys") || !d.Need(d.t_sorted, size_t(n) * sizeof(int64_t), "restored keys")) return d.code;
  const cudaError_t c = cudaMemcpy(d.t_sorted.p, keys, size_t(n) * sizeof(int64_t), cudaMemcpyHostToDevice);
  if (c != cudaSuccess) {
    d.Fail(c, "restored keys");
    return d.code;
  }
  if (!d.AppendDevice(d.P<int64_t>(d.t_sorted), n) || !d.RestNormals()) return d.code;
  cudaEventRecord(d.topo_done, d.topo);
  if (!d.SyncCheck(d.topo, "restored keys")) return d.code;
  return kOk;
}

int Session::Upload(const float* x, const int32_t* bonds, int64_t nb) {
  Impl& d = *d_;
  // The pinned staging buffers are those of the previous upload: wait until it has been read.
  if (cudaEventSynchronize(d.staged) != cudaSuccess) {
    d.Fail(cudaGetLastError(), "upload");
    return d.code;
  }
  d.Record(0);
  d.anchor_rows = nullptr;  // x4 is the last frame's until FitRotations remakes it
  // Positions through pinned staging in chunks: the copy of chunk k overlaps the memcpy of k+1.
  const size_t total = 3 * size_t(d.m.N) * sizeof(float), chunk = size_t(4) << 20;
  for (size_t o = 0; o < total; o += chunk) {
    const size_t b = std::min(chunk, total - o);
    std::memcpy(reinterpret_cast<char*>(d.h_x) + o, reinterpret_cast<const char*>(x) + o, b);
    cudaMemcpyAsync(reinterpret_cast<char*>(d.x) + o, reinterpret_cast<const char*>(d.h_x) + o, b,
                    cudaMemcpyHostToDevice, d.xfer);
  }
  if (BreakBonds(bonds, nb) != kOk) return d.code;
  d.Record(1);
  cudaEventRecord(d.staged, d.xfer);
  return d.Check("upload") ? kOk : d.code;
}

int Session::BreakBonds(const int32_t* bonds, int64_t nb) {
  Impl& d = *d_;
  if (nb <= 0) return kOk;
  // The staging list is free: Upload waited for the last frame's copies, InferBreaks for xfer.
  if (!d.GrowList(d.d_blist, d.h_blist, d.blist_cap, nb, "break deltas (bonds)")) return d.code;
  std::memcpy(d.h_blist, bonds, size_t(nb) * sizeof(int32_t));
  cudaMemcpyAsync(d.d_blist, d.h_blist, size_t(nb) * sizeof(int32_t), cudaMemcpyHostToDevice, d.xfer);
  KBreakBonds<<<Grid(nb), kBlock, 0, d.xfer>>>(d.bond_broken, d.bond_slots, d.bond_flagged, d.d_blist, nb);
  return d.Check("break deltas (bonds)") ? kOk : d.code;
}

int Session::InferBreaks(double threshold, int32_t* out, int64_t* count) {
  Impl& d = *d_;
  *count = 0;
  const int32_t N = d.m.N, B = d.m.B;
  if (!d.inf_entry) {
    d.inf_scratch_bytes = InferScratchBytes(B);
    if (!d.Alloc(d.inf_entry, size_t(d.nlist), "inference list flags") ||
        !d.Alloc(d.inf_bond, size_t(B), "inference bond flags") || !d.Alloc(d.inf_found, size_t(B), "inferred bonds") ||
        !d.Alloc(d.inf_count, 1, "inferred bond count") ||
        !d.Alloc(d.inf_scratch, d.inf_scratch_bytes, "inference selection scratch"))
      return d.code;
    if (cudaMallocHost(&d.h_inf_count, sizeof(int32_t)) != cudaSuccess) {
      d.Fail(cudaErrorMemoryAllocation, "pinned inference count");
      return d.code;
    }
  }
  InferArgs a;
  a.N = N;
  a.B = B;
  a.X = d.X;
  a.x = d.x;
  a.bond_off = d.bond_off;
  a.bond_nbr = d.bond_nbr;
  a.bond_id = d.bond_id;
  a.bond_broken = d.bond_broken;
  a.entry_flags = d.inf_entry;
  a.bond_found = d.inf_bond;
  a.found = d.inf_found;
  a.found_count = d.inf_count;
  a.scratch = d.inf_scratch;
  a.scratch_bytes = d.inf_scratch_bytes;
  if (LaunchInferBreaks(a, threshold, d.xfer) != cudaSuccess) {
    d.Fail(cudaGetLastError(), "break inference");
    return d.code;
  }
  cudaMemcpyAsync(d.h_inf_count, d.inf_count, sizeof(int32_t), cudaMemcpyDeviceToHost, d.xfer);
  if (!d.SyncCheck(d.xfer, "break inference")) return d.code;
  *count = *d.h_inf_count;
  if (*count > 0) {
    cudaMemcpyAsync(out, d.inf_found, size_t(*count) * sizeof(int32_t), cudaMemcpyDeviceToHost, d.xfer);
    if (!d.SyncCheck(d.xfer, "inferred bonds")) return d.code;
  }
  return kOk;
}

int Session::FitRotations(int method) {
  Impl& d = *d_;
  d.Record(2);
  const int32_t N = d.m.N;
  // the positions as uploaded for the fit's neighbour reads and the vertices' anchors, or in
  // rows (FitRows)
  const bool rows = FitRows();
  if (rows) KPositionRows<<<Grid(N), kBlock, 0, d.xfer>>>(N, d.x, d.x4);
  if (method == 0) {
    cudaMemsetAsync(d.fit_ndeferred, 0, sizeof(unsigned long long), d.xfer);
    // the main fit kernel's register cap: 3 blocks of 256 an SM (85 registers);
    // SHARDMESH_CUDA_FIT_BLOCKS=1 (no cap) or 4 (64 registers) for benchmarking
    static const int blocks = EnvInt("SHARDMESH_CUDA_FIT_BLOCKS", 3);
    static const bool flagged = EnvInt("SHARDMESH_CUDA_FIT_LINKS", 1) != 0;
    auto fit = [&](auto bonds, auto x) {
      using Links = decltype(bonds);
      using Pos = decltype(x);
      auto k = blocks == 1   ? KFitNewton<1, Links, Pos>
               : blocks == 4 ? KFitNewton<4, Links, Pos>
                             : KFitNewton<3, Links, Pos>;
      k<<<Grid(N), kBlock, 0, d.xfer>>>(N, d.bond_off, bonds, d.Xr, x, d.rot, d.fit_deferred, d.fit_ndeferred);
      KFitDeferred<<<kDeferredBlocks, 128, 0, d.xfer>>>(d.bond_off, bonds, d.Xr, x, d.rot, d.fit_deferred,
                                                        d.fit_ndeferred);
    };
    auto fit_over = [&](auto bonds) {
      if (rows) fit(bonds, PositionRows{d.x4});
      else fit(bonds, Positions3{d.x});
    };
    if (flagged) fit_over(FlaggedLists{d.bond_flagged});
    else fit_over(BondIdLists{d.bond_nbr, d.bond_id, d.bond_broken});
  } else
    KIdentity<<<Grid(N), kBlock, 0, d.xfer>>>(N, d.rot);
  d.anchor_now = d.x;  // both methods anchor each particle's transform at its position
  d.anchor_rows = rows ? d.x4 : nullptr;
  d.Record(3);
  return d.Check("rotations") ? kOk : d.code;
}

int Session::FitComponents(bool bonds_changed) {
  Impl& d = *d_;
  d.Record(2);
  if (!d.FitComponents(bonds_changed)) return d.code;
  d.Record(3);
  return kOk;
}

int Session::SetTransforms(const Quatf* rot, const float* anchor) {
  Impl& d = *d_;
  d.Record(2);
  const size_t N = size_t(d.m.N);
  cudaMemcpyAsync(d.rot, rot, N * sizeof(Quatf), cudaMemcpyHostToDevice, d.xfer);
  cudaMemcpyAsync(d.anchor, anchor, 3 * N * sizeof(float), cudaMemcpyHostToDevice, d.xfer);
  d.anchor_now = d.anchor;
  d.anchor_rows = nullptr;
  d.Record(3);
  // rot and anchor are the caller's (pageable) memory: done with them before returning
  if (!d.SyncCheck(d.xfer, "transforms")) return d.code;
  return kOk;
}

int Session::TransformVertices() {
  Impl& d = *d_;
  cudaStreamWaitEvent(d.xfer, d.topo_done, 0);  // the vertex table is the topology step's
  d.Record(4);
  auto place = [&](auto anchor) {
    KTransform<<<Grid(d.V), kBlock, 0, d.xfer>>>(d.V, d.va.owner, d.va.offset, d.va.normal, d.rot, anchor, d.va.pos,
                                                d.va.nrm);
  };
  if (d.V && d.anchor_rows) place(PositionRows{d.anchor_rows});
  else if (d.V) place(Positions3{d.anchor_now});
  d.Record(5);
  return d.Check("vertex positions") ? kOk : d.code;
}

int Session::DownloadFrame(float* pos, float* nrm) {
  Impl& d = *d_;
  d.Record(6);
  const size_t b = 3 * size_t(d.V) * sizeof(float);
  if (b) {
    cudaMemcpyAsync(pos, d.va.pos, b, cudaMemcpyDeviceToHost, d.xfer);
    cudaMemcpyAsync(nrm, d.va.nrm, b, cudaMemcpyDeviceToHost, d.xfer);
  }
  d.Record(7);
  return d.Check("download") ? kOk : d.code;
}

int Session::DownloadTopology(uint32_t* indices, uint8_t* interior, int32_t* owner, float* rest, int64_t* keys,
                              int64_t v_from, bool async) {
  Impl& d = *d_;
  if (!async && !d.SyncBoth("topology download")) return d.code;
  const size_t v0 = size_t(std::min<int64_t>(std::max<int64_t>(v_from, 0), d.V)), nv = size_t(d.V) - v0;
  d.Record(10);
  // the runs into the documented order first (they are not after an incremental step)
  if ((indices || interior) && d.live > 0 && !d.ordered && !d.Compact()) return d.code;
  auto get = [&](void* h, const void* dv, size_t b) {
    if (h && b) cudaMemcpyAsync(h, dv, b, cudaMemcpyDeviceToHost, d.topo);
  };
  get(indices, d.Tri(d.cur), 3 * size_t(d.live) * sizeof(uint32_t));
  get(interior, d.Int(d.cur), size_t(d.live));
  get(owner ? owner + v0 : nullptr, d.va.owner + v0, nv * sizeof(int32_t));
  get(rest ? rest + 3 * v0 : nullptr, d.va.rest + 3 * v0, 3 * nv * sizeof(float));
  get(keys ? keys + v0 : nullptr, d.va.key + v0, nv * sizeof(int64_t));
  d.Record(11);
  if (!d.Check("topology download")) return d.code;
  if (!async && !d.SyncCheck(d.topo, "topology download")) return d.code;
  return kOk;
}

int Session::DownloadRotations(Quatf* rot) {
  Impl& d = *d_;
  if (!d.SyncBoth("rotation download")) return d.code;
  const cudaError_t c = cudaMemcpy(rot, d.rot, size_t(d.m.N) * sizeof(Quatf), cudaMemcpyDeviceToHost);
  if (c != cudaSuccess) {
    d.Fail(c, "rotation download");
    return d.code;
  }
  return kOk;
}

int Session::Sync() {
  Impl& d = *d_;
  if (!d.SyncBoth("sync")) return d.code;
  d.times.upload_ms = d.Between(0);
  d.times.rotations_ms = d.Between(2);
  d.times.positions_ms = d.Between(4);
  d.times.download_ms = d.Between(6);
  d.times.topology_download_ms = d.Between(10);
  d.recorded &= 1u << 4;  // the topology pair is BreakEdges' own
  return kOk;
}

bool Session::RegisterHost(void* p, size_t bytes) {
  return p && bytes && cudaHostRegister(p, bytes, cudaHostRegisterDefault) == cudaSuccess ? true : (cudaGetLastError(), false);
}
void Session::UnregisterHost(void* p) {
  if (p && cudaHostUnregister(p) != cudaSuccess) cudaGetLastError();
}

int64_t Session::num_vertices() const { return d_->V; }
int64_t Session::num_triangles() const { return d_->live; }
uint64_t Session::version() const { return d_->version; }
size_t Session::DeviceBytes() const { return d_->bytes; }
const StepTimes& Session::times() const { return d_->times; }
const std::string& Session::error() const { return d_->err; }

}  // namespace shardmesh::cuda
