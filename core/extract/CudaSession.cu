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

#include "core/cases/TableImpl.h"
#include "core/extract/EmitImpl.h"
#include "core/extract/TransformImpl.h"

#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_scan.cuh>
#include <cub/device/device_select.cuh>
#include <cub/device/device_reduce.cuh>
#include <thrust/iterator/counting_iterator.h>
#include <thrust/iterator/transform_iterator.h>
#include <cuda_runtime.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace shardmesh::cuda {
namespace {

constexpr int kBlock = 256;
inline unsigned Grid(int64_t n) { return unsigned(std::max<int64_t>(1, (n + kBlock - 1) / kBlock)); }

// First index in sorted a[0, n) with a[i] >= v.
template <class T>
__device__ int64_t LowerBound(const T* a, int64_t n, T v) {
  int64_t lo = 0, hi = n;
  while (lo < hi) {
    const int64_t mid = (lo + hi) >> 1;
    if (a[mid] < v) lo = mid + 1;
    else hi = mid;
  }
  return lo;
}

// ---- kernels -------------------------------------------------------------------------------

__global__ void KSetFlags(uint8_t* flags, const int32_t* idx, int64_t n) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) flags[idx[i]] = 1;
}
__global__ void KIota(int32_t* out, int64_t n) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) out[i] = int32_t(i);
}
// The new edges are marked broken and the emitters on them (CSR edge -> emitters) flagged.
__global__ void KMarkEdges(const int32_t* edges, int64_t n, const int32_t* off, const int32_t* em,
                           uint8_t* edge_broken, uint8_t* flag) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  const int32_t e = edges[i];
  edge_broken[e] = 1;
  for (int32_t k = off[e]; k < off[e + 1]; ++k) flag[em[k]] = 1;
}
// Per changed emitter c: its new pattern (tets), its new triangle count, where its old run
// starts in the current triangle array (tri_em is ascending) and the change in its count.
__global__ void KCountsAndRuns(EmitMesh m, uint8_t* tet_pattern, uint8_t* em_flag, const int32_t* changed, int64_t n,
                               const int32_t* tri_em, int64_t ntri, int64_t* cnt, int64_t* old_start, int64_t* old_end,
                               int64_t* delta) {
  const int64_t c = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (c >= n) return;
  const int32_t em = changed[c];
  em_flag[em] = 0;  // selected (BreakEdges): ready for the next frame
  if (em >= m.num_boundary_faces) {
    const int32_t t = em - m.num_boundary_faces;
    tet_pattern[t] = TetPatternOf(t, m.tet_edges, m.edge_broken);
  }
  const int64_t k = EmitterCount(m, em);
  const int64_t lo = LowerBound(tri_em, ntri, em);
  int64_t hi = lo;  // a run is at most kMaxInteriorTris long
  while (hi < ntri && tri_em[hi] == em) ++hi;
  cnt[c] = k;
  old_start[c] = lo;
  old_end[c] = hi;
  delta[c] = k - (hi - lo);
}
__global__ void KTwoScalars(const int64_t* a, const int64_t* b, int64_t* out) {
  out[0] = *a;
  out[1] = *b;
}

// Keys with no vertex yet: the first thread to see one claims it (-1 -> -2), so each new key
// is selected once; KAppend then writes its id.
__global__ void KClaimNew(const int64_t* keys, int64_t n, int32_t* key_to_vid, uint8_t* flag) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  const int64_t k = keys[i];
  flag[i] = key_to_vid[k] == -1 && atomicCAS(&key_to_vid[k], -1, -2) == -1 ? 1 : 0;
}
struct VertexArrays {
  int64_t* key;
  int32_t* owner;
  float *offset, *rest, *normal, *pos, *nrm;
  double* rest_d;
  double* nacc;  ///< running rest-normal sums: nx, ny, nz, doubled area, triangle count (5 a vertex)
};
__global__ void KAppend(const int64_t* fresh, int64_t n, int64_t v0, KeySpace ks, const double* X, const int32_t* tets,
                        const int32_t* edges, const int32_t* faces, const float* cut_t, double b0, double b1, double b2,
                        double b3, int32_t* key_to_vid, VertexArrays va) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  const int64_t k = fresh[i], v = v0 + i;
  const double bary[4] = {b0, b1, b2, b3};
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
  for (int c = 0; c < 5; ++c) va.nacc[5 * v + c] = 0.0;
}
// Unchanged runs move by the count change of the changed emitters before them: triangle t
// moves by shift[g], g = the number of changed runs ending at or before t (old_end ascending).
// One binary search per warp (for its first triangle), then a short walk per lane.
__global__ void KCopyUnchanged(int64_t ntri, const uint32_t* tri, const uint8_t* tri_int, const int32_t* tri_em,
                               const int64_t* old_start, const int64_t* old_end, int64_t nch, const int64_t* shift,
                               uint32_t* tri2, uint8_t* int2, int32_t* em2) {
  const int64_t t = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  const int64_t t_warp = t - (threadIdx.x & 31);
  int64_t g = 0;
  if ((threadIdx.x & 31) == 0) g = LowerBound(old_end, nch, t_warp + 1);  // runs with end <= t_warp
  g = __shfl_sync(0xffffffffu, g, 0);
  if (t >= ntri) return;
  while (g < nch && old_end[g] <= t) ++g;
  if (g < nch && old_start[g] <= t) return;  // inside changed run g: rewritten by KWriteChanged
  const int64_t n = t + shift[g];
  for (int j = 0; j < 3; ++j) tri2[3 * n + j] = tri[3 * t + j];
  int2[n] = tri_int[t];
  em2[n] = tri_em[t];
}
// A group of g lanes per changed emitter (g a power of two <= 32); lane k of a group takes
// triangles k, k + g, ... of the emitter's run (a run is at most kMaxInteriorTris <= 32).
// Wide groups suit a few changed emitters with long runs; a full re-derive, where most
// emitters emit nothing, wants a thread per emitter (EmitGroupLog2 picks).
inline unsigned GroupGrid(int64_t n, int g) {
  return unsigned(std::max<int64_t>(1, (n * g + kBlock - 1) / kBlock));
}
__device__ inline void GroupLane(int log2g, int64_t* c, int* k) {
  const int64_t t = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  *c = t >> log2g;
  *k = int(t & ((int64_t(1) << log2g) - 1));
}
static_assert(kMaxInteriorTris <= 32 && kMaxFaceTris <= 32, "a run fits a warp");

// log2 of the group size: 1 lane (a thread per emitter) for a (near) full re-derive, 16 for an
// incremental step (the best of 1..32 on an H200: docs/performance.md).
// SHARDMESH_CUDA_EMIT_GROUPS="FULL,INCR" (powers of two up to 32) overrides both, for
// benchmarking.
int EmitGroupLog2(bool incremental) {
  static const std::pair<int, int> groups = [] {
    std::pair<int, int> g{0, 4};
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

// The changed emitters' triangles.
__global__ void KEmit(EmitMesh m, const int32_t* changed, int64_t n, const int64_t* off, int64_t* keys, uint8_t* interior,
                      int log2g) {
  int64_t c;
  int k;
  GroupLane(log2g, &c, &k);
  if (c >= n) return;
  const int64_t o = off[c], cnt = off[c + 1] - o;
  for (; k < cnt; k += 1 << log2g) EmitTriangle(m, changed[c], k, keys + 3 * (o + k), interior + o + k);
}
__global__ void KWriteChanged(const int32_t* changed, int64_t nch, const int64_t* ch_off, const int64_t* old_start,
                              const int64_t* shift, const int64_t* keys, const uint8_t* ch_int,
                              const int32_t* key_to_vid, uint32_t* tri2, uint8_t* int2, int32_t* em2, int log2g) {
  int64_t c;
  int k;
  GroupLane(log2g, &c, &k);
  if (c >= nch) return;
  const int64_t n0 = old_start[c] + shift[c], s0 = ch_off[c], cnt = ch_off[c + 1] - s0;
  for (; k < cnt; k += 1 << log2g) {
    for (int j = 0; j < 3; ++j) tri2[3 * (n0 + k) + j] = uint32_t(key_to_vid[keys[3 * (s0 + k) + j]]);
    int2[n0 + k] = ch_int[s0 + k];
    em2[n0 + k] = changed[c];
  }
}
// Adds sign x (area-weighted normal, area, 1) of triangles tri[t0, t1) to their vertices' sums.
__device__ void AccumulateRun(const uint32_t* tri, int64_t t0, int64_t t1, const double* rest, double* acc, double sign) {
  for (int64_t t = t0; t < t1; ++t) {
    const uint32_t a = tri[3 * t], b = tri[3 * t + 1], c = tri[3 * t + 2];
    const Vec3d pa{rest[3 * a], rest[3 * a + 1], rest[3 * a + 2]};
    const Vec3d pb{rest[3 * b], rest[3 * b + 1], rest[3 * b + 2]};
    const Vec3d pc{rest[3 * c], rest[3 * c + 1], rest[3 * c + 2]};
    const Vec3d n = Cross(pb - pa, pc - pa);
    const double area = Norm(n);
    const uint32_t vs[3] = {a, b, c};
    for (int i = 0; i < 3; ++i) {
      for (int k = 0; k < 3; ++k) atomicAdd(&acc[5 * size_t(vs[i]) + k], sign * n[k]);
      atomicAdd(&acc[5 * size_t(vs[i]) + 3], sign * area);
      atomicAdd(&acc[5 * size_t(vs[i]) + 4], sign);
    }
  }
}
__device__ void FinishVertex(const double* acc, uint32_t v, float* normal) {
  FinishRestNormal(&acc[5 * size_t(v)], acc[5 * size_t(v) + 3], int64_t(acc[5 * size_t(v) + 4]), &normal[3 * size_t(v)]);
}
// Running sums: the changed emitters' old triangles out, their new triangles in (a group of
// lanes per emitter, as KEmit).
__global__ void KNormalDelta(int64_t nch, const int64_t* ch_off, const int64_t* old_start, const int64_t* old_end,
                             const int64_t* shift, const uint32_t* old_tri, const uint32_t* new_tri,
                             const double* rest, double* acc, int log2g) {
  int64_t c;
  int k0;
  GroupLane(log2g, &c, &k0);
  if (c >= nch) return;
  const int64_t o0 = old_start[c], n0 = o0 + shift[c], cnt = ch_off[c + 1] - ch_off[c];
  for (int k = k0; o0 + k < old_end[c]; k += 1 << log2g) AccumulateRun(old_tri, o0 + k, o0 + k + 1, rest, acc, -1.0);
  for (int k = k0; k < cnt; k += 1 << log2g) AccumulateRun(new_tri, n0 + k, n0 + k + 1, rest, acc, 1.0);
}
// The normals of every vertex the changed emitters touched (old or new triangles).
__global__ void KNormalTouched(int64_t nch, const int64_t* ch_off, const int64_t* old_start, const int64_t* old_end,
                               const int64_t* shift, const uint32_t* old_tri, const uint32_t* new_tri,
                               const double* acc, float* normal, int log2g) {
  int64_t c;
  int k0;
  GroupLane(log2g, &c, &k0);
  if (c >= nch) return;
  const int64_t o0 = old_start[c], n0 = o0 + shift[c], cnt = ch_off[c + 1] - ch_off[c];
  for (int k = k0; o0 + k < old_end[c]; k += 1 << log2g)
    for (int j = 0; j < 3; ++j) FinishVertex(acc, old_tri[3 * (o0 + k) + j], normal);
  for (int k = k0; k < cnt; k += 1 << log2g)
    for (int j = 0; j < 3; ++j) FinishVertex(acc, new_tri[3 * (n0 + k) + j], normal);
}
__global__ void KNormalAcc(const uint32_t* tri, int64_t nt, const double* rest, double* acc) {
  const int64_t t = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (t < nt) AccumulateRun(tri, t, t + 1, rest, acc, 1.0);
}
__global__ void KNormalFinish(const double* acc, int64_t nv, float* normal) {
  const int64_t v = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (v < nv) FinishVertex(acc, uint32_t(v), normal);
}
__global__ void KFitParticle(int32_t N, const int32_t* off, const int32_t* nbr, const int32_t* bid, const uint8_t* br,
                             const float* Xr, const float* x, Quatf* rot) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i < N) rot[i] = FitParticleRotation(i, off, nbr, bid, br, Xr, x, rot[i]);
}
__global__ void KIdentity(int32_t N, Quatf* rot) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i < N) rot[i] = Quatf{1.f, 0.f, 0.f, 0.f};
}
__global__ void KTransform(int64_t V, const int32_t* owner, const float* offset, const float* rest_normal,
                           const Quatf* rot, const float* anchor, float* pos, float* nrm) {
  const int64_t v = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (v < V) TransformVertex(int32_t(v), owner, offset, rest_normal, rot, anchor, pos, nrm);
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
  int64_t V = 0, vcap = 0, Ttri = 0;

  // mesh
  double* X = nullptr;
  float* Xr = nullptr;  // RestRows
  int32_t *tets = nullptr, *tet_edges = nullptr, *tet_faces = nullptr, *edges = nullptr, *faces = nullptr,
          *face_tets = nullptr, *bfaces = nullptr, *bond_off = nullptr, *bond_nbr = nullptr, *bond_id = nullptr,
          *edge_em_off = nullptr, *edge_em = nullptr, *iota = nullptr;
  float* cut_t = nullptr;
  PackedTable* table = nullptr;
  // state
  uint8_t *edge_broken = nullptr, *tet_pattern = nullptr, *bond_broken = nullptr, *em_flag = nullptr;
  int32_t* key_to_vid = nullptr;
  Quatf* rot = nullptr;
  float *x = nullptr, *anchor = nullptr;
  // per-component state (allocated by the first FitComponents)
  int32_t *c_parent = nullptr, *c_label = nullptr, *c_ids = nullptr, *c_lab_sorted = nullptr, *c_perm = nullptr,
          *c_segid = nullptr, *c_seg_of = nullptr, *c_seg_root = nullptr;
  Quatf* c_rot = nullptr;
  int32_t c_nseg = -1;  // -1: components not computed yet
  const float* anchor_now = nullptr;  // x (per particle, translation) or anchor (SetTransforms)
  VertexArrays va{};
  uint32_t* tri = nullptr;     // = t_tri.p: T x 3, in emitter order
  uint8_t* tri_int = nullptr;  // = t_trint.p
  int32_t* tri_em = nullptr;   // = t_trem.p: each triangle's emitter (ascending)
  // per-frame uploads (device) and pinned host staging: edges (topo), bonds (xfer)
  int32_t *d_elist = nullptr, *h_elist = nullptr, *d_blist = nullptr, *h_blist = nullptr;
  int64_t elist_cap = 0, blist_cap = 0;
  float* h_x = nullptr;
  int64_t* h_scalar = nullptr;  // pinned, 4 values
  // temporaries (grown on demand, with headroom)
  struct Tmp {
    void* p = nullptr;
    size_t bytes = 0;
  } t_changed, t_cnt, t_choff, t_old, t_oend, t_delta, t_shift, t_keys, t_int, t_flag, t_cand, t_sorted, t_nsel, t_sc, t_cub,
      t_tri, t_trint, t_trem, t_tri2, t_int2, t_em2, t_csum, t_ccov, t_cnruns, t_xcub;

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
    if (max_bytes && bytes + b > max_bytes) {
      if (code == kOk) {
        code = kResourceExhausted;
        err = std::string("cuda: ") + what + ": " + std::to_string(b) + " bytes would exceed the session's bound of " +
              std::to_string(max_bytes) + " (holding " + std::to_string(bytes) + ")";
      }
      return false;
    }
    void* q = nullptr;
    const cudaError_t c = cudaMalloc(&q, b);
    if (c != cudaSuccess) return Fail(c, what);
    p = static_cast<T*>(q);
    bytes += b;
    return true;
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
  // Grows t to at least b bytes (content not kept), with 50% headroom so that a session whose
  // surface grows a little every frame reallocates rarely (cudaFree synchronises the device).
  bool Need(Tmp& t, size_t b, const char* what) {
    if (t.bytes >= b && t.p) return true;
    if (t.p) {
      cudaFree(t.p);
      bytes -= t.bytes;
      t.p = nullptr;
      t.bytes = 0;
    }
    const size_t nb = std::max<size_t>(b + b / 2, 256);
    uint8_t* q = nullptr;
    if (!Alloc(q, nb, what)) return false;
    t.p = q;
    t.bytes = nb;
    return true;
  }
  template <class T>
  T* P(Tmp& t) { return static_cast<T*>(t.p); }

  bool GrowVertices(int64_t need) {
    if (need <= vcap) return true;
    const int64_t cap = std::max<int64_t>(need + need / 2, vcap + vcap / 2 + 1024);
    VertexArrays n{};
    auto free_all = [&](VertexArrays& a, int64_t c) {
      Free(a.key, c); Free(a.owner, c); Free(a.offset, 3 * c); Free(a.rest, 3 * c); Free(a.normal, 3 * c);
      Free(a.pos, 3 * c); Free(a.nrm, 3 * c); Free(a.rest_d, 3 * c); Free(a.nacc, 5 * c);
    };
    if (!Alloc(n.key, cap, "vertex keys") || !Alloc(n.owner, cap, "vertex owners") ||
        !Alloc(n.offset, 3 * cap, "vertex offsets") || !Alloc(n.rest, 3 * cap, "vertex rest points") ||
        !Alloc(n.normal, 3 * cap, "vertex rest normals") || !Alloc(n.pos, 3 * cap, "vertex positions") ||
        !Alloc(n.nrm, 3 * cap, "vertex normals") || !Alloc(n.rest_d, 3 * cap, "vertex rest points (double)") ||
        !Alloc(n.nacc, 5 * cap, "vertex normal sums")) {
      free_all(n, cap);
      return false;
    }
    if (V) {
      cudaStream_t s = topo;
      cudaMemcpyAsync(n.key, va.key, V * sizeof(int64_t), cudaMemcpyDeviceToDevice, s);
      cudaMemcpyAsync(n.owner, va.owner, V * sizeof(int32_t), cudaMemcpyDeviceToDevice, s);
      cudaMemcpyAsync(n.offset, va.offset, 3 * V * sizeof(float), cudaMemcpyDeviceToDevice, s);
      cudaMemcpyAsync(n.rest, va.rest, 3 * V * sizeof(float), cudaMemcpyDeviceToDevice, s);
      cudaMemcpyAsync(n.normal, va.normal, 3 * V * sizeof(float), cudaMemcpyDeviceToDevice, s);
      cudaMemcpyAsync(n.rest_d, va.rest_d, 3 * V * sizeof(double), cudaMemcpyDeviceToDevice, s);
      cudaMemcpyAsync(n.nacc, va.nacc, 5 * V * sizeof(double), cudaMemcpyDeviceToDevice, s);
      if (!SyncCheck(s, "vertex growth copy")) return false;
    }
    free_all(va, vcap);
    va = n;
    vcap = cap;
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

  // Reads `n` int64 device values (n <= 4) on the topology stream.
  bool Read(const void* d, size_t b, void* h, cudaStream_t s = nullptr) {
    s = s ? s : topo;
    cudaMemcpyAsync(h_scalar, d, b, cudaMemcpyDeviceToHost, s);
    if (!SyncCheck(s, "reading a count")) return false;
    std::memcpy(h, h_scalar, b);
    return true;
  }
  bool CubTemp(size_t b) { return Need(t_cub, b, "CUB temporary storage"); }

  // Scan: out[0] = 0, out[1..n] = inclusive sum of in[0..n-1].
  bool Scan(const int64_t* in, int64_t* out, int64_t n) {
    cudaMemsetAsync(out, 0, sizeof(int64_t), topo);
    if (n == 0) return true;
    size_t tb = 0;
    cub::DeviceScan::InclusiveSum(nullptr, tb, in, out + 1, n, topo);
    if (!CubTemp(tb)) return false;
    tb = t_cub.bytes;
    cub::DeviceScan::InclusiveSum(t_cub.p, tb, in, out + 1, n, topo);
    return Check("scan");
  }

  // The topology step over `changed` (device, nch ascending emitter ids), on `topo`. Work and
  // traffic follow the changed emitters, except one pass that moves the unchanged triangles
  // into the new array (12 + 1 + 4 bytes a triangle, read and written) and the selection of
  // the changed emitters (one byte per emitter, in BreakEdges).
  bool Rederive(const int32_t* changed, int64_t nch) {
    const EmitMesh em = View();
    const size_t n8 = size_t(std::max<int64_t>(nch, 1)) * sizeof(int64_t);
    if (!Need(t_cnt, n8, "emitter counts") || !Need(t_choff, n8 + 8, "emitter offsets") ||
        !Need(t_old, n8, "old runs") || !Need(t_oend, n8, "old run ends") || !Need(t_delta, n8, "count changes") || !Need(t_shift, n8 + 8, "run shifts") ||
        !Need(t_sc, 4 * sizeof(int64_t), "scalars") || !Need(t_nsel, 2 * sizeof(int64_t), "selection count"))
      return false;
    KCountsAndRuns<<<Grid(nch), kBlock, 0, topo>>>(em, tet_pattern, em_flag, changed, nch, tri_em, Ttri, P<int64_t>(t_cnt),
                                                   P<int64_t>(t_old), P<int64_t>(t_oend), P<int64_t>(t_delta));
    if (!Check("counts") || !Scan(P<int64_t>(t_cnt), P<int64_t>(t_choff), nch) ||
        !Scan(P<int64_t>(t_delta), P<int64_t>(t_shift), nch))
      return false;
    KTwoScalars<<<1, 1, 0, topo>>>(P<int64_t>(t_choff) + nch, P<int64_t>(t_shift) + nch, P<int64_t>(t_sc));
    int64_t sc[2] = {0, 0};
    if (!Check("counts") || !Read(t_sc.p, sizeof(sc), sc)) return false;
    const int64_t ntri = sc[0], T2 = Ttri + sc[1], nk = 3 * ntri;
    const size_t nk1 = size_t(std::max<int64_t>(nk, 1));
    // emit keys
    if (!Need(t_keys, nk1 * sizeof(int64_t), "emitted keys") || !Need(t_int, nk1, "emitted flags") ||
        !Need(t_flag, nk1, "new-key flags") || !Need(t_cand, nk1 * sizeof(int64_t), "new keys") ||
        !Need(t_sorted, nk1 * sizeof(int64_t), "sorted keys"))
      return false;
    const bool incremental = nch * 8 < nem;  // the CPU Topology's rule for the normals, too
    const int lg = EmitGroupLog2(incremental), g = 1 << lg;
    KEmit<<<GroupGrid(nch, g), kBlock, 0, topo>>>(em, changed, nch, P<int64_t>(t_choff), P<int64_t>(t_keys),
                                                  P<uint8_t>(t_int), lg);
    if (!Check("emit")) return false;
    // keys not yet mapped: claimed once each, selected, sorted (ids in ascending key order)
    if (nk > 0) {
      KClaimNew<<<Grid(nk), kBlock, 0, topo>>>(P<int64_t>(t_keys), nk, key_to_vid, P<uint8_t>(t_flag));
      size_t tb = 0;
      cub::DeviceSelect::Flagged(nullptr, tb, P<int64_t>(t_keys), P<uint8_t>(t_flag), P<int64_t>(t_cand),
                                 P<int>(t_nsel), nk, topo);
      if (!CubTemp(tb)) return false;
      tb = t_cub.bytes;
      cub::DeviceSelect::Flagged(t_cub.p, tb, P<int64_t>(t_keys), P<uint8_t>(t_flag), P<int64_t>(t_cand),
                                 P<int>(t_nsel), nk, topo);
      int nfresh = 0;
      if (!Check("select new keys") || !Read(t_nsel.p, sizeof(int), &nfresh)) return false;
      if (nfresh > 0) {
        const int bits = BitsFor(ks.size());
        tb = 0;
        cub::DeviceRadixSort::SortKeys(nullptr, tb, P<uint64_t>(t_cand), P<uint64_t>(t_sorted), nfresh, 0, bits, topo);
        if (!CubTemp(tb)) return false;
        tb = t_cub.bytes;
        cub::DeviceRadixSort::SortKeys(t_cub.p, tb, P<uint64_t>(t_cand), P<uint64_t>(t_sorted), nfresh, 0, bits, topo);
        if (!Check("sort new keys") || !AppendDevice(P<int64_t>(t_sorted), nfresh)) return false;
      }
    }
    // the new triangle array: unchanged runs moved, changed runs written
    const size_t T1 = size_t(std::max<int64_t>(T2, 1));
    if (!Need(t_tri2, 3 * T1 * sizeof(uint32_t), "triangles") || !Need(t_int2, T1, "triangle flags") ||
        !Need(t_em2, T1 * sizeof(int32_t), "triangle emitters"))
      return false;
    uint32_t* tri2 = P<uint32_t>(t_tri2);
    if (Ttri > 0)
      KCopyUnchanged<<<Grid(Ttri), kBlock, 0, topo>>>(Ttri, tri, tri_int, tri_em, P<int64_t>(t_old), P<int64_t>(t_oend),
                                                      nch, P<int64_t>(t_shift), tri2, P<uint8_t>(t_int2),
                                                      P<int32_t>(t_em2));
    KWriteChanged<<<GroupGrid(nch, g), kBlock, 0, topo>>>(changed, nch, P<int64_t>(t_choff), P<int64_t>(t_old),
                                                          P<int64_t>(t_shift), P<int64_t>(t_keys), P<uint8_t>(t_int),
                                                          key_to_vid, tri2, P<uint8_t>(t_int2), P<int32_t>(t_em2), lg);
    if (!Check("write triangles")) return false;
    // rest normals: a few changed emitters update the running sums; many, a full recompute
    // (the CPU Topology's rule, so both round alike)
    if (incremental && V > 0) {
      KNormalDelta<<<GroupGrid(nch, g), kBlock, 0, topo>>>(nch, P<int64_t>(t_choff), P<int64_t>(t_old),
                                                           P<int64_t>(t_oend), P<int64_t>(t_shift), tri, tri2,
                                                           va.rest_d, va.nacc, lg);
      KNormalTouched<<<GroupGrid(nch, g), kBlock, 0, topo>>>(nch, P<int64_t>(t_choff), P<int64_t>(t_old),
                                                             P<int64_t>(t_oend), P<int64_t>(t_shift), tri, tri2, va.nacc,
                                                             va.normal, lg);
      if (!Check("rest normals")) return false;
    }
    // swap in: the temporaries become the triangle arrays and vice versa
    std::swap(t_tri, t_tri2);
    std::swap(t_trint, t_int2);
    std::swap(t_trem, t_em2);
    tri = P<uint32_t>(t_tri);
    tri_int = P<uint8_t>(t_trint);
    tri_em = P<int32_t>(t_trem);
    Ttri = T2;
    if (!incremental && !RestNormals()) return false;
    ++version;
    return true;
  }

  bool AppendDevice(const int64_t* fresh, int64_t n) {
    if (!GrowVertices(V + n)) return false;
    const double* b = m.interior_bary;
    KAppend<<<Grid(n), kBlock, 0, topo>>>(fresh, n, V, ks, X, tets, edges, faces, cut_t, b[0], b[1], b[2], b[3],
                                          key_to_vid, va);
    if (!Check("append vertices")) return false;
    V += n;
    return true;
  }

  // Every rest normal from scratch.
  bool RestNormals() {
    if (V == 0) return true;
    cudaMemsetAsync(va.nacc, 0, size_t(5 * V) * sizeof(double), topo);
    if (Ttri) KNormalAcc<<<Grid(Ttri), kBlock, 0, topo>>>(tri, Ttri, va.rest_d, va.nacc);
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
    for (Tmp* t : {&t_changed, &t_cnt, &t_choff, &t_old, &t_oend, &t_delta, &t_shift, &t_keys, &t_int, &t_flag, &t_cand,
                   &t_sorted, &t_nsel, &t_sc, &t_cub, &t_tri, &t_trint, &t_trem, &t_tri2, &t_int2, &t_em2, &t_csum,
                   &t_ccov, &t_cnruns, &t_xcub})
      if (t->p) cudaFree(t->p);
    for (void* p : {(void*)X, (void*)Xr, (void*)tets, (void*)tet_edges, (void*)tet_faces, (void*)edges, (void*)faces,
                    (void*)face_tets, (void*)bfaces, (void*)bond_off, (void*)bond_nbr, (void*)bond_id,
                    (void*)edge_em_off, (void*)edge_em, (void*)iota, (void*)cut_t, (void*)table, (void*)edge_broken,
                    (void*)tet_pattern, (void*)bond_broken, (void*)em_flag, (void*)key_to_vid, (void*)rot, (void*)x,
                    (void*)anchor, (void*)d_elist, (void*)d_blist, (void*)va.key, (void*)va.owner, (void*)va.offset,
                    (void*)va.rest, (void*)va.normal, (void*)va.pos, (void*)va.nrm, (void*)va.rest_d, (void*)va.nacc,
                    (void*)c_parent, (void*)c_label, (void*)c_ids, (void*)c_lab_sorted, (void*)c_perm, (void*)c_segid,
                    (void*)c_seg_of, (void*)c_seg_root, (void*)c_rot})
      if (p) cudaFree(p);
    for (void* p : {(void*)h_elist, (void*)h_blist, (void*)h_x, (void*)h_scalar})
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
  bool ok = d->Upload(d->X, m.X, 3 * N, "rest positions") && d->Upload(d->Xr, m.rest_rows, 4 * N, "fit rest rows") &&
            d->Upload(d->tets, m.tets, 4 * T, "tets") &&
            d->Upload(d->tet_edges, m.tet_edges, 6 * T, "tet edges") &&
            d->Upload(d->tet_faces, m.tet_faces, 4 * T, "tet faces") && d->Upload(d->edges, m.edges, 2 * E, "edges") &&
            d->Upload(d->faces, m.faces, 3 * F, "faces") && d->Upload(d->face_tets, m.face_tets, 2 * F, "face tets") &&
            d->Upload(d->bfaces, m.boundary_faces, size_t(m.NBF), "boundary faces") &&
            d->Upload(d->bond_off, m.bond_off, N + 1, "bond offsets") &&
            d->Upload(d->bond_nbr, m.bond_nbr, A, "bond neighbours") && d->Upload(d->bond_id, m.bond_id, A, "bond ids") &&
            d->Upload(d->edge_em_off, m.edge_em_off, E + 1, "edge emitter offsets") &&
            d->Upload(d->edge_em, m.edge_em, size_t(m.edge_em_off[m.E]), "edge emitters") &&
            d->Upload(d->table, m.table, 1, "case table") &&
            (m.cut_t == nullptr || d->Upload(d->cut_t, m.cut_t, E, "cut parameters")) &&
            d->Alloc(d->iota, nem, "emitter ids") && d->Alloc(d->edge_broken, E, "edge flags") &&
            d->Alloc(d->tet_pattern, T, "tet patterns") && d->Alloc(d->bond_broken, size_t(m.B), "bond flags") &&
            d->Alloc(d->em_flag, nem, "emitter flags") &&
            d->Alloc(d->key_to_vid, size_t(d->ks.size()), "key -> vertex id map") && d->Alloc(d->rot, N, "rotations") &&
            d->Alloc(d->x, 3 * N, "positions") && d->Alloc(d->anchor, 3 * N, "anchors") &&
            d->Need(d->t_tri, 3 * sizeof(uint32_t), "triangles") && d->Need(d->t_trint, 1, "triangle flags") &&
            d->Need(d->t_trem, sizeof(int32_t), "triangle emitters");
  if (!ok) return fail();
  d->tri = d->P<uint32_t>(d->t_tri);
  d->tri_int = d->P<uint8_t>(d->t_trint);
  d->tri_em = d->P<int32_t>(d->t_trem);
  d->anchor_now = d->x;
  if (cudaMallocHost(&d->h_x, 3 * N * sizeof(float) + 16) != cudaSuccess ||
      cudaMallocHost(&d->h_scalar, 4 * sizeof(int64_t)) != cudaSuccess) {
    d->Fail(cudaErrorMemoryAllocation, "pinned host buffers");
    return fail();
  }
  cudaStream_t s = d->topo;
  cudaMemsetAsync(d->edge_broken, 0, E, s);
  cudaMemsetAsync(d->tet_pattern, 0, T, s);
  cudaMemsetAsync(d->bond_broken, 0, size_t(m.B), s);
  cudaMemsetAsync(d->em_flag, 0, nem, s);
  cudaMemsetAsync(d->key_to_vid, 0xff, size_t(d->ks.size()) * sizeof(int32_t), s);  // -1
  KIota<<<Grid(int64_t(nem)), kBlock, 0, s>>>(d->iota, int64_t(nem));
  KIdentity<<<Grid(m.N), kBlock, 0, s>>>(m.N, d->rot);
  if (!d->Check("initialisation")) return fail();
  // The first derivation: every boundary face (the intact surface), as the CPU does.
  if (m.NBF > 0 && !d->Rederive(d->iota, m.NBF)) return fail();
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
  if (!d.GrowList(d.d_elist, d.h_elist, d.elist_cap, n, "break deltas (edges)")) return d.code;
  std::memcpy(d.h_elist, edges, size_t(n) * sizeof(int32_t));
  cudaMemcpyAsync(d.d_elist, d.h_elist, size_t(n) * sizeof(int32_t), cudaMemcpyHostToDevice, d.topo);
  KMarkEdges<<<Grid(n), kBlock, 0, d.topo>>>(d.d_elist, n, d.edge_em_off, d.edge_em, d.edge_broken, d.em_flag);
  if (!d.Need(d.t_changed, size_t(d.nem) * sizeof(int32_t), "changed emitters") ||
      !d.Need(d.t_nsel, 2 * sizeof(int64_t), "selection count"))
    return d.code;
  const thrust::counting_iterator<int32_t> ids(0);
  size_t tb = 0;
  cub::DeviceSelect::Flagged(nullptr, tb, ids, d.em_flag, d.P<int32_t>(d.t_changed), d.P<int>(d.t_nsel), d.nem, d.topo);
  if (!d.CubTemp(tb)) return d.code;
  tb = d.t_cub.bytes;
  cub::DeviceSelect::Flagged(d.t_cub.p, tb, ids, d.em_flag, d.P<int32_t>(d.t_changed), d.P<int>(d.t_nsel), d.nem,
                             d.topo);
  int nch = 0;
  if (!d.Check("changed emitters") || !d.Read(d.t_nsel.p, sizeof(int), &nch)) return d.code;
  if (nch > 0 && !d.Rederive(d.P<int32_t>(d.t_changed), nch)) return d.code;
  d.Record(9);
  cudaEventRecord(d.topo_done, d.topo);
  if (!d.SyncCheck(d.topo, "topology step")) return d.code;
  d.times.topology_ms = d.Between(8);
  if (rederived) *rederived = nch;
  return kOk;
}

int Session::RederiveAll(int64_t* rederived) {
  Impl& d = *d_;
  d.Record(8);
  if (!d.Rederive(d.iota, d.nem)) return d.code;
  d.Record(9);
  cudaEventRecord(d.topo_done, d.topo);
  if (!d.SyncCheck(d.topo, "full topology step")) return d.code;
  d.times.topology_ms = d.Between(8);
  if (rederived) *rederived = d.nem;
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
  // Positions through pinned staging in chunks: the copy of chunk k overlaps the memcpy of k+1.
  const size_t total = 3 * size_t(d.m.N) * sizeof(float), chunk = size_t(4) << 20;
  for (size_t o = 0; o < total; o += chunk) {
    const size_t b = std::min(chunk, total - o);
    std::memcpy(reinterpret_cast<char*>(d.h_x) + o, reinterpret_cast<const char*>(x) + o, b);
    cudaMemcpyAsync(reinterpret_cast<char*>(d.x) + o, reinterpret_cast<const char*>(d.h_x) + o, b,
                    cudaMemcpyHostToDevice, d.xfer);
  }
  if (nb > 0) {
    if (!d.GrowList(d.d_blist, d.h_blist, d.blist_cap, nb, "break deltas (bonds)")) return d.code;
    std::memcpy(d.h_blist, bonds, size_t(nb) * sizeof(int32_t));
    cudaMemcpyAsync(d.d_blist, d.h_blist, size_t(nb) * sizeof(int32_t), cudaMemcpyHostToDevice, d.xfer);
    KSetFlags<<<Grid(nb), kBlock, 0, d.xfer>>>(d.bond_broken, d.d_blist, nb);
  }
  d.Record(1);
  cudaEventRecord(d.staged, d.xfer);
  return d.Check("upload") ? kOk : d.code;
}

int Session::FitRotations(int method) {
  Impl& d = *d_;
  d.Record(2);
  const int32_t N = d.m.N;
  if (method == 0)
    KFitParticle<<<Grid(N), kBlock, 0, d.xfer>>>(N, d.bond_off, d.bond_nbr, d.bond_id, d.bond_broken, d.Xr, d.x, d.rot);
  else
    KIdentity<<<Grid(N), kBlock, 0, d.xfer>>>(N, d.rot);
  d.anchor_now = d.x;  // both methods anchor each particle's transform at its position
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
  d.Record(3);
  // rot and anchor are the caller's (pageable) memory: done with them before returning
  if (!d.SyncCheck(d.xfer, "transforms")) return d.code;
  return kOk;
}

int Session::TransformVertices() {
  Impl& d = *d_;
  cudaStreamWaitEvent(d.xfer, d.topo_done, 0);  // the vertex table is the topology step's
  d.Record(4);
  if (d.V)
    KTransform<<<Grid(d.V), kBlock, 0, d.xfer>>>(d.V, d.va.owner, d.va.offset, d.va.normal, d.rot, d.anchor_now,
                                                d.va.pos, d.va.nrm);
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
  auto get = [&](void* h, const void* dv, size_t b) {
    if (h && b) cudaMemcpyAsync(h, dv, b, cudaMemcpyDeviceToHost, d.topo);
  };
  get(indices, d.tri, 3 * size_t(d.Ttri) * sizeof(uint32_t));
  get(interior, d.tri_int, size_t(d.Ttri));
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
int64_t Session::num_triangles() const { return d_->Ttri; }
uint64_t Session::version() const { return d_->version; }
size_t Session::DeviceBytes() const { return d_->bytes; }
const StepTimes& Session::times() const { return d_->times; }
const std::string& Session::error() const { return d_->err; }

}  // namespace shardmesh::cuda
