#include "client/lib/Client.h"

#include "wire/StatusMap.h"
#include "wire/Wire.h"

#include <fstream>
#include <numeric>
#include <sstream>
#include <thread>

namespace shardmesh::client {

using wire::EmitChunks;
using wire::FromGrpc;

namespace {
StatusOr<std::string> ReadPem(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return Unavailable("cannot read {}", path);
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}
}  // namespace

Client::Client(std::shared_ptr<grpc::Channel> channel, int64_t chunk_bytes)
    : channel_(std::move(channel)), stub_(v1::Shardmesh::NewStub(channel_)), chunk_bytes_(chunk_bytes) {}

StatusOr<std::unique_ptr<Client>> Client::Connect(const ConnectOptions& o) {
  std::shared_ptr<grpc::ChannelCredentials> creds = grpc::InsecureChannelCredentials();
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(-1);
  if (o.tls) {
    grpc::SslCredentialsOptions ssl;
    if (!o.root_ca.empty()) {
      SHARDMESH_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadPem(o.root_ca));
    }
    if (!o.client_cert.empty()) {
      SHARDMESH_ASSIGN_OR_RETURN(ssl.pem_cert_chain, ReadPem(o.client_cert));
      SHARDMESH_ASSIGN_OR_RETURN(ssl.pem_private_key, ReadPem(o.client_key));
    }
    creds = grpc::SslCredentials(ssl);
    if (!o.ssl_target_name.empty()) args.SetSslTargetNameOverride(o.ssl_target_name);
  }
  auto c = std::make_unique<Client>(grpc::CreateCustomChannel(o.target, creds, args));
  c->set_auth_key(o.auth_key);
  return c;
}

StatusOr<std::unique_ptr<Session>> Client::CreateSession(const SessionSpec& spec) {
  grpc::ClientContext ctx;
  if (!auth_key_.empty()) ctx.AddMetadata("x-shardmesh-auth-key", auth_key_);
  v1::SessionCreated resp;
  auto w = stub_->CreateSession(&ctx, &resp);
  v1::CreateMessage m;
  v1::CreateHeader* h = m.mutable_header();
  *h->mutable_options() = spec.options;
  h->mutable_options()->set_has_cut_t(!spec.cut_t.empty());
  h->set_num_particles(int64_t(spec.X.size()));
  h->set_num_tets(int64_t(spec.tets.size()));
  h->set_num_bonds(int64_t(spec.bonds.size()));
  h->set_num_cut_t(int64_t(spec.cut_t.size()));
  h->set_max_edge(spec.max_edge);
  h->set_mesh_file_bytes(int64_t(spec.mesh_file.size()));
  bool ok = w->Write(m);
  auto emit = [&](v1::Chunk&& c) {
    if (!ok) return;
    v1::CreateMessage cm;
    *cm.mutable_chunk() = std::move(c);
    ok = w->Write(cm);
  };
  EmitChunks(v1::ARRAY_REST_POSITIONS, spec.X.data(), int64_t(spec.X.size() * sizeof(Vec3d)), chunk_bytes_, emit);
  EmitChunks(v1::ARRAY_TETS, spec.tets.data(), int64_t(spec.tets.size() * sizeof(Tet)), chunk_bytes_, emit);
  EmitChunks(v1::ARRAY_BONDS, spec.bonds.data(), int64_t(spec.bonds.size() * sizeof(Edge)), chunk_bytes_, emit);
  EmitChunks(v1::ARRAY_CUT_T, spec.cut_t, chunk_bytes_, emit);
  EmitChunks(v1::ARRAY_MESH_FILE, spec.mesh_file.data(), int64_t(spec.mesh_file.size()), chunk_bytes_, emit);
  if (ok) {
    v1::CreateMessage e;
    e.mutable_end();
    ok = w->Write(e);
  }
  if (ok) w->WritesDone();
  SHARDMESH_RETURN_IF_ERROR(FromGrpc(w->Finish()));
  return std::make_unique<Session>(this, resp.session_id(), resp.token());
}

std::unique_ptr<Session> Client::Attach(const std::string& id, const std::string& token) {
  auto s = std::make_unique<Session>(this, id, token);
  s->set_last_received(-2);  // unknown: what the session served went to another client object
  return s;
}

StatusOr<v1::ListSessionsResponse> Client::ListSessions() {
  grpc::ClientContext ctx;
  if (!auth_key_.empty()) ctx.AddMetadata("x-shardmesh-auth-key", auth_key_);
  v1::ListSessionsResponse r;
  SHARDMESH_RETURN_IF_ERROR(FromGrpc(stub_->ListSessions(&ctx, {}, &r)));
  return r;
}

StatusOr<v1::ServerStats> Client::GetStats() {
  grpc::ClientContext ctx;
  v1::ServerStats r;
  SHARDMESH_RETURN_IF_ERROR(FromGrpc(stub_->GetStats(&ctx, {}, &r)));
  return r;
}

// -------------------------------------------------------------------------------------------

Session::Session(Client* client, std::string id, std::string token)
    : client_(client), id_(std::move(id)), token_(std::move(token)) {}

Session::~Session() {
  if (stream_) CancelStream();
}

namespace {
void Auth(grpc::ClientContext* ctx, const std::string& id, const std::string& token) {
  ctx->AddMetadata("x-shardmesh-session", id);
  ctx->AddMetadata("x-shardmesh-token", token);
}
}  // namespace

StatusOr<v1::SessionInfo> Session::Info() {
  grpc::ClientContext ctx;
  Auth(&ctx, id_, token_);
  v1::SessionInfo r;
  SHARDMESH_RETURN_IF_ERROR(FromGrpc(client_->stub().GetSession(&ctx, {}, &r)));
  return r;
}

Status Session::Close() {
  if (stream_) SHARDMESH_RETURN_IF_ERROR(CloseStream());
  grpc::ClientContext ctx;
  Auth(&ctx, id_, token_);
  v1::CloseSessionResponse r;
  return FromGrpc(client_->stub().CloseSession(&ctx, {}, &r));
}

StatusOr<int64_t> Session::OpenStream() {
  if (stream_) CancelStream();
  const bool had_stream = dropped_;  // the server frees the session when it has seen the drop
  dropped_ = false;
  SHARDMESH_ASSIGN_OR_RETURN(v1::SessionInfo info, Info());
  // After dropping our own stream the server frees the session asynchronously; wait for it.
  for (int tries = 0; had_stream && info.streaming() && tries < 400; ++tries) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    SHARDMESH_ASSIGN_OR_RETURN(info, Info());
  }
  ctx_ = std::make_unique<grpc::ClientContext>();
  Auth(ctx_.get(), id_, token_);
  // Resume: the surfaces of the frames after the last one received come first.
  if (last_received_ >= -1) ctx_->AddMetadata("x-shardmesh-resume-after", std::to_string(last_received_));
  stream_ = client_->stub().Stream(ctx_.get());
  finished_ = writes_closed_ = false;
  final_ = absl::OkStatus();
  last_ = Surface();
  return info.next_frame();
}

Status Session::WriteOrFail(const v1::FrameIn& m) {
  if (!stream_) return FailedPrecondition("session {}: no stream open", id_);
  if (writes_closed_) return FailedPrecondition("session {}: writes already closed", id_);
  if (!stream_->Write(m))
    return Unavailable("session {}: the stream is broken; ReceiveSurface returns the server's status", id_);
  return absl::OkStatus();
}

Status Session::SendFrame(int64_t frame, const float* positions, size_t num_floats,
                          const std::vector<int32_t>& broken) {
  return SendFrameMessages(frame, nullptr, positions, num_floats, broken);
}

Status Session::SendMovedFrame(int64_t frame, const std::vector<int32_t>& ids, const float* positions,
                               const std::vector<int32_t>& broken) {
  return SendFrameMessages(frame, &ids, positions, 3 * ids.size(), broken);
}

Status Session::SendFrameMessages(int64_t frame, const std::vector<int32_t>* ids, const float* positions,
                                  size_t num_floats, const std::vector<int32_t>& broken) {
  v1::FrameIn m;
  v1::FrameHeader* h = m.mutable_header();
  h->set_frame(frame);
  if (ids) h->set_moved_only(true);
  h->set_num_positions(ids ? int64_t(ids->size()) : int64_t(num_floats / 3));
  h->set_num_broken(int64_t(broken.size()));
  SHARDMESH_RETURN_IF_ERROR(WriteOrFail(m));
  Status st;
  auto emit = [&](v1::Chunk&& c) {
    if (!st.ok()) return;
    v1::FrameIn cm;
    *cm.mutable_chunk() = std::move(c);
    st = WriteOrFail(cm);
  };
  EmitChunks(v1::ARRAY_POSITIONS, positions, int64_t(num_floats * sizeof(float)), client_->chunk_bytes(), emit);
  if (ids) EmitChunks(v1::ARRAY_POSITION_IDS, *ids, client_->chunk_bytes(), emit);
  EmitChunks(v1::ARRAY_BROKEN_BONDS, broken, client_->chunk_bytes(), emit);
  SHARDMESH_RETURN_IF_ERROR(st);
  v1::FrameIn e;
  e.mutable_end();
  return WriteOrFail(e);
}

Status Session::FinishLocked() {
  if (!finished_) {
    finished_ = true;
    final_ = FromGrpc(stream_->Finish());
  }
  return final_;
}

Status Session::ReceiveSurface(Surface* out, SurfaceMeta* meta) {
  if (!stream_) return FailedPrecondition("session {}: no stream open", id_);
  auto next = [&](v1::FrameOut* m) { return stream_->Read(m); };
  if (!next(&msg_) || !msg_.has_header()) {
    std::lock_guard<std::mutex> l(finish_mu_);
    if (!finished_ && msg_.msg_case() != v1::FrameOut::MSG_NOT_SET && !msg_.has_header()) {
      while (next(&msg_)) {
      }
    }
    Status s = FinishLocked();
    if (s.ok()) return absl::OutOfRangeError(fmt::format("session {}: stream ended", id_));
    return s;
  }
  const v1::SurfaceHeader h = msg_.header();
  int64_t bytes = 0;
  Status s = DecodeSurface(h, next, &last_, out, &bytes);
  if (!s.ok()) return s;
  last_received_ = h.frame();
  if (meta) {
    meta->header = h;
    meta->bytes = bytes;
  }
  return absl::OkStatus();
}

Status Session::CloseWrites() {
  if (!stream_) return FailedPrecondition("session {}: no stream open", id_);
  if (!writes_closed_) {
    writes_closed_ = true;
    stream_->WritesDone();
  }
  return absl::OkStatus();
}

Status Session::CloseStream() {
  if (!stream_) return absl::OkStatus();
  SHARDMESH_RETURN_IF_ERROR(CloseWrites());
  v1::FrameOut m;
  while (stream_->Read(&m)) {
  }
  Status s;
  {
    std::lock_guard<std::mutex> l(finish_mu_);
    s = FinishLocked();
  }
  stream_.reset();
  ctx_.reset();
  return s;
}

void Session::CancelStream() {
  if (!stream_) return;
  ctx_->TryCancel();
  v1::FrameOut m;
  while (stream_->Read(&m)) {
  }
  {
    std::lock_guard<std::mutex> l(finish_mu_);
    (void)FinishLocked();
  }
  stream_.reset();
  ctx_.reset();
  dropped_ = true;
}

// -------------------------------------------------------------------------------------------

Status DecodeSurface(const v1::SurfaceHeader& h, const std::function<bool(v1::FrameOut*)>& next, Surface* last,
                     Surface* out, int64_t* bytes) {
  const int64_t V = h.num_vertices(), T = h.num_triangles();
  if (V < 0 || T < 0) return InvalidArgument("surface of frame {}: negative counts", h.frame());
  const bool soup = h.form() == v1::OUTPUT_SOUP;
  const bool topo = soup || h.has_topology();
  if (!topo && !last->owner.size() && V > 0)
    return FailedPrecondition("surface of frame {}: no topology sent and none received before", h.frame());
  out->frame = h.frame();
  out->topology_version = h.topology_version();
  struct Dst {
    v1::ArrayId id;
    char* p;
    int64_t size, got;
    bool required;
  };
  out->positions.resize(size_t(3 * V));
  out->normals.resize(size_t(3 * V));
  std::vector<Dst> dst = {{v1::ARRAY_VERTICES, reinterpret_cast<char*>(out->positions.data()), 12 * V, 0, true},
                          {v1::ARRAY_NORMALS, reinterpret_cast<char*>(out->normals.data()), 12 * V, 0, true}};
  bool rest_seen = false;
  if (topo) {
    out->owner.resize(size_t(V));
    out->interior.resize(size_t(T));
    dst.push_back({v1::ARRAY_OWNER, reinterpret_cast<char*>(out->owner.data()), 4 * V, 0, true});
    dst.push_back({v1::ARRAY_FLAGS, reinterpret_cast<char*>(out->interior.data()), T, 0, true});
    if (!soup) {
      out->indices.resize(size_t(3 * T));
      dst.push_back({v1::ARRAY_INDICES, reinterpret_cast<char*>(out->indices.data()), 12 * T, 0, true});
    }
  }
  if (h.has_piece()) {
    out->piece.resize(size_t(V));
    dst.push_back({v1::ARRAY_PIECE, reinterpret_cast<char*>(out->piece.data()), 4 * V, 0, true});
  }
  int64_t total = 0;
  v1::FrameOut m;
  for (;;) {
    if (!next(&m)) return Unavailable("surface of frame {}: stream ended inside the surface", h.frame());
    if (m.has_end()) break;
    if (!m.has_chunk()) return InvalidArgument("surface of frame {}: unexpected message inside the surface", h.frame());
    const v1::Chunk& c = m.chunk();
    if (c.array() == v1::ARRAY_REST && c.offset() == 0 && !rest_seen) {
      rest_seen = true;
      out->rest.resize(size_t(3 * V));
      dst.push_back({v1::ARRAY_REST, reinterpret_cast<char*>(out->rest.data()), 12 * V, 0, true});
    }
    Dst* d = nullptr;
    for (auto& x : dst)
      if (x.id == c.array()) d = &x;
    if (!d) return InvalidArgument("surface of frame {}: unexpected array {}", h.frame(), wire::ArrayName(c.array()));
    const int64_t n = int64_t(c.data().size());
    if (int64_t(c.offset()) != d->got || d->got + n > d->size)
      return InvalidArgument("surface of frame {}: chunk of {} at offset {} does not fit", h.frame(),
                             wire::ArrayName(c.array()), c.offset());
    std::memcpy(d->p + d->got, c.data().data(), size_t(n));
    d->got += n;
    total += n;
  }
  for (const auto& x : dst)
    if (x.required && x.got != x.size)
      return InvalidArgument("surface of frame {}: {} has {} of {} bytes", h.frame(), wire::ArrayName(x.id), x.got,
                             x.size);
  if (soup) {
    out->indices.resize(size_t(3 * T));
    std::iota(out->indices.begin(), out->indices.end(), 0u);
  }
  if (h.has_piece()) {
    if (!soup) last->piece = out->piece;
  } else {
    out->piece = last->piece;
  }
  if (!topo) {
    out->owner = last->owner;
    out->interior = last->interior;
    out->indices = last->indices;
    out->rest = last->rest;
  } else if (!soup) {
    if (!rest_seen) out->rest.clear();
    last->owner = out->owner;
    last->interior = out->interior;
    last->indices = out->indices;
    last->rest = out->rest;
  }
  if (bytes) *bytes = total;
  return absl::OkStatus();
}

}  // namespace shardmesh::client
