#include "core/extract/Topology.h"

#include "core/cases/TableImpl.h"
#include "core/extract/EmitImpl.h"

#ifdef _OPENMP
#include <omp.h>
#endif

#include <algorithm>
#include <cstring>
#include <numeric>

namespace shardmesh {
namespace {

// Builds a CSR from (key, value) pairs with keys in [0, n).
void BuildCsr(int64_t n, const std::vector<std::pair<int32_t, int32_t>>& kv, std::vector<int32_t>& off,
              std::vector<int32_t>& val) {
  off.assign(n + 1, 0);
  for (auto& p : kv) ++off[p.first + 1];
  for (int64_t i = 0; i < n; ++i) off[i + 1] += off[i];
  val.resize(kv.size());
  std::vector<int32_t> pos(off.begin(), off.end() - 1);
  for (auto& p : kv) val[pos[p.first]++] = p.second;
}

// The faces flattened (F x 3), or null for a mesh without faces.
const int32_t* FlatFaces(const RestMesh& m) { return m.faces.empty() ? nullptr : &m.faces[0][0]; }

// Raw views of the topology state for the shared emission body (EmitImpl.h).
EmitMesh MakeEmitMesh(const RestMesh& m, const KeySpace& ks, const std::vector<int32_t>& boundary_faces,
                      const std::vector<uint8_t>& edge_broken, const std::vector<uint8_t>& tet_pattern,
                      F3Set set) {
  EmitMesh e;
  e.ks = ks;
  e.num_boundary_faces = int32_t(boundary_faces.size());
  e.boundary_faces = boundary_faces.data();
  e.face_tets = m.face_tets.empty() ? nullptr : &m.face_tets[0][0];
  e.tets = &m.tets[0][0];
  e.tet_edges = &m.tet_edges[0][0];
  e.tet_faces = &m.tet_faces[0][0];
  e.edges = &m.edges[0][0];
  e.faces = FlatFaces(m);
  e.edge_broken = edge_broken.data();
  e.tet_pattern = tet_pattern.data();
  e.set = set;
  e.table = &GetPackedTable();
  return e;
}

}  // namespace

// The topology step's reads are scattered over the rest mesh and the key map, which a frame
// finds out of cache (whatever ran since the last frame evicted them), so the emission, the
// new vertices and the rest normals ask for each item's rows a few items ahead: first the rows
// an item's id points at, then, some items later, the rows those point at. Prefetches only: the
// results do not depend on them.
void Topology::PrefetchEmitter(int32_t emitter, int stage) const {
  const int32_t nbf = int32_t(boundary_faces_.size());
  int32_t t = emitter - nbf;
  if (emitter < nbf) {
    const int32_t f = boundary_faces_[size_t(emitter)];
    if (stage == 0) return __builtin_prefetch(&mesh_.face_tets[size_t(f)]);
    t = mesh_.face_tets[size_t(f)][0] >= 0 ? mesh_.face_tets[size_t(f)][0] : mesh_.face_tets[size_t(f)][1];
  } else if (stage == 0) {
    return __builtin_prefetch(&tet_pattern_[size_t(t)]);
  }
  if (stage == 1) {
    __builtin_prefetch(&mesh_.tets[size_t(t)]);
    __builtin_prefetch(&mesh_.tet_edges[size_t(t)]);
    return __builtin_prefetch(&mesh_.tet_faces[size_t(t)]);
  }
  // stage 2: the edges, faces and key-map entries of the tet's points (LocalPointKey)
  for (int k = 0; k < 6; ++k) {
    const int32_t e = mesh_.tet_edges[size_t(t)][k];
    if (!edge_broken_[size_t(e)]) continue;  // only a broken edge has cut points
    __builtin_prefetch(&mesh_.edges[size_t(e)]);
    __builtin_prefetch(&key_to_vid_[size_t(ks_.edge_cut(e, 0))]);
  }
  for (int k = 0; k < 4; ++k) {
    const int32_t f = mesh_.tet_faces[size_t(t)][k];
    __builtin_prefetch(&mesh_.faces[size_t(f)]);
    __builtin_prefetch(&key_to_vid_[size_t(ks_.face_cut(f, 0))]);
    __builtin_prefetch(&key_to_vid_[size_t(ks_.particle(mesh_.tets[size_t(t)][k]))]);
  }
  __builtin_prefetch(&key_to_vid_[size_t(ks_.interior(t, 0))]);
}

void Topology::PrefetchKeyPoint(int64_t key, int stage) const {
  const KeyRef r = DecodeKey(ks_, key);
  int n;
  const int32_t* row = KeyRow(r, &mesh_.tets[0][0], &mesh_.edges[0][0], FlatFaces(mesh_), &n);
  if (!row) {
    if (stage == 1) __builtin_prefetch(&mesh_.X[size_t(r.elem)]);
    return;
  }
  if (stage == 0) return __builtin_prefetch(row);
  for (int k = 0; k < n; ++k) __builtin_prefetch(&mesh_.X[size_t(row[k])]);
}

void Topology::PrefetchNormalSums(const uint32_t* tris, int64_t count) const {
  for (int64_t c = 0; c < 3 * count; ++c) {
    const uint32_t v = tris[c];
    __builtin_prefetch(&vsum_[v], 1);
    __builtin_prefetch(&scratch_.touched_mark[v], 1);
  }
}

Topology::Topology(const RestMesh& mesh, F3Set set, std::vector<float> cut_t)
    : mesh_(mesh), set_(set), cut_t_(std::move(cut_t)) {
  ks_ = {mesh.num_particles(), mesh.num_edges(), mesh.num_faces(), mesh.num_tets()};
  normal_exp_ = MeshNormalExponent(mesh);
  for (int32_t f = 0; f < mesh.num_faces(); ++f)
    if (mesh.face_boundary[f]) boundary_faces_.push_back(f);
  std::vector<int32_t> face_emitter(mesh.num_faces(), -1);
  for (size_t k = 0; k < boundary_faces_.size(); ++k) face_emitter[boundary_faces_[k]] = int32_t(k);

  std::vector<std::pair<int32_t, int32_t>> et, ef;
  et.reserve(size_t(mesh.num_tets()) * 6);
  for (int32_t t = 0; t < mesh.num_tets(); ++t)
    for (int k = 0; k < 6; ++k) et.push_back({mesh.tet_edges[t][k], t});
  BuildCsr(mesh.num_edges(), et, edge_tet_off_, edge_tet_);
  const EmitMesh view = MakeEmitMesh(mesh, ks_, boundary_faces_, edge_broken_, tet_pattern_, set_);
  for (size_t k = 0; k < boundary_faces_.size(); ++k) {
    int32_t tet;
    int local;
    BoundaryFaceTet(view, boundary_faces_[k], tet, local);
    for (int i = 0; i < 3; ++i) ef.push_back({mesh.tet_edges[tet][FaceEdgeToTetEdge(local, i)], int32_t(k)});
  }
  BuildCsr(mesh.num_edges(), ef, edge_bf_off_, edge_bf_);

  edge_broken_.assign(mesh.num_edges(), 0);
  tet_pattern_.assign(mesh.num_tets(), 0);
  key_to_vid_.assign(size_t(ks_.size()), -1);
  owns_.assign(mesh.num_particles(), 0);
  emit_off_.assign(boundary_faces_.size() + size_t(mesh.num_tets()) + 1, 0);
  std::vector<int32_t> all(boundary_faces_.size());
  std::iota(all.begin(), all.end(), 0);
  Rederive(all);
}

int64_t Topology::num_active_tets() const {
  return std::count_if(tet_pattern_.begin(), tet_pattern_.end(), [](uint8_t p) { return p != 0; });
}

Vec3d Topology::KeyRestPoint(int64_t key) const {
  double bary[4];
  InteriorPointBary(0, bary);
  return KeyRestPointOf(ks_, key, &mesh_.X[0].x, &mesh_.tets[0][0], &mesh_.edges[0][0], FlatFaces(mesh_),
                        cut_t_.empty() ? nullptr : cut_t_.data(), bary);
}

int32_t Topology::KeyOwner(int64_t key) const {
  return KeyOwnerOf(ks_, key, &mesh_.tets[0][0], &mesh_.edges[0][0], FlatFaces(mesh_));
}

void Topology::EmitInto(int32_t emitter, Emitted& out) const {
  out.emitter = emitter;
  out.count = EmitEmitter(MakeEmitMesh(mesh_, ks_, boundary_faces_, edge_broken_, tet_pattern_, set_), emitter,
                          out.keys, out.interior);
}

int64_t Topology::BreakEdges(const std::vector<int32_t>& edges) {
  std::vector<int32_t>& emitters = scratch_.emitters;
  emitters.clear();
  const int32_t nbf = int32_t(boundary_faces_.size());
  for (int32_t e : edges) {
    if (edge_broken_[e]) continue;
    edge_broken_[e] = 1;
    for (int32_t k = edge_tet_off_[e]; k < edge_tet_off_[e + 1]; ++k) emitters.push_back(nbf + edge_tet_[k]);
    for (int32_t k = edge_bf_off_[e]; k < edge_bf_off_[e + 1]; ++k) emitters.push_back(edge_bf_[k]);
  }
  if (emitters.empty()) return 0;
  const int64_t nem = int64_t(emit_off_.size()) - 1;
  if (int64_t(emitters.size()) * 32 < nem) {
    std::sort(emitters.begin(), emitters.end());
    emitters.erase(std::unique(emitters.begin(), emitters.end()), emitters.end());
  } else {  // many for the emitter count: marked, then read out in order (no sort)
    std::vector<uint8_t>& mark = scratch_.emitter_mark;
    mark.resize(size_t(nem), 0);
    for (int32_t em : emitters) mark[size_t(em)] = 1;
    emitters.clear();
    for (int64_t em = 0; em < nem; ++em)
      if (mark[size_t(em)]) {
        mark[size_t(em)] = 0;
        emitters.push_back(int32_t(em));
      }
  }
  Rederive(emitters);
  return int64_t(emitters.size());
}

int64_t Topology::RederiveAll() {
  std::vector<int32_t>& all = scratch_.all;
  if (all.size() != boundary_faces_.size() + mesh_.tets.size()) {
    all.resize(boundary_faces_.size() + mesh_.tets.size());
    std::iota(all.begin(), all.end(), 0);
  }
  Rederive(all);
  return int64_t(all.size());
}

void Topology::Rederive(const std::vector<int32_t>& changed) {
  const int32_t nbf = int32_t(boundary_faces_.size());
  const int64_t nem = int64_t(emit_off_.size()) - 1;
  const int64_t nch = int64_t(changed.size());

  // 1. patterns of changed tets
#pragma omp parallel for schedule(static)
  for (int64_t c = 0; c < nch; ++c) {
    const int32_t em = changed[c];
    if (em < nbf) continue;
    tet_pattern_[em - nbf] = TetPatternOf(em - nbf, &mesh_.tet_edges[0][0], edge_broken_.data());
  }

  // 2. new counts of the changed emitters, then the new offsets: an unchanged emitter keeps its
  // count and moves by the change in count of the changed emitters before it. Scratch arrays
  // live in the object and keep their capacity, so a frame allocates nothing.
  std::vector<int32_t>& cnt = scratch_.cnt;  // per changed emitter
  cnt.resize(size_t(nch));
  {
    const EmitMesh em = MakeEmitMesh(mesh_, ks_, boundary_faces_, edge_broken_, tet_pattern_, set_);
#pragma omp parallel for schedule(static)
    for (int64_t c = 0; c < nch; ++c) cnt[c] = EmitterCount(em, changed[c]);
  }
  std::vector<int64_t>& new_off = scratch_.new_off;
  new_off.resize(size_t(nem) + 1);
  new_off[0] = 0;
  for (int64_t c = 0, e = 0; c <= nch; ++c) {
    const int64_t stop = c < nch ? changed[c] : nem;  // unchanged emitters e < stop
    const int64_t shift = new_off[e] - emit_off_[e];
    for (; e < stop; ++e) new_off[e + 1] = emit_off_[e + 1] + shift;
    if (c < nch) {
      new_off[e + 1] = new_off[e] + cnt[c];
      ++e;
    }
  }
  const int64_t T_old = emit_off_[nem], T_new = new_off[nem];

  // 3. rest normals: a few changed emitters update the running sums at the end (their old
  // triangles are kept aside here, before the moves overwrite them); many, a full recompute.
  const bool incremental_normals = nch * 8 < nem;
  std::vector<uint32_t>& old_tri = scratch_.old_tri;  // the changed emitters' old triangles, in order
  std::vector<int64_t>& old_off = scratch_.old_off;  // where changed emitter c's begin in old_tri
  if (incremental_normals) {
    old_tri.clear();
    old_off.resize(size_t(nch) + 1);
    for (int64_t c = 0; c < nch; ++c) {
      const int32_t em = changed[c];
      old_off[c] = int64_t(old_tri.size()) / 3;
      old_tri.insert(old_tri.end(), tri_.begin() + 3 * emit_off_[em], tri_.begin() + 3 * emit_off_[em + 1]);
    }
    old_off[nch] = int64_t(old_tri.size()) / 3;
  }

  // 4. in place: the runs of unchanged emitters between changed ones move by their shift, those
  // moving down in ascending order, then those moving up in descending order (no run is
  // overwritten before it moves: the offsets stay ordered), so only what shifts is touched.
  tri_.resize(size_t(3 * std::max(T_old, T_new)));
  tri_interior_.resize(size_t(std::max(T_old, T_new)));
  // Run sg: the unchanged emitters between changed sg - 1 and sg; moved if it goes that way.
  auto move_run = [&](int64_t sg, bool down) {
    const int64_t e_begin = sg == 0 ? 0 : changed[sg - 1] + 1;
    const int64_t e_end = sg < nch ? changed[sg] : nem;
    if (e_end <= e_begin) return;
    const int64_t o0 = emit_off_[e_begin], o1 = emit_off_[e_end], n0 = new_off[e_begin];
    if (down ? n0 >= o0 : n0 <= o0) return;
    std::memmove(tri_.data() + 3 * n0, tri_.data() + 3 * o0, sizeof(uint32_t) * size_t(3 * (o1 - o0)));
    std::memmove(tri_interior_.data() + n0, tri_interior_.data() + o0, size_t(o1 - o0));
  };
  const int64_t nseg = nch + 1;
  for (int64_t sg = 0; sg < nseg; ++sg) move_run(sg, /*down=*/true);
  for (int64_t sg = nseg - 1; sg >= 0; --sg) move_run(sg, /*down=*/false);
  tri_.resize(size_t(3 * T_new));
  tri_interior_.resize(size_t(T_new));

  // 5. emit each changed emitter into its place. A key with no vertex yet is parked
  // (position, key).
  constexpr uint32_t kPending = 0xffffffffu;
  int nthreads = 1;
#ifdef _OPENMP
  nthreads = omp_get_max_threads();
#endif
  std::vector<std::vector<std::pair<int64_t, int64_t>>>& pending_of = scratch_.pending;
  pending_of.resize(size_t(nthreads));
#pragma omp parallel num_threads(nthreads)
  {
    Emitted buf;
    int tid = 0;
#ifdef _OPENMP
    tid = omp_get_thread_num();
#endif
    std::vector<std::pair<int64_t, int64_t>>& mine = pending_of[size_t(tid)];
    mine.clear();
#pragma omp for schedule(dynamic, 256) nowait
    for (int64_t c = 0; c < nch; ++c) {
      if (c + 3 * kPrefetchAhead < nch) PrefetchEmitter(changed[c + 3 * kPrefetchAhead], 0);
      if (c + 2 * kPrefetchAhead < nch) PrefetchEmitter(changed[c + 2 * kPrefetchAhead], 1);
      if (c + kPrefetchAhead < nch) PrefetchEmitter(changed[c + kPrefetchAhead], 2);
      EmitInto(changed[c], buf);
      const int64_t n0 = new_off[changed[c]];
      for (int k = 0; k < 3 * buf.count; ++k) {
        const int32_t v = key_to_vid_[buf.keys[k]];
        if (v < 0) mine.push_back({3 * n0 + k, buf.keys[k]});
        tri_[size_t(3 * n0 + k)] = v < 0 ? kPending : uint32_t(v);
      }
      std::copy(buf.interior, buf.interior + buf.count, tri_interior_.begin() + n0);
    }
  }
  emit_off_.swap(new_off);

  // 6. new vertex identities, appended in ascending key order (backend-independent ids):
  // the pending keys marked in a bitmap of the key space (a key seen twice is marked once),
  // read back in key order (a pass over the words of their range, no sort)
  // and the bitmap left all 0 again
  std::vector<int64_t>& fresh = scratch_.fresh;
  std::vector<uint64_t>& bits = scratch_.fresh_bits;
  bits.resize(size_t((ks_.size() + 63) / 64), 0);
  fresh.clear();
  int64_t key_lo = ks_.size(), key_hi = -1;
  for (const auto& mine : pending_of)
    for (const auto& pk : mine) {  // (each without a vertex: pending)
      bits[size_t(pk.second >> 6)] |= uint64_t(1) << (pk.second & 63);
      key_lo = std::min(key_lo, pk.second);
      key_hi = std::max(key_hi, pk.second);
    }
  if (key_hi >= 0) {
    for (int64_t w = key_lo >> 6; w <= key_hi >> 6; ++w)
      for (uint64_t b = bits[size_t(w)]; b; b &= b - 1) fresh.push_back(64 * w + __builtin_ctzll(b));
    std::fill(bits.begin() + (key_lo >> 6), bits.begin() + (key_hi >> 6) + 1, uint64_t(0));
    AppendVertices(fresh);
    for (const auto& mine : pending_of)
      for (const auto& pk : mine) tri_[size_t(pk.first)] = uint32_t(key_to_vid_[pk.second]);
  }

  // 7. rest normals
  if (incremental_normals) {
    std::vector<uint32_t>& touched = scratch_.touched;
    touched.clear();
    scratch_.touched_mark.resize(vkey_.size(), 0);
    constexpr int64_t kAhead = kPrefetchAhead / 2;  // an emitter has several triangles
    for (int64_t c = 0; c < nch; ++c) {
      const int32_t em = changed[c];
      if (c + kAhead < nch) {
        const int64_t a = c + kAhead;
        const int32_t ea = changed[a];
        PrefetchNormalSums(old_tri.data() + 3 * old_off[a], old_off[a + 1] - old_off[a]);
        PrefetchNormalSums(tri_.data() + 3 * emit_off_[ea], emit_off_[ea + 1] - emit_off_[ea]);
      }
      AccumulateNormals(old_tri.data() + 3 * old_off[c], old_off[c + 1] - old_off[c], -1, touched);
      AccumulateNormals(tri_.data() + 3 * emit_off_[em], emit_off_[em + 1] - emit_off_[em], 1, touched);
    }
    for (uint32_t v : touched) {  // each once (marked in AccumulateNormals); order is immaterial
      NormalizeRestNormal(v);
      scratch_.touched_mark[v] = 0;
    }
  } else {
    RecomputeRestNormals();
  }
  ++version_;
}

Status Topology::PreassignVertices(const std::vector<int64_t>& keys) {
  if (keys.size() < vkey_.size() || !std::equal(vkey_.begin(), vkey_.end(), keys.begin()))
    return FailedPrecondition("vertex numbering: the saved ids do not extend this session's");
  std::vector<int64_t> fresh(keys.begin() + int64_t(vkey_.size()), keys.end());
  for (int64_t k : fresh)
    if (k < 0 || k >= ks_.size() || key_to_vid_[k] >= 0)
      return InvalidArgument("vertex numbering: key {} is out of range or repeated", k);
  AppendVertices(fresh);
  return absl::OkStatus();
}

void Topology::AppendVertices(const std::vector<int64_t>& fresh) {
  const size_t v0 = vkey_.size();
  vkey_.resize(v0 + fresh.size());
  vowner_.resize(v0 + fresh.size());
  voffset_.resize(3 * (v0 + fresh.size()));
  vrest_.resize(3 * (v0 + fresh.size()));
  vnormal_.resize(3 * (v0 + fresh.size()));
  vsum_.resize(v0 + fresh.size());
  const int64_t nf = int64_t(fresh.size());
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < nf; ++i) {
    if (i + 2 * kPrefetchAhead < nf) PrefetchKeyPoint(fresh[size_t(i + 2 * kPrefetchAhead)], 0);
    if (i + kPrefetchAhead < nf) PrefetchKeyPoint(fresh[size_t(i + kPrefetchAhead)], 1);
    const int64_t k = fresh[i];
    const size_t v = v0 + size_t(i);
    key_to_vid_[k] = int32_t(v);
    vkey_[v] = k;
    const int32_t o = KeyOwner(k);
    vowner_[v] = o;
    const Vec3d p = KeyRestPoint(k);
    vsum_[v].p = p;
    const Vec3d d = p - mesh_.X[o];
    for (int c = 0; c < 3; ++c) {
      voffset_[3 * v + c] = float(d[c]);
      vrest_[3 * v + c] = float(p[c]);
    }
  }
  for (size_t v = v0, v1 = vkey_.size(); v < v1; ++v) owns_[size_t(vowner_[v])] = 1;
}

inline void Topology::TriangleTerm(uint32_t va, uint32_t vb, uint32_t vc, int64_t t[4]) const {
  RestNormalTerm(vsum_[va].p, vsum_[vb].p, vsum_[vc].p, normal_exp_, t);
}

void Topology::RecomputeRestNormals() {
  // Fixed-point sums (TopologyImpl.h), one buffer a thread over a static split of the
  // triangles, then added: integer sums, so the same for any split and thread count.
  const int64_t nt = num_triangles();
  const int64_t nv = int64_t(vkey_.size());
  int nthreads = 1;
#ifdef _OPENMP
  nthreads = omp_get_max_threads();
#endif
  // Thread 0 sums straight into vsum_ (no scratch, no reduction pass when alone); any other
  // thread into its own rows, added afterwards.
  std::vector<std::vector<int64_t>>& acc = scratch_.normal_acc;
  acc.resize(static_cast<size_t>(nthreads));
#pragma omp parallel for schedule(static)
  for (int64_t v = 0; v < nv; ++v) {
    VertexSums& s = vsum_[v];
    s.acc[0] = s.acc[1] = s.acc[2] = 0;
    s.area = 0;
    s.tris = 0;
  }
#pragma omp parallel num_threads(nthreads)
  {
    int tid = 0;
#ifdef _OPENMP
    tid = omp_get_thread_num();
#endif
    const int64_t t0 = nt * tid / nthreads, t1 = nt * (tid + 1) / nthreads;
    auto sum = [&](auto add) {
      for (int64_t t = t0; t < t1; ++t) {
        const uint32_t va = tri_[3 * t], vb = tri_[3 * t + 1], vc = tri_[3 * t + 2];
        int64_t term[4];
        TriangleTerm(va, vb, vc, term);
        for (uint32_t v : {va, vb, vc}) add(v, term);
      }
    };
    if (tid == 0) {
      sum([&](uint32_t v, const int64_t* term) {
        VertexSums& s = vsum_[v];
        for (int k = 0; k < 3; ++k) s.acc[k] += term[k];
        s.area += term[3];
        ++s.tris;
      });
    } else {
      std::vector<int64_t>& a = acc[size_t(tid)];
      a.assign(5 * size_t(nv), 0);
      sum([&](uint32_t v, const int64_t* term) {
        for (int k = 0; k < 4; ++k) a[5 * v + k] += term[k];
        ++a[5 * v + 4];
      });
    }
  }
#pragma omp parallel for schedule(static)
  for (int64_t v = 0; v < nv; ++v) {
    VertexSums& s = vsum_[v];
    for (int t = 1; t < nthreads; ++t) {
      const int64_t* a = &acc[size_t(t)][5 * size_t(v)];
      for (int k = 0; k < 3; ++k) s.acc[k] += a[k];
      s.area += a[3];
      s.tris += int32_t(a[4]);
    }
    NormalizeRestNormal(uint32_t(v));
  }
}

void Topology::AccumulateNormals(const uint32_t* tris, int64_t count, int sign, std::vector<uint32_t>& touched) {
  for (int64_t t = 0; t < count; ++t) {
    const uint32_t va = tris[3 * t], vb = tris[3 * t + 1], vc = tris[3 * t + 2];
    int64_t term[4];
    TriangleTerm(va, vb, vc, term);
    for (uint32_t v : {va, vb, vc}) {
      VertexSums& s = vsum_[v];
      for (int k = 0; k < 3; ++k) s.acc[k] += sign * term[k];
      s.area += sign * term[3];
      s.tris += sign;
      if (!scratch_.touched_mark[v]) {
        scratch_.touched_mark[v] = 1;
        touched.push_back(v);
      }
    }
  }
}

void Topology::NormalizeRestNormal(uint32_t v) {
  const VertexSums& s = vsum_[v];
  FinishRestNormal(s.acc, s.area, s.tris, &vnormal_[3 * size_t(v)]);
}

int MeshNormalExponent(const RestMesh& mesh) {
  double l2 = 0;
  for (const Edge& e : mesh.edges) {
    const Vec3d d = mesh.X[size_t(e[1])] - mesh.X[size_t(e[0])];
    l2 = std::max(l2, Dot(d, d));
  }
  return RestNormalExponent(std::sqrt(l2));
}

}  // namespace shardmesh
