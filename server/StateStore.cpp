#include "server/StateStore.h"

#include "core/extract/FrameChecks.h"
#include "core/io/H5.h"
#include "core/io/SurfaceWriter.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <deque>
#include <map>
#include <set>
#include <filesystem>
#include <limits>

namespace shardmesh::server {

namespace fs = std::filesystem;

namespace {
// State files: private and durable.
const AtomicWriteOptions kStateFile{0600, true};

Status MakePrivateDir(const fs::path& p) {
  std::error_code ec;
  if (fs::exists(p, ec) && !fs::is_directory(p, ec)) return FailedPrecondition("{} is not a folder", p.string());
  fs::create_directories(p, ec);
  if (ec) return FailedPrecondition("cannot create folder {}: {}", p.string(), ec.message());
  fs::permissions(p, fs::perms::owner_all, fs::perm_options::replace, ec);
  if (ec) return FailedPrecondition("cannot make folder {} private (0700): {}", p.string(), ec.message());
  return absl::OkStatus();
}
}  // namespace

StatusOr<std::unique_ptr<StateStore>> StateStore::Open(const std::string& dir) {
  Status s = MakePrivateDir(dir);
  if (!s.ok()) return FailedPrecondition("--state-dir {}: {}", dir, std::string(s.message()));
  const std::string probe = (fs::path(dir) / ".write-probe").string();
  s = WriteFileAtomically(probe, "shardmesh", kStateFile);
  if (!s.ok()) return FailedPrecondition("--state-dir {}: state files cannot be written: {}", dir, std::string(s.message()));
  std::error_code ec;
  fs::remove(probe, ec);
  return std::make_unique<StateStore>(dir);
}

Status StateStore::SaveSpec(const Session& s) const {
  const Session::Spec& sp = s.spec();
  const RestMesh& m = *sp.mesh;
  if (Status d = MakePrivateDir(fs::path(dir_) / sp.id); !d.ok())
    return Unavailable("state dir {}: session {}: {}", dir_, sp.id, std::string(d.message()));
  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::CreateInMemory("spec.h5 of session " + sp.id));
  const h5::WriteOptions raw{0, 0};
  SHARDMESH_RETURN_IF_ERROR(f.Write<double>("/X", &m.X[0].x, {int64_t(m.X.size()), 3}, raw));
  if (!m.tets.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<int32_t>("/tets", m.tets[0].data(), {int64_t(m.tets.size()), 4}, raw));
  if (!m.bonds.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<int32_t>("/bonds", m.bonds[0].data(), {int64_t(m.bonds.size()), 2}, raw));
  if (!sp.cut_t.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<float>("/cut_t", sp.cut_t, {int64_t(sp.cut_t.size())}, raw));
  const std::string opts = sp.options.SerializeAsString();
  std::vector<uint8_t> ob(opts.begin(), opts.end());
  if (ob.empty()) ob.push_back(0);  // an all-default message serializes to nothing; 0 bytes = tag 0 guard below
  SHARDMESH_RETURN_IF_ERROR(f.Write<uint8_t>("/options", ob, {int64_t(ob.size())}, raw));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "options_bytes", int64_t(opts.size())));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "token_sha256", sp.token_sha256));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "created", int64_t(std::chrono::duration_cast<std::chrono::seconds>(
                                                             std::chrono::system_clock::now().time_since_epoch())
                                                             .count())));
  SHARDMESH_ASSIGN_OR_RETURN(std::string bytes, f.Image());
  return WriteFileAtomically((fs::path(dir_) / sp.id / "spec.h5").string(), bytes, kStateFile);
}

Status StateStore::SaveState(const Session& s) const {
  const Session::Persisted p = s.SaveState();
  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::CreateInMemory("state.h5 of session " + s.id()));
  const h5::WriteOptions raw{0, 0};
  const int64_t n = s.spec().mesh->num_particles();
  if (!p.extractor.rotations.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<float>("/rotations", p.extractor.rotations,
                                             {int64_t(p.extractor.rotations.size() / 4), 4}, raw));
  if (!p.extractor.bond_broken.empty())
    SHARDMESH_RETURN_IF_ERROR(
        f.Write<uint8_t>("/bond_broken", p.extractor.bond_broken, {int64_t(p.extractor.bond_broken.size())}, raw));
  if (!p.extractor.vertex_keys.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<int64_t>("/vertex_keys", p.extractor.vertex_keys,
                                               {int64_t(p.extractor.vertex_keys.size())}, raw));
  if (!p.broken.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<uint8_t>("/broken", p.broken, {int64_t(p.broken.size())}, raw));
  if (!p.last_positions.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<float>("/positions", p.last_positions, {n, 3}, raw));
  if (!p.extractor.pieces.empty()) {
    SHARDMESH_RETURN_IF_ERROR(
        f.Write<int32_t>("/pieces", p.extractor.pieces, {int64_t(p.extractor.pieces.size())}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "next_piece", int64_t(p.extractor.next_piece)));
  }
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "next_frame", p.next_frame));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "extractor_frames", p.extractor.frames));
  SHARDMESH_ASSIGN_OR_RETURN(std::string bytes, f.Image());
  return WriteFileAtomically((fs::path(dir_) / s.id() / "state.h5").string(), bytes, kStateFile);
}

namespace {
std::string TopologyName(uint64_t topology_version, uint64_t pieces_version) {
  return fmt::format("topology_{}_{}.h5", topology_version, pieces_version);
}
std::string TopologyName(const Surface& t) { return TopologyName(t.topology_version, t.pieces_version); }
}  // namespace

Status StateStore::SaveKept(const Session& s) const {
  const auto& kept = s.kept();
  const fs::path folder = fs::path(dir_) / s.id() / "kept";
  std::error_code ec;
  if (kept.empty()) {
    fs::remove_all(folder, ec);
    return absl::OkStatus();
  }
  fs::create_directories(folder, ec);
  if (ec) return Unavailable("{}: cannot create: {}", folder.string(), ec.message());
  fs::permissions(folder, fs::perms::owner_all, ec);
  const h5::WriteOptions raw{0, 0};
  const Session::Kept& k = kept.back();
  const Surface& t = *k.topology;
  const fs::path topo = folder / TopologyName(t);
  if (!fs::exists(topo)) {
    SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::CreateInMemory(topo.string()));
    const int64_t V = int64_t(t.owner.size()), T = int64_t(t.interior.size());
    SHARDMESH_RETURN_IF_ERROR(f.Write<uint32_t>("/indices", t.indices, {T, 3}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.Write<uint8_t>("/interior", t.interior, {T}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.Write<int32_t>("/owner", t.owner, {V}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.Write<int32_t>("/piece", t.piece, {int64_t(t.piece.size())}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.Write<float>("/rest", t.rest, {int64_t(t.rest.size() / 3), 3}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "topology_version", int64_t(t.topology_version)));
    SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "pieces_version", int64_t(t.pieces_version)));
    SHARDMESH_ASSIGN_OR_RETURN(std::string bytes, f.Image());
    SHARDMESH_RETURN_IF_ERROR(WriteFileAtomically(topo.string(), bytes, kStateFile));
  }
  {
    const fs::path path = folder / fmt::format("frame_{}.h5", k.header.frame());
    SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::CreateInMemory(path.string()));
    const std::string header = k.header.SerializeAsString();
    SHARDMESH_RETURN_IF_ERROR(
        f.Write<uint8_t>("/header", std::vector<uint8_t>(header.begin(), header.end()), {int64_t(header.size())}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.Write<float>("/positions", k.positions, {int64_t(k.positions.size() / 3), 3}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.Write<float>("/normals", k.normals, {int64_t(k.normals.size() / 3), 3}, raw));
    SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "topology_version", int64_t(t.topology_version)));
    SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "pieces_version", int64_t(t.pieces_version)));
    SHARDMESH_ASSIGN_OR_RETURN(std::string bytes, f.Image());
    SHARDMESH_RETURN_IF_ERROR(WriteFileAtomically(path.string(), bytes, kStateFile));
  }
  // Files the buffer no longer holds.
  std::set<std::string> keep;
  for (const Session::Kept& e : kept) {
    keep.insert(fmt::format("frame_{}.h5", e.header.frame()));
    keep.insert(TopologyName(*e.topology));
  }
  for (const auto& entry : fs::directory_iterator(folder, ec))
    if (!keep.count(entry.path().filename().string())) fs::remove(entry.path(), ec);
  return absl::OkStatus();
}

namespace {
// The resend buffer saved by SaveKept, for the frames before `next_frame`, oldest first.
StatusOr<std::deque<Session::Kept>> LoadKept(const fs::path& folder, int64_t next_frame) {
  std::deque<Session::Kept> out;
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) return out;
  std::map<int64_t, fs::path> frames;
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    const std::string name = entry.path().filename().string();
    long long f = -1;
    if (std::sscanf(name.c_str(), "frame_%lld.h5", &f) == 1 && f >= 0 && f < next_frame) frames[f] = entry.path();
  }
  std::map<std::string, std::shared_ptr<const Surface>> topologies;
  for (const auto& [frame, path] : frames) {
    SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::Open(path.string()));
    Session::Kept k;
    SHARDMESH_ASSIGN_OR_RETURN(std::vector<uint8_t> header, f.Read<uint8_t>("/header"));
    if (!k.header.ParseFromArray(header.data(), int(header.size())) || k.header.frame() != frame)
      return InvalidArgument("{}: the surface header does not read back", path.string());
    SHARDMESH_ASSIGN_OR_RETURN(k.positions, f.Read<float>("/positions"));
    SHARDMESH_ASSIGN_OR_RETURN(k.normals, f.Read<float>("/normals"));
    SHARDMESH_ASSIGN_OR_RETURN(const int64_t tv, f.ReadIntAttr("/", "topology_version"));
    SHARDMESH_ASSIGN_OR_RETURN(const int64_t pv, f.ReadIntAttr("/", "pieces_version"));
    const std::string tname = TopologyName(uint64_t(tv), uint64_t(pv));
    auto it = topologies.find(tname);
    if (it == topologies.end()) {
      SHARDMESH_ASSIGN_OR_RETURN(h5::File tf, h5::File::Open((folder / tname).string()));
      auto t = std::make_shared<Surface>();
      t->topology_version = uint64_t(tv);
      t->pieces_version = uint64_t(pv);
      SHARDMESH_ASSIGN_OR_RETURN(t->indices, tf.Read<uint32_t>("/indices"));
      SHARDMESH_ASSIGN_OR_RETURN(t->interior, tf.Read<uint8_t>("/interior"));
      SHARDMESH_ASSIGN_OR_RETURN(t->owner, tf.Read<int32_t>("/owner"));
      SHARDMESH_ASSIGN_OR_RETURN(t->piece, tf.Read<int32_t>("/piece"));
      SHARDMESH_ASSIGN_OR_RETURN(t->rest, tf.Read<float>("/rest"));
      it = topologies.emplace(tname, std::move(t)).first;
    }
    if (k.positions.size() != 3 * it->second->owner.size() || k.normals.size() != k.positions.size())
      return InvalidArgument("{}: its arrays do not match the topology {}", path.string(), tname);
    k.topology = it->second;
    out.push_back(std::move(k));
  }
  return out;
}
}  // namespace

void StateStore::Remove(const std::string& id) const {
  std::error_code ec;
  fs::remove_all(fs::path(dir_) / id, ec);
}

StatusOr<std::shared_ptr<Session>> StateStore::Load(const std::string& id, WorkerPool* pool, BackendChoice backend) const {
  const fs::path folder = fs::path(dir_) / id;
  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::Open((folder / "spec.h5").string()));
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<double> X, f.Read<double>("/X", nullptr, 2, {3}));
  std::vector<Vec3d> Xv(X.size() / 3);
  for (size_t i = 0; i < Xv.size(); ++i) Xv[i] = {X[3 * i], X[3 * i + 1], X[3 * i + 2]};
  std::vector<Tet> tets;
  if (f.Has("/tets")) {
    SHARDMESH_ASSIGN_OR_RETURN(std::vector<int32_t> t, f.Read<int32_t>("/tets", nullptr, 2, {4}));
    tets.resize(t.size() / 4);
    for (size_t k = 0; k < tets.size(); ++k) tets[k] = {t[4 * k], t[4 * k + 1], t[4 * k + 2], t[4 * k + 3]};
  }
  std::vector<Edge> bonds;
  if (f.Has("/bonds")) {
    SHARDMESH_ASSIGN_OR_RETURN(std::vector<int32_t> b, f.Read<int32_t>("/bonds", nullptr, 2, {2}));
    bonds.resize(b.size() / 2);
    for (size_t k = 0; k < bonds.size(); ++k) bonds[k] = {b[2 * k], b[2 * k + 1]};
  }
  Session::Spec spec;
  spec.id = id;
  bool rewrite_spec = false;
  if (f.HasAttr("/", "token_sha256")) {
    SHARDMESH_ASSIGN_OR_RETURN(spec.token_sha256, f.ReadStringAttr("/", "token_sha256"));
  } else {  // spec.h5 written before tokens were stored as hashes: hash it, and rewrite below
    SHARDMESH_ASSIGN_OR_RETURN(const std::string token, f.ReadStringAttr("/", "token"));
    spec.token_sha256 = TokenHash(token);
    rewrite_spec = true;
  }
  SHARDMESH_ASSIGN_OR_RETURN(int64_t ob, f.ReadIntAttr("/", "options_bytes"));
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<uint8_t> opts, f.Read<uint8_t>("/options"));
  if (ob < 0 || ob > int64_t(opts.size()) ||
      !spec.options.ParseFromArray(opts.data(), int(ob)))
    return InvalidArgument("{}: /options is not a SessionOptions message", (folder / "spec.h5").string());
  if (f.Has("/cut_t")) {
    SHARDMESH_ASSIGN_OR_RETURN(spec.cut_t, f.Read<float>("/cut_t"));
  }
  SHARDMESH_ASSIGN_OR_RETURN(RestMesh mesh, FinalizeRestMesh(std::move(Xv), std::move(tets), std::move(bonds)));
  spec.mesh = std::make_shared<const RestMesh>(std::move(mesh));
  spec.notes.push_back("restored from " + folder.string());
  spec.backend = backend;
  SHARDMESH_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Session::Create(std::move(spec), pool));
  if (rewrite_spec) SHARDMESH_RETURN_IF_ERROR(SaveSpec(*s));
  if (fs::exists(folder / "state.h5")) {
    SHARDMESH_ASSIGN_OR_RETURN(h5::File st, h5::File::Open((folder / "state.h5").string()));
    Session::Persisted p;
    if (st.Has("/rotations")) {
      SHARDMESH_ASSIGN_OR_RETURN(p.extractor.rotations, st.Read<float>("/rotations"));
      // N x 9 matrices in state dirs written before the state held the quaternions themselves
      if (p.extractor.rotations.size() == 9 * size_t(s->spec().mesh->num_particles())) {
        SHARDMESH_ASSIGN_OR_RETURN(p.extractor.rotations, QuatFloatsFromMatrices(p.extractor.rotations));
      }
    }
    if (st.Has("/bond_broken")) {
      SHARDMESH_ASSIGN_OR_RETURN(p.extractor.bond_broken, st.Read<uint8_t>("/bond_broken"));
    }
    if (st.Has("/vertex_keys")) {
      SHARDMESH_ASSIGN_OR_RETURN(p.extractor.vertex_keys, st.Read<int64_t>("/vertex_keys"));
    }
    if (st.Has("/broken")) {
      SHARDMESH_ASSIGN_OR_RETURN(p.broken, st.Read<uint8_t>("/broken"));
    }
    if (st.Has("/positions")) {
      SHARDMESH_ASSIGN_OR_RETURN(p.last_positions, st.Read<float>("/positions"));
    }
    if (st.Has("/pieces")) {  // state files written before pieces existed have none
      SHARDMESH_ASSIGN_OR_RETURN(p.extractor.pieces, st.Read<int32_t>("/pieces"));
      SHARDMESH_ASSIGN_OR_RETURN(const int64_t next_piece, st.ReadIntAttr("/", "next_piece"));
      if (next_piece < 0 || next_piece > std::numeric_limits<int32_t>::max())
        return InvalidArgument("{}: next_piece {} is out of range", (folder / "state.h5").string(), next_piece);
      p.extractor.next_piece = int32_t(next_piece);
    }
    SHARDMESH_ASSIGN_OR_RETURN(p.next_frame, st.ReadIntAttr("/", "next_frame"));
    SHARDMESH_ASSIGN_OR_RETURN(p.extractor.frames, st.ReadIntAttr("/", "extractor_frames"));
    SHARDMESH_RETURN_IF_ERROR(s->RestoreState(p));
    // The surfaces a client may not have received yet; without them the session still loads,
    // and a resume before them is refused (OUT_OF_RANGE) as for any surface no longer kept.
    auto kept = LoadKept(folder / "kept", p.next_frame);
    if (kept.ok())
      s->RestoreKept(*std::move(kept));
    else
      spdlog::warn("session {}: the surfaces kept for a resume did not load: {}", id, kept.status().ToString());
  }
  return s;
}

std::vector<std::shared_ptr<Session>> StateStore::LoadAll(WorkerPool* pool, BackendChoice backend,
                                                          std::vector<std::string>* errors) const {
  std::vector<std::shared_ptr<Session>> out;
  std::error_code ec;
  if (!fs::is_directory(dir_, ec)) return out;
  for (const auto& e : fs::directory_iterator(dir_, ec)) {
    if (!e.is_directory()) continue;
    const std::string id = e.path().filename().string();
    if (!fs::exists(e.path() / "spec.h5")) continue;
    auto s = Load(id, pool, backend);
    if (s.ok())
      out.push_back(*std::move(s));
    else if (errors)
      errors->push_back(id + ": " + std::string(s.status().message()));
  }
  return out;
}

}  // namespace shardmesh::server
