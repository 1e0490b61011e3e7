// shardmesh: the CUDA side of one extraction session, behind a plain C++ interface.
//
// This header includes nothing heavy (no absl, spdlog, CGAL, gRPC, protobuf): it is what the
// .cu translation unit (CudaSession.cu) and host code (ExtractorCUDA.cpp, the benchmark) share.
// Errors come back as a code (kOk, kResourceExhausted, kInternal) with a message; the
// Status-returning wrapper is ExtractorCUDA (ExtractorCUDA.h).
//
// Device-resident state (docs/design.md): the rest mesh arrays, the broken flags of bonds and
// mesh edges, tet patterns, per-particle rotations (Quatf), the key -> vertex id map, the
// vertex table (key, owner, rest offset, rest point, rest normal and its running sums) and the
// triangles with each one's emitter. Per frame only positions and break deltas go up and only
// the frame's output comes down.
//
// Two streams: `topo` (topology step, topology download) and `xfer` (positions upload,
// rotations, vertex positions, frame download). Upload, FitRotations / SetTransforms,
// TransformVertices, DownloadFrame and DownloadTopology(async) only enqueue; BreakEdges runs
// the topology step (the host waits for its counts) while `xfer` works; TransformVertices
// waits on the device for the topology. Sync() ends a frame. Host buffers handed to the
// downloads are best page-locked (RegisterHost): then the copies run asynchronously.
//
// Topology step on the device, the same numbering as the CPU Topology (design.md). Each emitter
// (boundary face, then tet) owns a run of triangles in a pool (start and count per emitter):
//   new edges marked; the emitters on them join a changed list once each (atomic flags)
//   -> per changed emitter: pattern, count, its old run kept aside, a new run allocated at the
//      pool's top (one atomic allocation a block; unchanged runs never move)
//   -> emit keys (EmitImpl.h, the CPU's body); keys not yet mapped claimed once each (atomic
//      CAS on the key map), marked in a bitmap over the key space and counted in their chunk
//      of 1024 keys -> one read of the step's counters (the host round trip)
//   -> new keys numbered in ascending key order by their rank: a CUB exclusive scan of the
//      chunk counts, plus the bitmap's bits before the key's in its own chunk (KAppendRanked)
//      -> the new runs as ids
//   -> rest normals: running fixed-point sums (the old runs' triangles out, the new ones in; a
//      full recompute when many emitters change, as on the CPU). Integer atomics add exactly,
//      so the sums, and the rest normals, are the CPU's bit for bit (TopologyImpl.h).
// Work follows the changed emitters. The runs are in the documented order only after a
// compaction (a gather of every run in emitter order into the other pool: O(emitters +
// triangles)), which DownloadTopology and Order() do first when a step has left them out of
// order, and a step does when the pool's top runs out of room. A full re-derive (RederiveAll)
// writes every run in emitter order (a scan of the counts) into the other pool: no compaction.
#pragma once

#include "core/common/CudaError.h"

#include <cstddef>
#include <cstdint>
#include <string>

namespace shardmesh {
struct PackedTable;
struct Quatf;
namespace cuda {


/// Host views of a finalized RestMesh plus what the topology step needs (flattened, row-major;
/// N particles, T tets, E edges, F faces, B bonds, NBF boundary faces, A = bond_off[N]).
struct MeshArrays {
  int32_t N = 0, T = 0, E = 0, F = 0, B = 0, NBF = 0;
  const double* X = nullptr;            ///< N x 3
  const float* rest_rows = nullptr;     ///< N x 4: RestRows (the per-particle fit's rest positions)
  const int32_t* tets = nullptr;        ///< T x 4
  const int32_t* tet_edges = nullptr;   ///< T x 6
  const int32_t* tet_faces = nullptr;   ///< T x 4
  const int32_t* edges = nullptr;       ///< E x 2
  const int32_t* faces = nullptr;       ///< F x 3
  const int32_t* face_tets = nullptr;   ///< F x 2
  const int32_t* boundary_faces = nullptr;  ///< NBF, ascending
  const int32_t* bond_off = nullptr;    ///< N + 1
  const int32_t* bond_nbr = nullptr;    ///< A
  const int32_t* bond_id = nullptr;     ///< A
  const int32_t* edge_em_off = nullptr; ///< E + 1: emitters (boundary faces, tets) on each edge, CSR
  const int32_t* edge_em = nullptr;     ///< edge_em_off[E]
  const float* cut_t = nullptr;         ///< E, or null for 1/2
  double interior_bary[4] = {0.25, 0.25, 0.25, 0.25};  ///< InteriorPointBary(0)
  int f3set = 1;                        ///< F3Set value
  int normal_exp = 40;                  ///< MeshNormalExponent: the rest-normal sums' fixed point
  const PackedTable* table = nullptr;
};

/// Device milliseconds of the last steps (CUDA events).
struct StepTimes {
  double upload_ms = 0, topology_ms = 0, rotations_ms = 0, positions_ms = 0, download_ms = 0;
  double topology_download_ms = 0;  ///< indices, flags and new vertices' owner and rest point
  double order_ms = 0;              ///< the last Order(): the triangles into the documented order
};

class Session {
 public:
  /// Uploads the mesh. `max_bytes` bounds the session's device memory (0 = no bound).
  /// Returns null with *code / *err set on failure.
  static Session* Create(const MeshArrays& m, size_t max_bytes, int* code, std::string* err);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  /// Marks `edges` (host, n ids, each not yet broken, no repeats) broken and re-derives the
  /// emitters on them. *rederived: emitters re-derived.
  int BreakEdges(const int32_t* edges, int64_t n, int64_t* rederived);
  /// Re-derives every emitter (the full step).
  int RederiveAll(int64_t* rederived);
  /// Puts the device's triangles in the documented order (they are not after an incremental
  /// step; DownloadTopology does this itself) and waits; times().order_ms is its device time
  /// (0 when they were in order).
  int Order();
  /// Appends vertices for `keys` (host, n, not yet mapped, in range) in the given order.
  int AppendKeys(const int64_t* keys, int64_t n);

  /// Positions (N x 3 float, host) and newly broken bonds (host ids, not yet broken, no
  /// repeats) go up on `xfer`, through pinned staging (the caller's buffers are free on return).
  int Upload(const float* x, const int32_t* bonds, int64_t nb);
  /// Break inference (core/extract/BreakInferenceCUDA.h, the CPU's criterion and body) at
  /// `threshold` over the uploaded positions and the bonds broken on the device (this frame's
  /// uploaded ones included), on `xfer`; waits for it, then writes the ids of the bonds it finds,
  /// ascending, to `out` (room for B) and their number to `count`. Marks nothing (BreakBonds).
  int InferBreaks(double threshold, int32_t* out, int64_t* count);
  /// Marks `nb` bonds broken on the device (their flags and the fit's lists), on `xfer`, as
  /// Upload does for its bonds. Called by Upload, or after InferBreaks (both leave the
  /// bonds' pinned staging free).
  int BreakBonds(const int32_t* bonds, int64_t nb);
  /// Rotations and anchors on the device: method 0 per particle (FitParticleRotation),
  /// 2 translation only. Anchors are the uploaded positions.
  int FitRotations(int method);
  /// The per-component method on the device (on `xfer`): the components of the intact bonds
  /// (union-find; labels = smallest particle id, as BondComponents) when `bonds_changed` or
  /// the first time, then one Kabsch fit per component about its centroids and the anchors.
  int FitComponents(bool bonds_changed);
  /// Rotations and anchors computed elsewhere (the per-component fit, on the host): N each;
  /// copied before returning.
  int SetTransforms(const Quatf* rot, const float* anchor);
  /// Vertex positions and normals on the device (TransformVertexOf), after the topology step.
  int TransformVertices();
  /// Enqueues the download of positions and normals (V x 3 each) into host buffers; they are
  /// written by Sync().
  int DownloadFrame(float* pos, float* nrm);
  /// Downloads the rest-space surface: indices (T x 3), interior (T), owner (V), rest (V x 3),
  /// keys (V); any may be null. owner, rest and keys are append-only: only vertices v_from..V-1
  /// are copied (into the same places of the full arrays). async: enqueue on `topo` (complete
  /// at Sync()); else wait for both streams, copy, and return when done.
  int DownloadTopology(uint32_t* indices, uint8_t* interior, int32_t* owner, float* rest, int64_t* keys,
                       int64_t v_from = 0, bool async = false);
  /// Downloads rotations (N).
  int DownloadRotations(Quatf* rot);
  /// Waits for both streams (the end of a frame) and updates times().
  int Sync();
  /// Page-locks (pins) host memory so downloads into it run asynchronously at full speed;
  /// false if the driver refuses (the copies still work, synchronously). Unregister before the
  /// memory is freed.
  static bool RegisterHost(void* p, size_t bytes);
  static void UnregisterHost(void* p);

  int64_t num_vertices() const;
  int64_t num_triangles() const;
  uint64_t version() const;
  /// Device memory held by this session (bytes; pinned host buffers not included).
  size_t DeviceBytes() const;
  const StepTimes& times() const;
  const std::string& error() const;

 private:
  struct Impl;
  explicit Session(Impl* d) : d_(d) {}
  Impl* d_;
};

/// Number of CUDA devices (0 on any error).
int DeviceCount();
/// Name and global memory of device 0, for logs ("" when none).
std::string DeviceName();

/// The roofline: device-to-device cudaMemcpy and a float4 streaming copy kernel over `bytes`,
/// `iters` times; results in GB/s counting bytes read + bytes written. Returns kOk or an error.
int MeasureCopyBandwidth(size_t bytes, int iters, double* memcpy_gbs, double* kernel_gbs, std::string* err);

}  // namespace cuda
}  // namespace shardmesh
