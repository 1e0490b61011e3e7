// shardmesh: the CUDA topology and transform steps of one session (CudaSession.h).
// Kernel bodies are the CPU's: EmitImpl.h (emission, key owner and rest point), TableImpl.h
// (face topologies, packed case table), TransformImpl.h (rotations, vertex transform).
#include "core/extract/CudaSession.h"

#include "core/cases/TableImpl.h"
#include "core/extract/EmitImpl.h"
#include "core/extract/TransformImpl.h"

#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_scan.cuh>
#include <cub/device/device_select.cuh>
#include <cuda_runtime.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

namespace shardmesh::cuda {
namespace {

constexpr int kBlock = 256;
inline unsigned Grid(int64_t n) { return unsigned(std::max<int64_t>(1, (n + kBlock - 1) / kBlock)); }

// ---- kernels -------------------------------------------------------------------------------

__global__ void KSetFlags(uint8_t* flags, const int32_t* idx, int64_t n) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) flags[idx[i]] = 1;
}
__global__ void KIota(int32_t* out, int64_t n) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) out[i] = int32_t(i);
}
// Emitters on the new edges (CSR edge -> emitters) get a flag.
__global__ void KFlagEmitters(const int32_t* edges, int64_t n, const int32_t* off, const int32_t* em, uint8_t* flag) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i >= n) return;
  const int32_t e = edges[i];
  for (int32_t k = off[e]; k < off[e + 1]; ++k) flag[em[k]] = 1;
}
__global__ void KClearFlags(uint8_t* flag, const int32_t* idx, int64_t n) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) flag[idx[i]] = 0;
}
__global__ void KPatterns(EmitMesh m, uint8_t* tet_pattern, const int32_t* changed, int64_t n) {
  const int64_t c = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (c >= n) return;
  const int32_t em = changed[c];
  if (em >= m.num_boundary_faces) {
    const int32_t t = em - m.num_boundary_faces;
    tet_pattern[t] = TetPatternOf(t, m.tet_edges, m.edge_broken);
  }
}
__global__ void KCounts(EmitMesh m, const int32_t* changed, int64_t n, int64_t* cnt) {
  const int64_t c = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (c < n) cnt[c] = EmitterCount(m, changed[c]);
}
__global__ void KEmit(EmitMesh m, const int32_t* changed, int64_t n, const int64_t* off, int64_t* keys, uint8_t* interior) {
  const int64_t c = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (c < n) EmitEmitter(m, changed[c], keys + 3 * off[c], interior + off[c]);
}
__global__ void KFlagNew(const int64_t* keys, int64_t n, const int32_t* key_to_vid, uint8_t* flag) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) flag[i] = key_to_vid[keys[i]] < 0 ? 1 : 0;
}
struct VertexArrays {
  int64_t* key;
  int32_t* owner;
  float *offset, *rest, *normal, *pos, *nrm;
  double* rest_d;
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
}
__global__ void KScatterCounts(const int32_t* changed, int64_t n, const int64_t* ch_off, uint8_t* emit_cnt, int32_t* chidx) {
  const int64_t c = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (c >= n) return;
  emit_cnt[changed[c]] = uint8_t(ch_off[c + 1] - ch_off[c]);
  chidx[changed[c]] = int32_t(c);
}
__global__ void KResetChidx(const int32_t* changed, int64_t n, int32_t* chidx) {
  const int64_t c = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (c < n) chidx[changed[c]] = -1;
}
__global__ void KWiden(const uint8_t* cnt, int64_t n, int64_t* out) {
  const int64_t i = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (i < n) out[i] = cnt[i];
}
__global__ void KWriteTris(int64_t nem, const int64_t* old_off, const int64_t* new_off, const int32_t* chidx,
                           const int64_t* ch_off, const int64_t* ch_keys, const uint8_t* ch_int,
                           const int32_t* key_to_vid, const uint32_t* old_tri, const uint8_t* old_int,
                           uint32_t* new_tri, uint8_t* new_int) {
  const int64_t e = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (e >= nem) return;
  const int64_t n0 = new_off[e], n1 = new_off[e + 1];
  if (n1 == n0) return;
  const int32_t c = chidx[e];
  if (c < 0) {
    const int64_t o0 = old_off[e];
    for (int64_t k = 0; k < n1 - n0; ++k) {
      for (int j = 0; j < 3; ++j) new_tri[3 * (n0 + k) + j] = old_tri[3 * (o0 + k) + j];
      new_int[n0 + k] = old_int[o0 + k];
    }
  } else {
    const int64_t s0 = ch_off[c];
    for (int64_t k = 0; k < n1 - n0; ++k) {
      for (int j = 0; j < 3; ++j) new_tri[3 * (n0 + k) + j] = uint32_t(key_to_vid[ch_keys[3 * (s0 + k) + j]]);
      new_int[n0 + k] = ch_int[s0 + k];
    }
  }
}
__global__ void KNormalAcc(const uint32_t* tri, int64_t nt, const double* rest, double* acc) {
  const int64_t t = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (t >= nt) return;
  const uint32_t a = tri[3 * t], b = tri[3 * t + 1], c = tri[3 * t + 2];
  const Vec3d pa{rest[3 * a], rest[3 * a + 1], rest[3 * a + 2]};
  const Vec3d pb{rest[3 * b], rest[3 * b + 1], rest[3 * b + 2]};
  const Vec3d pc{rest[3 * c], rest[3 * c + 1], rest[3 * c + 2]};
  const Vec3d n = Cross(pb - pa, pc - pa);
  const double area = Norm(n);
  const uint32_t vs[3] = {a, b, c};
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) atomicAdd(&acc[5 * size_t(vs[i]) + k], n[k]);
    atomicAdd(&acc[5 * size_t(vs[i]) + 3], area);
    atomicAdd(&acc[5 * size_t(vs[i]) + 4], 1.0);
  }
}
__global__ void KNormalFinish(const double* acc, int64_t nv, float* normal) {
  const int64_t v = blockIdx.x * int64_t(blockDim.x) + threadIdx.x;
  if (v >= nv) return;
  FinishRestNormal(&acc[5 * v], acc[5 * v + 3], int64_t(acc[5 * v + 4]), &normal[3 * v]);
}
__global__ void KFitParticle(int32_t N, const int32_t* off, const int32_t* nbr, const int32_t* bid, const uint8_t* br,
                             const double* X, const float* x, Quatf* rot) {
  const int32_t i = int32_t(blockIdx.x * blockDim.x + threadIdx.x);
  if (i < N) rot[i] = FitParticleRotation(i, off, nbr, bid, br, X, x, rot[i]);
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

int BitsFor(int64_t n) {  // bits needed for keys in [0, n)
  int b = 1;
  while (b < 63 && (int64_t(1) << b) < n) ++b;
  return b;
}

}  // namespace

// ---- session state ---------------------------------------------------------------------------

struct Session::Impl {
  MeshArrays m;
  KeySpace ks{};
  int64_t nem = 0;
  size_t max_bytes = 0, bytes = 0;
  int code = kOk;
  std::string err;
  cudaStream_t stream = nullptr;
  cudaEvent_t ev[6] = {};
  StepTimes times;
  uint64_t version = 0;
  int64_t V = 0, vcap = 0, Ttri = 0;

  // mesh
  double* X = nullptr;
  int32_t *tets = nullptr, *tet_edges = nullptr, *tet_faces = nullptr, *edges = nullptr, *faces = nullptr,
          *face_tets = nullptr, *bfaces = nullptr, *bond_off = nullptr, *bond_nbr = nullptr, *bond_id = nullptr,
          *edge_em_off = nullptr, *edge_em = nullptr, *iota = nullptr;
  float* cut_t = nullptr;
  PackedTable* table = nullptr;
  // state
  uint8_t *edge_broken = nullptr, *tet_pattern = nullptr, *bond_broken = nullptr, *em_flag = nullptr,
          *emit_cnt = nullptr;
  int32_t *key_to_vid = nullptr, *chidx = nullptr;
  Quatf* rot = nullptr;
  float *x = nullptr, *anchor = nullptr;
  VertexArrays va{};
  int64_t *emit_off = nullptr, *new_off = nullptr;
  uint32_t* tri = nullptr;   // = t_tri.p
  uint8_t* tri_int = nullptr;  // = t_trint.p
  // per-frame uploads (device) and pinned host staging
  int32_t *d_list = nullptr, *h_list = nullptr;
  int64_t list_cap = 0;
  float* h_x = nullptr;
  float *h_pos = nullptr, *h_nrm = nullptr;
  int64_t hv_cap = 0;
  int64_t* h_scalar = nullptr;  // pinned, 4 values
  // temporaries (grown on demand)
  struct Tmp {
    void* p = nullptr;
    size_t bytes = 0;
  } t_changed, t_choff, t_keys, t_int, t_flag, t_cand, t_sorted, t_fresh, t_nsel, t_cub, t_acc, t_tri, t_trint, t_tri2, t_int2;

  // -- memory --
  bool Fail(cudaError_t c, const char* what) {
    if (code != kOk) return false;
    code = c == cudaErrorMemoryAllocation ? kResourceExhausted : kInternal;
    err = std::string("cuda: ") + what + ": " + cudaGetErrorString(c);
    cudaGetLastError();
    return false;
  }
  bool SyncCheck(const char* what) {
    const cudaError_t c = cudaStreamSynchronize(stream);
    return c == cudaSuccess ? Check(what) : Fail(c, what);
  }
  bool Check(const char* what) {
    const cudaError_t c = cudaGetLastError();
    return c == cudaSuccess ? true : Fail(c, what);
  }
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
  bool Need(Tmp& t, size_t b, const char* what) {
    if (t.bytes >= b && t.p) return true;
    if (t.p) {
      cudaFree(t.p);
      bytes -= t.bytes;
      t.p = nullptr;
      t.bytes = 0;
    }
    const size_t nb = std::max<size_t>(b + b / 4, 256);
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
    const int64_t cap = std::max<int64_t>(need, vcap + vcap / 2 + 1024);
    VertexArrays n{};
    if (!Alloc(n.key, cap, "vertex keys") || !Alloc(n.owner, cap, "vertex owners") ||
        !Alloc(n.offset, 3 * cap, "vertex offsets") || !Alloc(n.rest, 3 * cap, "vertex rest points") ||
        !Alloc(n.normal, 3 * cap, "vertex rest normals") || !Alloc(n.pos, 3 * cap, "vertex positions") ||
        !Alloc(n.nrm, 3 * cap, "vertex normals") || !Alloc(n.rest_d, 3 * cap, "vertex rest points (double)")) {
      Free(n.key, cap); Free(n.owner, cap); Free(n.offset, 3 * cap); Free(n.rest, 3 * cap); Free(n.normal, 3 * cap);
      Free(n.pos, 3 * cap); Free(n.nrm, 3 * cap); Free(n.rest_d, 3 * cap);
      return false;
    }
    if (V) {
      cudaMemcpyAsync(n.key, va.key, V * sizeof(int64_t), cudaMemcpyDeviceToDevice, stream);
      cudaMemcpyAsync(n.owner, va.owner, V * sizeof(int32_t), cudaMemcpyDeviceToDevice, stream);
      cudaMemcpyAsync(n.offset, va.offset, 3 * V * sizeof(float), cudaMemcpyDeviceToDevice, stream);
      cudaMemcpyAsync(n.rest, va.rest, 3 * V * sizeof(float), cudaMemcpyDeviceToDevice, stream);
      cudaMemcpyAsync(n.normal, va.normal, 3 * V * sizeof(float), cudaMemcpyDeviceToDevice, stream);
      cudaMemcpyAsync(n.rest_d, va.rest_d, 3 * V * sizeof(double), cudaMemcpyDeviceToDevice, stream);
      if (!SyncCheck("vertex growth copy")) return false;
    }
    Free(va.key, vcap); Free(va.owner, vcap); Free(va.offset, 3 * vcap); Free(va.rest, 3 * vcap);
    Free(va.normal, 3 * vcap); Free(va.pos, 3 * vcap); Free(va.nrm, 3 * vcap); Free(va.rest_d, 3 * vcap);
    va = n;
    vcap = cap;
    return true;
  }
  bool GrowList(int64_t n) {
    if (n <= list_cap) return true;
    const int64_t cap = std::max<int64_t>(n, 2 * list_cap + 1024);
    Free(d_list, list_cap);
    if (h_list) cudaFreeHost(h_list);
    h_list = nullptr;
    list_cap = 0;
    if (!Alloc(d_list, cap, "break deltas")) return false;
    if (cudaMallocHost(&h_list, cap * sizeof(int32_t)) != cudaSuccess) return Fail(cudaErrorMemoryAllocation, "pinned break deltas");
    list_cap = cap;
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

  bool ReadScalar(const int64_t* d, int64_t* h) {
    cudaMemcpyAsync(h_scalar, d, sizeof(int64_t), cudaMemcpyDeviceToHost, stream);
    if (!SyncCheck("reading a count")) return false;
    *h = *h_scalar;
    return true;
  }
  bool ReadInt(const int* d, int64_t* h) {
    cudaMemcpyAsync(h_scalar, d, sizeof(int), cudaMemcpyDeviceToHost, stream);
    if (!SyncCheck("reading a count")) return false;
    int v;
    std::memcpy(&v, h_scalar, sizeof(int));
    *h = v;
    return true;
  }
  bool CubTemp(size_t b) { return Need(t_cub, b, "CUB temporary storage"); }

  // Scan: out[0] = 0, out[1..n] = inclusive sum of in[0..n-1].
  bool Scan(const int64_t* in, int64_t* out, int64_t n) {
    cudaMemsetAsync(out, 0, sizeof(int64_t), stream);
    if (n == 0) return true;
    size_t tb = 0;
    cub::DeviceScan::InclusiveSum(nullptr, tb, in, out + 1, n, stream);
    if (!CubTemp(tb)) return false;
    tb = t_cub.bytes;
    cub::DeviceScan::InclusiveSum(t_cub.p, tb, in, out + 1, n, stream);
    return Check("scan");
  }

  // The topology step over `changed` (device, nch ascending emitter ids).
  bool Rederive(const int32_t* changed, int64_t nch) {
    const EmitMesh em = View();
    KPatterns<<<Grid(nch), kBlock, 0, stream>>>(em, tet_pattern, changed, nch);
    // counts -> offsets
    if (!Need(t_int, size_t(nch) * sizeof(int64_t), "emitter counts")) return false;  // reused below as flags
    if (!Need(t_choff, size_t(nch + 1) * sizeof(int64_t), "emitter offsets")) return false;
    int64_t* cnt = P<int64_t>(t_int);
    KCounts<<<Grid(nch), kBlock, 0, stream>>>(em, changed, nch, cnt);
    if (!Check("counts") || !Scan(cnt, P<int64_t>(t_choff), nch)) return false;
    int64_t ntri = 0;
    if (!ReadScalar(P<int64_t>(t_choff) + nch, &ntri)) return false;
    const int64_t nk = 3 * ntri;
    // emit keys
    if (!Need(t_keys, size_t(std::max<int64_t>(nk, 1)) * sizeof(int64_t), "emitted keys") ||
        !Need(t_int, size_t(std::max<int64_t>(ntri, 1)), "emitted flags") ||
        !Need(t_flag, size_t(std::max<int64_t>(nk, 1)), "new-key flags") ||
        !Need(t_cand, size_t(std::max<int64_t>(nk, 1)) * sizeof(int64_t), "new keys") ||
        !Need(t_sorted, size_t(std::max<int64_t>(nk, 1)) * sizeof(int64_t), "sorted keys") ||
        !Need(t_fresh, size_t(std::max<int64_t>(nk, 1)) * sizeof(int64_t), "fresh keys") ||
        !Need(t_nsel, 2 * sizeof(int64_t), "selection count"))
      return false;
    KEmit<<<Grid(nch), kBlock, 0, stream>>>(em, changed, nch, P<int64_t>(t_choff), P<int64_t>(t_keys), P<uint8_t>(t_int));
    if (!Check("emit")) return false;
    // keys not yet mapped, sorted, unique
    int64_t nfresh = 0;
    if (nk > 0) {
      KFlagNew<<<Grid(nk), kBlock, 0, stream>>>(P<int64_t>(t_keys), nk, key_to_vid, P<uint8_t>(t_flag));
      size_t tb = 0;
      cub::DeviceSelect::Flagged(nullptr, tb, P<int64_t>(t_keys), P<uint8_t>(t_flag), P<int64_t>(t_cand),
                                 P<int>(t_nsel), nk, stream);
      if (!CubTemp(tb)) return false;
      tb = t_cub.bytes;
      cub::DeviceSelect::Flagged(t_cub.p, tb, P<int64_t>(t_keys), P<uint8_t>(t_flag), P<int64_t>(t_cand),
                                 P<int>(t_nsel), nk, stream);
      int64_t ncand = 0;
      if (!Check("select new keys") || !ReadInt(P<int>(t_nsel), &ncand)) return false;
      if (ncand > 0) {
        const int bits = BitsFor(ks.size());
        tb = 0;
        cub::DeviceRadixSort::SortKeys(nullptr, tb, P<uint64_t>(t_cand), P<uint64_t>(t_sorted), ncand, 0, bits, stream);
        if (!CubTemp(tb)) return false;
        tb = t_cub.bytes;
        cub::DeviceRadixSort::SortKeys(t_cub.p, tb, P<uint64_t>(t_cand), P<uint64_t>(t_sorted), ncand, 0, bits, stream);
        tb = 0;
        cub::DeviceSelect::Unique(nullptr, tb, P<int64_t>(t_sorted), P<int64_t>(t_fresh), P<int>(t_nsel), ncand, stream);
        if (!CubTemp(tb)) return false;
        tb = t_cub.bytes;
        cub::DeviceSelect::Unique(t_cub.p, tb, P<int64_t>(t_sorted), P<int64_t>(t_fresh), P<int>(t_nsel), ncand, stream);
        if (!Check("sort + unique new keys") || !ReadInt(P<int>(t_nsel), &nfresh)) return false;
      }
    }
    if (nfresh > 0 && !AppendDevice(P<int64_t>(t_fresh), nfresh)) return false;
    // new per-emitter offsets
    KScatterCounts<<<Grid(nch), kBlock, 0, stream>>>(changed, nch, P<int64_t>(t_choff), emit_cnt, chidx);
    if (!Need(t_acc, size_t(std::max<int64_t>(nem, 1)) * sizeof(int64_t), "emitter counts (all)")) return false;
    KWiden<<<Grid(nem), kBlock, 0, stream>>>(emit_cnt, nem, P<int64_t>(t_acc));
    if (!Check("offsets") || !Scan(P<int64_t>(t_acc), new_off, nem)) return false;
    int64_t T2 = 0;
    if (!ReadScalar(new_off + nem, &T2)) return false;
    if (!Need(t_tri2, size_t(std::max<int64_t>(3 * T2, 1)) * sizeof(uint32_t), "triangles") ||
        !Need(t_int2, size_t(std::max<int64_t>(T2, 1)), "triangle flags"))
      return false;
    KWriteTris<<<Grid(nem), kBlock, 0, stream>>>(nem, emit_off, new_off, chidx, P<int64_t>(t_choff), P<int64_t>(t_keys),
                                                 P<uint8_t>(t_int), key_to_vid, tri, tri_int, P<uint32_t>(t_tri2),
                                                 P<uint8_t>(t_int2));
    KResetChidx<<<Grid(nch), kBlock, 0, stream>>>(changed, nch, chidx);
    if (!Check("write triangles")) return false;
    // swap in: the temporaries become the triangle arrays and vice versa
    std::swap(emit_off, new_off);
    std::swap(t_tri, t_tri2);
    std::swap(t_trint, t_int2);
    tri = P<uint32_t>(t_tri);
    tri_int = P<uint8_t>(t_trint);
    Ttri = T2;
    if (!RestNormals()) return false;
    ++version;
    return true;
  }

  bool AppendDevice(const int64_t* fresh, int64_t n) {
    if (!GrowVertices(V + n)) return false;
    const double* b = m.interior_bary;
    KAppend<<<Grid(n), kBlock, 0, stream>>>(fresh, n, V, ks, X, tets, edges, faces, cut_t, b[0], b[1], b[2], b[3],
                                            key_to_vid, va);
    if (!Check("append vertices")) return false;
    V += n;
    return true;
  }

  bool RestNormals() {
    if (V == 0) return true;
    if (!Need(t_acc, size_t(5 * V) * sizeof(double), "normal sums")) return false;
    cudaMemsetAsync(t_acc.p, 0, size_t(5 * V) * sizeof(double), stream);
    if (Ttri) KNormalAcc<<<Grid(Ttri), kBlock, 0, stream>>>(tri, Ttri, va.rest_d, P<double>(t_acc));
    KNormalFinish<<<Grid(V), kBlock, 0, stream>>>(P<double>(t_acc), V, va.normal);
    return Check("rest normals");
  }

  void Record(int i) { cudaEventRecord(ev[i], stream); }
  double Between(int a, int b) {
    float ms = 0;
    cudaEventElapsedTime(&ms, ev[a], ev[b]);
    return ms;
  }

  void Release() {
    if (stream) cudaStreamSynchronize(stream);
    for (Tmp* t : {&t_changed, &t_choff, &t_keys, &t_int, &t_flag, &t_cand, &t_sorted, &t_fresh, &t_nsel, &t_cub, &t_acc,
                   &t_tri, &t_trint, &t_tri2, &t_int2})
      if (t->p) cudaFree(t->p);
    for (void* p : {(void*)X, (void*)tets, (void*)tet_edges, (void*)tet_faces, (void*)edges, (void*)faces,
                    (void*)face_tets, (void*)bfaces, (void*)bond_off, (void*)bond_nbr, (void*)bond_id,
                    (void*)edge_em_off, (void*)edge_em, (void*)iota, (void*)cut_t, (void*)table, (void*)edge_broken,
                    (void*)tet_pattern, (void*)bond_broken, (void*)em_flag, (void*)emit_cnt, (void*)key_to_vid,
                    (void*)chidx, (void*)rot, (void*)x, (void*)anchor, (void*)emit_off, (void*)new_off, (void*)d_list, (void*)va.key, (void*)va.owner, (void*)va.offset, (void*)va.rest,
                    (void*)va.normal, (void*)va.pos, (void*)va.nrm, (void*)va.rest_d})
      if (p) cudaFree(p);
    for (void* p : {(void*)h_list, (void*)h_x, (void*)h_pos, (void*)h_nrm, (void*)h_scalar})
      if (p) cudaFreeHost(p);
    for (cudaEvent_t& e : ev)
      if (e) cudaEventDestroy(e);
    if (stream) cudaStreamDestroy(stream);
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
  if (cudaStreamCreateWithFlags(&d->stream, cudaStreamNonBlocking) != cudaSuccess) {
    d->Fail(cudaGetLastError(), "stream");
    return fail();
  }
  for (cudaEvent_t& e : d->ev)
    if (cudaEventCreate(&e) != cudaSuccess) {
      d->Fail(cudaGetLastError(), "events");
      return fail();
    }
  const size_t N = size_t(m.N), T = size_t(m.T), E = size_t(m.E), F = size_t(m.F), A = size_t(m.bond_off[m.N]);
  const size_t nem = size_t(d->nem);
  bool ok = d->Upload(d->X, m.X, 3 * N, "rest positions") && d->Upload(d->tets, m.tets, 4 * T, "tets") &&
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
            d->Alloc(d->em_flag, nem, "emitter flags") && d->Alloc(d->emit_cnt, nem, "emitter counts") &&
            d->Alloc(d->key_to_vid, size_t(d->ks.size()), "key -> vertex id map") &&
            d->Alloc(d->chidx, nem, "changed-emitter index") && d->Alloc(d->rot, N, "rotations") &&
            d->Alloc(d->x, 3 * N, "positions") && d->Alloc(d->anchor, 3 * N, "anchors") &&
            d->Alloc(d->emit_off, nem + 1, "emitter offsets") && d->Alloc(d->new_off, nem + 1, "emitter offsets (next)") &&
            d->Need(d->t_tri, 3 * sizeof(uint32_t), "triangles") && d->Need(d->t_trint, 1, "triangle flags");
  if (!ok) return fail();
  d->tri = d->P<uint32_t>(d->t_tri);
  d->tri_int = d->P<uint8_t>(d->t_trint);
  if (cudaMallocHost(&d->h_x, 3 * N * sizeof(float) + 16) != cudaSuccess ||
      cudaMallocHost(&d->h_scalar, 4 * sizeof(int64_t)) != cudaSuccess) {
    d->Fail(cudaErrorMemoryAllocation, "pinned host buffers");
    return fail();
  }
  cudaStream_t s = d->stream;
  cudaMemsetAsync(d->edge_broken, 0, E, s);
  cudaMemsetAsync(d->tet_pattern, 0, T, s);
  cudaMemsetAsync(d->bond_broken, 0, size_t(m.B), s);
  cudaMemsetAsync(d->em_flag, 0, nem, s);
  cudaMemsetAsync(d->emit_cnt, 0, nem, s);
  cudaMemsetAsync(d->key_to_vid, 0xff, size_t(d->ks.size()) * sizeof(int32_t), s);  // -1
  cudaMemsetAsync(d->chidx, 0xff, nem * sizeof(int32_t), s);
  cudaMemsetAsync(d->emit_off, 0, (nem + 1) * sizeof(int64_t), s);
  KIota<<<Grid(int64_t(nem)), kBlock, 0, s>>>(d->iota, int64_t(nem));
  KIdentity<<<Grid(m.N), kBlock, 0, s>>>(m.N, d->rot);
  if (!d->Check("initialisation")) return fail();
  // The first derivation: every boundary face (the intact surface), as the CPU does.
  if (m.NBF > 0 && !d->Rederive(d->iota, m.NBF)) return fail();
  if (!d->SyncCheck("initial topology")) return fail();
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
  if (n == 0) return kOk;
  d.Record(0);
  if (!d.GrowList(n)) return d.code;
  std::memcpy(d.h_list, edges, size_t(n) * sizeof(int32_t));
  cudaMemcpyAsync(d.d_list, d.h_list, size_t(n) * sizeof(int32_t), cudaMemcpyHostToDevice, d.stream);
  KSetFlags<<<Grid(n), kBlock, 0, d.stream>>>(d.edge_broken, d.d_list, n);
  KFlagEmitters<<<Grid(n), kBlock, 0, d.stream>>>(d.d_list, n, d.edge_em_off, d.edge_em, d.em_flag);
  if (!d.Need(d.t_changed, size_t(d.nem) * sizeof(int32_t), "changed emitters") ||
      !d.Need(d.t_nsel, 2 * sizeof(int64_t), "selection count"))
    return d.code;
  size_t tb = 0;
  cub::DeviceSelect::Flagged(nullptr, tb, d.iota, d.em_flag, d.P<int32_t>(d.t_changed), d.P<int>(d.t_nsel), d.nem, d.stream);
  if (!d.CubTemp(tb)) return d.code;
  tb = d.t_cub.bytes;
  cub::DeviceSelect::Flagged(d.t_cub.p, tb, d.iota, d.em_flag, d.P<int32_t>(d.t_changed), d.P<int>(d.t_nsel), d.nem,
                             d.stream);
  int64_t nch = 0;
  if (!d.Check("changed emitters") || !d.ReadInt(d.P<int>(d.t_nsel), &nch)) return d.code;
  KClearFlags<<<Grid(nch), kBlock, 0, d.stream>>>(d.em_flag, d.P<int32_t>(d.t_changed), nch);
  if (nch > 0 && !d.Rederive(d.P<int32_t>(d.t_changed), nch)) return d.code;
  d.Record(1);
  if (!d.SyncCheck("topology step")) return d.code;
  d.times.topology_ms = d.Between(0, 1);
  if (rederived) *rederived = nch;
  return kOk;
}

int Session::RederiveAll(int64_t* rederived) {
  Impl& d = *d_;
  d.Record(0);
  if (!d.Rederive(d.iota, d.nem)) return d.code;
  d.Record(1);
  if (!d.SyncCheck("full topology step")) return d.code;
  d.times.topology_ms = d.Between(0, 1);
  if (rederived) *rederived = d.nem;
  return kOk;
}

int Session::AppendKeys(const int64_t* keys, int64_t n) {
  Impl& d = *d_;
  if (n == 0) return kOk;
  if (!d.Need(d.t_fresh, size_t(n) * sizeof(int64_t), "restored keys")) return d.code;
  const cudaError_t c = cudaMemcpy(d.t_fresh.p, keys, size_t(n) * sizeof(int64_t), cudaMemcpyHostToDevice);
  if (c != cudaSuccess) {
    d.Fail(c, "restored keys");
    return d.code;
  }
  if (!d.AppendDevice(d.P<int64_t>(d.t_fresh), n) || !d.RestNormals()) return d.code;
  if (!d.SyncCheck("restored keys")) return d.code;
  return kOk;
}

int Session::Upload(const float* x, const int32_t* bonds, int64_t nb) {
  Impl& d = *d_;
  d.Record(0);
  std::memcpy(d.h_x, x, 3 * size_t(d.m.N) * sizeof(float));
  cudaMemcpyAsync(d.x, d.h_x, 3 * size_t(d.m.N) * sizeof(float), cudaMemcpyHostToDevice, d.stream);
  if (nb > 0) {
    if (!d.GrowList(nb)) return d.code;
    std::memcpy(d.h_list, bonds, size_t(nb) * sizeof(int32_t));
    cudaMemcpyAsync(d.d_list, d.h_list, size_t(nb) * sizeof(int32_t), cudaMemcpyHostToDevice, d.stream);
    KSetFlags<<<Grid(nb), kBlock, 0, d.stream>>>(d.bond_broken, d.d_list, nb);
  }
  d.Record(1);
  // The pinned staging buffers are reused by the next call: wait for the copies.
  if (!d.SyncCheck("upload")) return d.code;
  d.times.upload_ms = d.Between(0, 1);
  return kOk;
}

int Session::FitRotations(int method) {
  Impl& d = *d_;
  d.Record(2);
  const int32_t N = d.m.N;
  if (method == 0)
    KFitParticle<<<Grid(N), kBlock, 0, d.stream>>>(N, d.bond_off, d.bond_nbr, d.bond_id, d.bond_broken, d.X, d.x, d.rot);
  else
    KIdentity<<<Grid(N), kBlock, 0, d.stream>>>(N, d.rot);
  cudaMemcpyAsync(d.anchor, d.x, 3 * size_t(N) * sizeof(float), cudaMemcpyDeviceToDevice, d.stream);
  d.Record(3);
  return d.Check("rotations") ? kOk : d.code;
}

int Session::SetTransforms(const Quatf* rot, const float* anchor) {
  Impl& d = *d_;
  d.Record(2);
  const size_t N = size_t(d.m.N);
  cudaMemcpyAsync(d.rot, rot, N * sizeof(Quatf), cudaMemcpyHostToDevice, d.stream);
  cudaMemcpyAsync(d.anchor, anchor, 3 * N * sizeof(float), cudaMemcpyHostToDevice, d.stream);
  d.Record(3);
  if (!d.SyncCheck("transforms")) return d.code;
  return kOk;
}

int Session::TransformVertices() {
  Impl& d = *d_;
  d.Record(4);
  if (d.V) KTransform<<<Grid(d.V), kBlock, 0, d.stream>>>(d.V, d.va.owner, d.va.offset, d.va.normal, d.rot, d.anchor, d.va.pos, d.va.nrm);
  d.Record(5);
  if (!d.SyncCheck("vertex positions")) return d.code;
  d.times.rotations_ms = d.Between(2, 3);
  d.times.positions_ms = d.Between(4, 5);
  return kOk;
}

int Session::DownloadFrame(float* pos, float* nrm) {
  Impl& d = *d_;
  if (d.V > d.hv_cap) {
    if (d.h_pos) cudaFreeHost(d.h_pos);
    if (d.h_nrm) cudaFreeHost(d.h_nrm);
    d.h_pos = d.h_nrm = nullptr;
    d.hv_cap = 0;
    const int64_t cap = d.V + d.V / 4;
    if (cudaMallocHost(&d.h_pos, 3 * size_t(cap) * sizeof(float)) != cudaSuccess ||
        cudaMallocHost(&d.h_nrm, 3 * size_t(cap) * sizeof(float)) != cudaSuccess) {
      d.Fail(cudaErrorMemoryAllocation, "pinned output buffers");
      return d.code;
    }
    d.hv_cap = cap;
  }
  d.Record(0);
  const size_t b = 3 * size_t(d.V) * sizeof(float);
  if (b) {
    cudaMemcpyAsync(d.h_pos, d.va.pos, b, cudaMemcpyDeviceToHost, d.stream);
    cudaMemcpyAsync(d.h_nrm, d.va.nrm, b, cudaMemcpyDeviceToHost, d.stream);
  }
  d.Record(1);
  if (!d.SyncCheck("download")) return d.code;
  if (b) {
    std::memcpy(pos, d.h_pos, b);
    std::memcpy(nrm, d.h_nrm, b);
  }
  d.times.download_ms = d.Between(0, 1);
  return kOk;
}

int Session::DownloadTopology(uint32_t* indices, uint8_t* interior, int32_t* owner, float* rest, int64_t* keys) {
  Impl& d = *d_;
  cudaStreamSynchronize(d.stream);
  cudaError_t c = cudaSuccess;
  auto get = [&](void* h, const void* dv, size_t b) {
    if (h && b && c == cudaSuccess) c = cudaMemcpy(h, dv, b, cudaMemcpyDeviceToHost);
  };
  get(indices, d.tri, 3 * size_t(d.Ttri) * sizeof(uint32_t));
  get(interior, d.tri_int, size_t(d.Ttri));
  get(owner, d.va.owner, size_t(d.V) * sizeof(int32_t));
  get(rest, d.va.rest, 3 * size_t(d.V) * sizeof(float));
  get(keys, d.va.key, size_t(d.V) * sizeof(int64_t));
  if (c != cudaSuccess) {
    d.Fail(c, "topology download");
    return d.code;
  }
  return kOk;
}

int Session::DownloadRotations(Quatf* rot) {
  Impl& d = *d_;
  const cudaError_t c = cudaMemcpy(rot, d.rot, size_t(d.m.N) * sizeof(Quatf), cudaMemcpyDeviceToHost);
  if (c != cudaSuccess) {
    d.Fail(c, "rotation download");
    return d.code;
  }
  return kOk;
}

int Session::Sync() {
  Impl& d = *d_;
  if (!d.SyncCheck("sync")) return d.code;
  return kOk;
}

int64_t Session::num_vertices() const { return d_->V; }
int64_t Session::num_triangles() const { return d_->Ttri; }
uint64_t Session::version() const { return d_->version; }
size_t Session::DeviceBytes() const { return d_->bytes; }
const StepTimes& Session::times() const { return d_->times; }
const std::string& Session::error() const { return d_->err; }

}  // namespace shardmesh::cuda
