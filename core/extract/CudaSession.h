// shardmesh: the CUDA side of one extraction session, behind a plain C++ interface.
//
// This header includes nothing heavy (no absl, spdlog, CGAL, gRPC, protobuf): it is what the
// .cu translation unit (CudaSession.cu) and host code (ExtractorCUDA.cpp, the benchmark) share.
// Errors come back as a code (kOk, kResourceExhausted, kInternal) with a message; the
// Status-returning wrapper is ExtractorCUDA (ExtractorCUDA.h).
//
// Device-resident state (docs/design.md): the rest mesh arrays, the broken flags of bonds and
// mesh edges, tet patterns, per-particle rotations (Quatf) and anchors, the key -> vertex id
// map, the vertex table (key, owner, rest offset, rest point, rest normal), the per-emitter
// triangle runs and the triangles. Per frame only positions and break deltas go up (pinned
// host buffers, one stream per session, async copies) and only the frame's output comes down.
//
// Topology step on the device, the same numbering as the CPU Topology (design.md):
//   changed emitters (flags from the new edges, compacted in ascending order)
//   -> patterns -> counts -> exclusive scan (CUB) -> emit keys (EmitImpl.h, the CPU's body)
//   -> keys not yet mapped -> radix sort + unique (CUB) -> ids appended in ascending key order
//   -> new per-emitter offsets (scan) -> triangles (unchanged runs copied, changed mapped)
//   -> rest normals (area-weighted, double atomics: the sum order differs from the CPU's
//      serial loop, so normals agree to rounding, not bit for bit).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace shardmesh {
struct PackedTable;
struct Quatf;
namespace cuda {

enum Code : int { kOk = 0, kResourceExhausted = 1, kInternal = 2 };

/// Host views of a finalized RestMesh plus what the topology step needs (flattened, row-major;
/// N particles, T tets, E edges, F faces, B bonds, NBF boundary faces, A = bond_off[N]).
struct MeshArrays {
  int32_t N = 0, T = 0, E = 0, F = 0, B = 0, NBF = 0;
  const double* X = nullptr;            ///< N x 3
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
  const PackedTable* table = nullptr;
};

/// Device milliseconds of the last steps (CUDA events).
struct StepTimes {
  double upload_ms = 0, topology_ms = 0, rotations_ms = 0, positions_ms = 0, download_ms = 0;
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
  /// Appends vertices for `keys` (host, n, not yet mapped, in range) in the given order.
  int AppendKeys(const int64_t* keys, int64_t n);

  /// Positions (N x 3 float, host) and newly broken bonds (host ids, not yet broken, no
  /// repeats) go up; async on the session's stream.
  int Upload(const float* x, const int32_t* bonds, int64_t nb);
  /// Rotations and anchors on the device: method 0 per particle (FitParticleRotation),
  /// 2 translation only. Anchors are the uploaded positions.
  int FitRotations(int method);
  /// Rotations and anchors computed elsewhere (the per-component fit, on the host): N each.
  int SetTransforms(const Quatf* rot, const float* anchor);
  /// Vertex positions and normals on the device (TransformVertex).
  int TransformVertices();
  /// Downloads positions and normals (V x 3 each) into host buffers.
  int DownloadFrame(float* pos, float* nrm);
  /// Downloads the rest-space surface: indices (T x 3), interior (T), owner (V), rest (V x 3),
  /// keys (V); any may be null.
  int DownloadTopology(uint32_t* indices, uint8_t* interior, int32_t* owner, float* rest, int64_t* keys);
  /// Downloads rotations (N).
  int DownloadRotations(Quatf* rot);
  /// Waits for the stream.
  int Sync();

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
