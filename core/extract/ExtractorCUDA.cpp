#include "core/extract/ExtractorCUDA.h"
#include "core/extract/FrameChecks.h"

#ifdef SHARDMESH_HAVE_CUDA
#include "core/cases/TableImpl.h"
#include "core/extract/CudaSession.h"
#include "core/extract/Topology.h"
#include "core/extract/TopologyImpl.h"
#include "core/extract/Transform.h"
#include "core/extract/Pieces.h"

#include <algorithm>
#include <chrono>

#include <cmath>
#endif

namespace shardmesh {

#ifndef SHARDMESH_HAVE_CUDA

StatusOr<std::unique_ptr<Extractor>> CreateCudaExtractor(std::shared_ptr<const RestMesh>, ExtractOptions, size_t) {
  return FailedPrecondition("cuda backend requested, but this build has no CUDA");
}
size_t CudaDeviceBytes(const Extractor&) { return 0; }
cuda::Session* CudaSessionOf(Extractor&) { return nullptr; }

#else

namespace {

Status FromCuda(int code, const std::string& err) {
  if (code == cuda::kOk) return absl::OkStatus();
  if (code == cuda::kResourceExhausted) return ResourceExhausted("{}", err);
  return Internal("{}", err);
}

class CudaExtractor final : public Extractor {
 public:
  CudaExtractor(std::shared_ptr<const RestMesh> mesh, ExtractOptions opt)
      : mesh_(std::move(mesh)), opt_(std::move(opt)), bond_broken_(mesh_->num_bonds(), 0),
        edge_broken_(mesh_->num_edges(), 0) {}

  Status Init(size_t max_bytes) {
    const RestMesh& m = *mesh_;
    for (int32_t f = 0; f < m.num_faces(); ++f)
      if (m.face_boundary[f]) bfaces_.push_back(f);
    // edge -> emitters (boundary-face emitters, then tet emitters NBF + t), CSR
    const int32_t nbf = int32_t(bfaces_.size());
    edge_em_off_.assign(size_t(m.num_edges()) + 1, 0);
    std::vector<std::pair<int32_t, int32_t>> kv;
    kv.reserve(6 * size_t(m.num_tets()) + 3 * bfaces_.size());
    for (int32_t k = 0; k < nbf; ++k) {
      const int32_t f = bfaces_[k];
      const int32_t t = m.face_tets[f][0] >= 0 ? m.face_tets[f][0] : m.face_tets[f][1];
      for (int j = 0; j < 6; ++j) {  // the three tet edges whose both ends lie on the face
        const int32_t e = m.tet_edges[t][j];
        const auto& fc = m.faces[f];
        auto on = [&](int32_t p) { return p == fc[0] || p == fc[1] || p == fc[2]; };
        if (on(m.edges[e][0]) && on(m.edges[e][1])) kv.push_back({e, k});
      }
    }
    for (int32_t t = 0; t < m.num_tets(); ++t)
      for (int j = 0; j < 6; ++j) kv.push_back({m.tet_edges[t][j], nbf + t});
    for (auto& p : kv) ++edge_em_off_[size_t(p.first) + 1];
    for (size_t e = 0; e < size_t(m.num_edges()); ++e) edge_em_off_[e + 1] += edge_em_off_[e];
    edge_em_.resize(kv.size());
    std::vector<int32_t> pos(edge_em_off_.begin(), edge_em_off_.end() - 1);
    for (auto& p : kv) edge_em_[size_t(pos[p.first]++)] = p.second;

    cuda::MeshArrays a;
    a.N = m.num_particles();
    a.T = m.num_tets();
    a.E = m.num_edges();
    a.F = m.num_faces();
    a.B = m.num_bonds();
    a.NBF = nbf;
    a.X = &m.X[0].x;
    const std::vector<float> rest_rows = RestRows(m);
    a.rest_rows = rest_rows.data();
    a.tets = &m.tets[0][0];
    a.tet_edges = &m.tet_edges[0][0];
    a.tet_faces = &m.tet_faces[0][0];
    a.edges = &m.edges[0][0];
    a.faces = &m.faces[0][0];
    a.face_tets = &m.face_tets[0][0];
    a.boundary_faces = bfaces_.data();
    a.bond_off = m.bond_adj_offsets.data();
    a.bond_nbr = m.bond_adj.data();
    a.bond_id = m.bond_adj_id.data();
    a.edge_em_off = edge_em_off_.data();
    a.edge_em = edge_em_.data();
    a.cut_t = opt_.cut_t.empty() ? nullptr : opt_.cut_t.data();
    InteriorPointBary(0, a.interior_bary);
    a.f3set = int(opt_.f3);
    a.normal_exp = MeshNormalExponent(m);
    a.table = &GetPackedTable();
    int code = 0;
    std::string err;
    sess_.reset(cuda::Session::Create(a, max_bytes, &code, &err));
    if (!sess_) return FromCuda(code, err);
    SHARDMESH_RETURN_IF_ERROR(CopyTopology());
    pieces_.Reset(m, bond_broken_);
    pieces_.Apply(&surface_, true);
    return absl::OkStatus();
  }

  Status Feed(const float* x, size_t n, const std::vector<int32_t>& broken, const FeedInference& infer) override {
    SHARDMESH_RETURN_IF_ERROR(sticky_);
    SHARDMESH_RETURN_IF_ERROR(ValidatePositions(x, n, mesh_->num_particles()));
    SHARDMESH_RETURN_IF_ERROR(ValidateBrokenBonds(broken, mesh_->num_bonds()));
    SHARDMESH_RETURN_IF_ERROR(CheckInference(infer));
    stats_ = FeedStats{};
    std::vector<int32_t> new_bonds, new_edges;
    for (int32_t b : broken) {
      if (bond_broken_[b]) continue;
      bond_broken_[b] = 1;
      new_bonds.push_back(b);
    }
    Status s = Step(x, new_bonds, infer);
    if (!s.ok()) sticky_ = s;
    return s;
  }

  const Surface& surface() const override { return surface_; }
  const FeedStats& last_stats() const override { return stats_; }
  Device device() const override { return Device::Cuda; }
  const RestMesh& mesh() const override { return *mesh_; }
  const ExtractOptions& options() const override { return opt_; }
  size_t DeviceBytes() const { return sess_->DeviceBytes(); }
  cuda::Session* session() { return sess_.get(); }

  State SaveState() const override {
    State s;
    s.bond_broken = bond_broken_;
    s.frames = frames_;
    s.vertex_keys.resize(size_t(sess_->num_vertices()));
    std::vector<Quatf> q(size_t(mesh_->num_particles()));
    sess_->DownloadTopology(nullptr, nullptr, nullptr, nullptr, s.vertex_keys.data());
    sess_->DownloadRotations(q.data());
    s.rotations = QuatsToFloats(q);
    s.pieces = pieces_.piece();
    s.next_piece = pieces_.next_id();
    return s;
  }

  Status RestoreState(const State& s) override {
    SHARDMESH_RETURN_IF_ERROR(sticky_);
    SHARDMESH_ASSIGN_OR_RETURN(std::vector<Quatf> q, CheckState(s, *mesh_, bond_broken_));
    PieceTracker pieces;  // checked before anything changes
    if (s.pieces.empty())
      pieces.Reset(*mesh_, s.bond_broken);
    else
      SHARDMESH_RETURN_IF_ERROR(pieces.Restore(*mesh_, s.bond_broken, s.pieces, s.next_piece));
    const int32_t N = mesh_->num_particles(), B = mesh_->num_bonds();
    std::vector<int64_t> cur(size_t(sess_->num_vertices()));
    sess_->DownloadTopology(nullptr, nullptr, nullptr, nullptr, cur.data());
    if (s.vertex_keys.size() < cur.size() || !std::equal(cur.begin(), cur.end(), s.vertex_keys.begin()))
      return FailedPrecondition("vertex numbering: the saved ids do not extend this session's");
    const KeySpace ks{mesh_->num_particles(), mesh_->num_edges(), mesh_->num_faces(), mesh_->num_tets()};
    std::vector<int64_t> fresh(s.vertex_keys.begin() + int64_t(cur.size()), s.vertex_keys.end());
    std::vector<int64_t> cur_sorted(cur);
    std::sort(cur_sorted.begin(), cur_sorted.end());
    std::vector<int64_t> all(s.vertex_keys);
    std::sort(all.begin(), all.end());
    for (int64_t k : fresh)
      if (k < 0 || k >= ks.size() || std::binary_search(cur_sorted.begin(), cur_sorted.end(), k))
        return InvalidArgument("vertex numbering: key {} is out of range or repeated", k);
    if (std::adjacent_find(all.begin(), all.end()) != all.end())
      return InvalidArgument("vertex numbering: key {} is out of range or repeated", *std::adjacent_find(all.begin(), all.end()));
    Status st = FromCuda(sess_->AppendKeys(fresh.data(), int64_t(fresh.size())), sess_->error());
    std::vector<int32_t> edges;
    for (int32_t b = 0; b < B && st.ok(); ++b)
      if (s.bond_broken[b] && !bond_broken_[b]) {
        bond_broken_[b] = 1;
        const int32_t e = mesh_->bond_edge[b];
        if (e >= 0 && !edge_broken_[e]) {
          edge_broken_[e] = 1;
          edges.push_back(e);
        }
      }
    int64_t rd = 0;
    if (st.ok()) st = FromCuda(sess_->BreakEdges(edges.data(), int64_t(edges.size()), &rd), sess_->error());
    // bond flags on the device: uploaded with rest positions as a stand-in frame
    std::vector<int32_t> bonds;
    for (int32_t b = 0; b < B; ++b)
      if (s.bond_broken[b]) bonds.push_back(b);
    std::vector<float> xr(3 * size_t(N));
    for (int32_t i = 0; i < N; ++i)
      for (int k = 0; k < 3; ++k) xr[3 * size_t(i) + k] = float(mesh_->X[i][k]);
    if (st.ok()) st = FromCuda(sess_->Upload(xr.data(), bonds.data(), int64_t(bonds.size())), sess_->error());
    if (st.ok()) st = FromCuda(sess_->SetTransforms(q.data(), xr.data()), sess_->error());
    relabel_ = true;  // the components follow the restored bonds at the next frame
    if (st.ok()) st = CopyTopology();
    if (st.ok()) st = FromCuda(sess_->Sync(), sess_->error());
    if (!st.ok()) sticky_ = st;
    frames_ = s.frames;
    if (st.ok()) {
      pieces_ = std::move(pieces);
      pieces_.Apply(&surface_, true);
    }
    return st;
  }

 private:
  // One frame. The upload and the rotations (stream `xfer`) run while the host drives the
  // topology step (stream `topo`); the vertex transform waits for the topology on the device;
  // the topology download (when it changed) overlaps the transform and the frame download.
  // With inference, the frame's positions and listed bonds go up first, the device finds the
  // bonds that break (one host round trip for the list), and those are broken on the device too.
  Status Step(const float* x, std::vector<int32_t>& new_bonds, const FeedInference& infer) {
    auto cu = [&](int code) { return FromCuda(code, sess_->error()); };
    SHARDMESH_RETURN_IF_ERROR(cu(sess_->Upload(x, new_bonds.data(), int64_t(new_bonds.size()))));
    if (infer.threshold > 0) {
      const auto ti = std::chrono::steady_clock::now();
      inferred_.resize(size_t(mesh_->num_bonds()));
      int64_t nf = 0;
      SHARDMESH_RETURN_IF_ERROR(cu(sess_->InferBreaks(infer.threshold, inferred_.data(), &nf)));
      SHARDMESH_RETURN_IF_ERROR(cu(sess_->BreakBonds(inferred_.data(), nf)));
      if (infer.found) infer.found->assign(inferred_.begin(), inferred_.begin() + nf);
      for (int64_t k = 0; k < nf; ++k) {
        bond_broken_[inferred_[size_t(k)]] = 1;
        new_bonds.push_back(inferred_[size_t(k)]);
      }
      stats_.infer_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - ti).count();
    }
    std::vector<int32_t> new_edges;
    for (int32_t b : new_bonds) {
      const int32_t e = mesh_->bond_edge[b];
      if (e >= 0 && !edge_broken_[e]) {
        edge_broken_[e] = 1;
        new_edges.push_back(e);
      }
    }
    if (opt_.method == TransformMethod::PerComponent) {
      SHARDMESH_RETURN_IF_ERROR(cu(sess_->FitComponents(relabel_ || !new_bonds.empty())));
      relabel_ = false;
    } else {
      SHARDMESH_RETURN_IF_ERROR(cu(sess_->FitRotations(opt_.method == TransformMethod::PerParticle ? 0 : 2)));
    }
    int64_t rd = 0;
    SHARDMESH_RETURN_IF_ERROR(cu(sess_->BreakEdges(new_edges.data(), int64_t(new_edges.size()), &rd)));
    stats_.tets_rederived = rd;
    SHARDMESH_RETURN_IF_ERROR(cu(sess_->TransformVertices()));
    if (sess_->version() != surface_.topology_version) {
      SHARDMESH_RETURN_IF_ERROR(CopyTopology(/*async=*/true));
      stats_.topology_changed = true;
    }
    const size_t V = size_t(sess_->num_vertices());
    pins_.Resize(surface_.positions, 3 * V);
    pins_.Resize(surface_.normals, 3 * V);
    SHARDMESH_RETURN_IF_ERROR(cu(sess_->DownloadFrame(surface_.positions.data(), surface_.normals.data())));
    if (!new_bonds.empty()) pieces_.Update(*mesh_, bond_broken_, new_bonds);  // while the device works
    SHARDMESH_RETURN_IF_ERROR(cu(sess_->Sync()));
    pieces_.Apply(&surface_, false);
    surface_.frame = frames_++;
    const cuda::StepTimes& tm = sess_->times();
    stats_.upload_ms = tm.upload_ms;
    stats_.topology_ms = new_edges.empty() ? 0.0 : tm.topology_ms;
    stats_.rotations_ms = tm.rotations_ms;
    stats_.positions_ms = tm.positions_ms;
    stats_.download_ms = tm.download_ms + tm.topology_download_ms;  // copy-engine time; overlaps compute
    return absl::OkStatus();
  }

  // The rest-space surface into surface_. Owner and rest point are append-only, so only the
  // vertices new since the last copy come down.
  Status CopyTopology(bool async = false) {
    const size_t V = size_t(sess_->num_vertices()), T = size_t(sess_->num_triangles());
    const int64_t v_from = int64_t(std::min(surface_.owner.size(), V));
    surface_.topology_version = sess_->version();
    pins_.Resize(surface_.owner, V);
    pins_.Resize(surface_.rest, 3 * V);
    pins_.Resize(surface_.indices, 3 * T);
    pins_.Resize(surface_.interior, T);
    return FromCuda(sess_->DownloadTopology(surface_.indices.data(), surface_.interior.data(), surface_.owner.data(),
                                            surface_.rest.data(), nullptr, v_from, async),
                    sess_->error());
  }

  // Surface buffers the device writes into, page-locked so that the downloads are asynchronous
  // DMA at full speed. They grow with 50% headroom; a buffer is unregistered before its vector
  // reallocates (and on destruction, before the vectors are freed: declared after surface_).
  class Pins {
   public:
    ~Pins() {
      for (void* p : ptrs_) cuda::Session::UnregisterHost(p);
    }
    template <class T>
    void Resize(std::vector<T>& v, size_t n) {
      if (n > v.capacity()) {
        Drop(v.data());
        v.reserve(n + n / 2);
        if (cuda::Session::RegisterHost(v.data(), v.capacity() * sizeof(T))) ptrs_.push_back(v.data());
      }
      v.resize(n);
    }

   private:
    void Drop(void* p) {
      auto it = std::find(ptrs_.begin(), ptrs_.end(), p);
      if (it == ptrs_.end()) return;
      cuda::Session::UnregisterHost(p);
      ptrs_.erase(it);
    }
    std::vector<void*> ptrs_;
  };

  std::shared_ptr<const RestMesh> mesh_;
  ExtractOptions opt_;
  std::vector<uint8_t> bond_broken_, edge_broken_;
  std::vector<int32_t> inferred_;  // InferBreaks' list (B entries of room)
  std::vector<int32_t> bfaces_, edge_em_off_, edge_em_;
  std::unique_ptr<cuda::Session> sess_;
  bool relabel_ = true;  // per-component: recompute the components at the next frame
  PieceTracker pieces_;
  Surface surface_;
  Pins pins_;  // after surface_: destroyed first
  FeedStats stats_;
  Status sticky_;
  int64_t frames_ = 0;
};

}  // namespace

StatusOr<std::unique_ptr<Extractor>> CreateCudaExtractor(std::shared_ptr<const RestMesh> mesh, ExtractOptions options,
                                                        size_t max_device_bytes) {
  if (cuda::DeviceCount() == 0) return FailedPrecondition("cuda backend requested, but no CUDA device is present");
  auto ex = std::make_unique<CudaExtractor>(std::move(mesh), std::move(options));
  SHARDMESH_RETURN_IF_ERROR(ex->Init(max_device_bytes));
  return std::unique_ptr<Extractor>(std::move(ex));
}

size_t CudaDeviceBytes(const Extractor& ex) {
  const auto* c = dynamic_cast<const CudaExtractor*>(&ex);
  return c ? c->DeviceBytes() : 0;
}

cuda::Session* CudaSessionOf(Extractor& ex) {
  auto* c = dynamic_cast<CudaExtractor*>(&ex);
  return c ? c->session() : nullptr;
}

#endif

}  // namespace shardmesh
