// shardmesh: the topology step (paper Sect. 3, step 1) on the CPU.
//
// From the broken-edge bits, the rest-space surface: the interior (fracture) triangles of
// every tet with a broken edge and the face triangles of every boundary face, as indexed
// triangles over vertex identities (TopologyImpl.h). Incremental: BreakEdges() re-derives only the
// tets whose pattern changed and the boundary faces whose broken edges changed; intact
// interior tets cost nothing; the triangle buffer is edited in place (only the runs after a
// change in count move). Vertex ids are append-only (new cracks append vertices).
//
// Emitter order (the documented triangle order): boundary faces in ascending face id, then
// tets in ascending tet id; within an emitter, the case table's order.
#pragma once

#include "core/cases/CaseTable.h"
#include "core/extract/TopologyImpl.h"
#include "core/mesh/RestMesh.h"

#include <cstdint>
#include <utility>
#include <vector>

namespace shardmesh {

class Topology {
 public:
  /// cut_t: per-edge cut parameter (empty = 1/2).
  Topology(const RestMesh& mesh, F3Set set, std::vector<float> cut_t);

  /// Marks `edges` broken (ids into mesh.edges; already broken ones ignored) and re-derives
  /// what changed. Returns the number of emitters (tets + boundary faces) re-derived.
  int64_t BreakEdges(const std::vector<int32_t>& edges);
  /// Restores a saved vertex numbering: `keys` (in id order) must extend the current one.
  /// Call before BreakEdges() when restoring a session, so ids come out as they were.
  Status PreassignVertices(const std::vector<int64_t>& keys);
  /// Re-derives every tet and boundary face (the "full" step; same result as incremental).
  int64_t RederiveAll();

  const RestMesh& mesh() const { return mesh_; }
  uint64_t version() const { return version_; }
  const std::vector<uint8_t>& edge_broken() const { return edge_broken_; }
  const std::vector<uint8_t>& tet_pattern() const { return tet_pattern_; }

  // The rest-space surface. V vertices, T triangles.
  const std::vector<int64_t>& vertex_key() const { return vkey_; }      ///< V
  const std::vector<int32_t>& vertex_owner() const { return vowner_; }  ///< V
  const std::vector<float>& vertex_offset() const { return voffset_; }  ///< V x 3: p_rest - X_owner
  const std::vector<float>& vertex_rest() const { return vrest_; }      ///< V x 3: p_rest
  const std::vector<float>& vertex_rest_normal() const { return vnormal_; }  ///< V x 3
  const std::vector<uint32_t>& triangles() const { return tri_; }      ///< T x 3
  const std::vector<uint8_t>& triangle_interior() const { return tri_interior_; }  ///< T
  /// Exchanges the buffers a Surface holds (indices T x 3, interior T, vertex owners V, rest
  /// points V x 3) with the caller's. A caller that hands them out (the CPU extractor's
  /// Surface) takes them after each change and gives them back before the next one, with this
  /// same call, so they are never copied; in between, triangles(), triangle_interior(),
  /// vertex_owner() and vertex_rest() are the caller's old buffers (num_vertices() and the
  /// other per-vertex arrays stay).
  void SwapSurface(std::vector<uint32_t>& indices, std::vector<uint8_t>& interior, std::vector<int32_t>& owner,
                   std::vector<float>& rest) {
    tri_.swap(indices);
    tri_interior_.swap(interior);
    vowner_.swap(owner);
    vrest_.swap(rest);
  }
  /// Per particle: 1 if some vertex has it as owner (append-only, like the vertices).
  const std::vector<uint8_t>& owns_vertex() const { return owns_; }
  int64_t num_vertices() const { return int64_t(vkey_.size()); }
  int64_t num_triangles() const { return int64_t(tri_interior_.size()); }
  /// Tets whose pattern is non-zero (the active set, with the boundary faces).
  int64_t num_active_tets() const;

  /// Rest position of a key (double).
  Vec3d KeyRestPoint(int64_t key) const;
  int32_t KeyOwner(int64_t key) const;

 private:
  struct Emitted {
    int32_t emitter;
    int32_t count;
    int64_t keys[3 * kMaxInteriorTris];
    uint8_t interior[kMaxInteriorTris];
  };
  void Rederive(const std::vector<int32_t>& emitters);
  void AppendVertices(const std::vector<int64_t>& fresh);
  void EmitInto(int32_t emitter, Emitted& out) const;
  // Cache prefetches a few items ahead of the emission, the new vertices and the rest-normal
  // update (Topology.cpp); stage 0 the item's own rows, the later stages what they point at.
  static constexpr int64_t kPrefetchAhead = 8;
  void PrefetchEmitter(int32_t emitter, int stage) const;
  void PrefetchKeyPoint(int64_t key, int stage) const;
  void PrefetchNormalSums(const uint32_t* tris, int64_t count) const;
  void RecomputeRestNormals();
  void AccumulateNormals(const uint32_t* tris, int64_t count, int sign, std::vector<uint32_t>& touched);
  void NormalizeRestNormal(uint32_t v);
  /// Rest triangle (va, vb, vc)'s fixed-point terms of its corners' normal sums
  /// (RestNormalTerm, TopologyImpl.h): n = Cross(pb - pa, pc - pa) and |n|.
  void TriangleTerm(uint32_t va, uint32_t vb, uint32_t vc, int64_t t[4]) const;

  const RestMesh& mesh_;
  F3Set set_;
  std::vector<float> cut_t_;
  KeySpace ks_;
  int normal_exp_ = 40;  // fixed-point exponent of the rest-normal sums (MeshNormalExponent)
  std::vector<int32_t> boundary_faces_;                 // ascending
  std::vector<int32_t> edge_tet_off_, edge_tet_;        // edge -> tets (CSR)
  std::vector<int32_t> edge_bf_off_, edge_bf_;          // edge -> boundary-face emitters (CSR)
  std::vector<uint8_t> edge_broken_, tet_pattern_;
  std::vector<int32_t> key_to_vid_;                     // size ks_.size(), -1 = none
  std::vector<int64_t> vkey_;
  std::vector<int32_t> vowner_;
  std::vector<uint8_t> owns_;                          // N
  std::vector<float> voffset_, vrest_, vnormal_;
  // Per vertex, in one cache line: the rest point in double and the running sums of its rest
  // normal, which each corner of a triangle reads and updates together (the normals' sums go
  // to scattered vertices, so one line a corner instead of four).
  // Trivial, so that growing vsum_ zero-fills new rows in bulk (value-initialised: the sums
  // start at zero) rather than constructing each.
  struct alignas(64) VertexSums {
    Vec3d p;         // rest point
    int64_t acc[3];  // area-weighted rest normal sum, fixed point (TopologyImpl.h)
    int64_t area;    // sum of the triangles' doubled areas, fixed point
    int32_t tris;    // triangles using the vertex
  };
  std::vector<VertexSums> vsum_;  // V
  std::vector<int64_t> emit_off_;                       // emitters + 1
  std::vector<uint32_t> tri_;
  std::vector<uint8_t> tri_interior_;
  uint64_t version_ = 0;
  struct Scratch {
    std::vector<int64_t> new_off;
    std::vector<int32_t> cnt, all;  // new counts of the changed emitters; every emitter
    std::vector<uint32_t> old_tri;  // the changed emitters' triangles before the change
    std::vector<int64_t> old_off;   // changed emitter c's in old_tri: [old_off[c], old_off[c + 1])
    std::vector<std::vector<int64_t>> normal_acc;
    std::vector<uint32_t> touched;     // vertices whose rest normal sums changed, each once
    std::vector<uint8_t> touched_mark;  // V, all 0 between updates
    std::vector<int32_t> emitters;      // BreakEdges: the emitters to re-derive
    std::vector<uint8_t> emitter_mark;  // BreakEdges, many emitters: per emitter, all 0 between updates
    std::vector<std::vector<std::pair<int64_t, int64_t>>> pending;  // per thread: (slot, key) without a vertex yet
    std::vector<int64_t> fresh;         // the distinct keys of `pending`, ascending
    std::vector<uint64_t> fresh_bits;   // ks_.size() bits: the keys of `fresh`, all 0 between updates
  } scratch_;
};

/// The fixed-point exponent of `mesh`'s rest-normal sums (RestNormalExponent of its longest
/// edge, TopologyImpl.h); every backend sums with this one.
int MeshNormalExponent(const RestMesh& mesh);

}  // namespace shardmesh
