#include "client/lib/ServiceSink.h"

namespace shardmesh::client {

v1::SessionOptions ToWireOptions(const ExtractOptions& o) {
  v1::SessionOptions w;
  w.set_method(o.method == TransformMethod::PerParticle    ? v1::TRANSFORM_PER_PARTICLE
               : o.method == TransformMethod::PerComponent ? v1::TRANSFORM_PER_COMPONENT
                                                           : v1::TRANSFORM_TRANSLATION);
  w.set_f3(o.f3 == F3Set::Six ? v1::F3_SIX : v1::F3_THREE);
  w.set_output(v1::OUTPUT_INDEXED);
  w.set_send_rest(true);
  return w;
}

ServiceSink::ServiceSink(Client* client, v1::SessionOptions options, SurfaceFn on_surface)
    : client_(client), options_(std::move(options)), on_surface_(std::move(on_surface)) {}

ServiceSink::~ServiceSink() {
  if (session_ && session_->stream_open()) session_->CancelStream();
  if (receiver_.joinable()) receiver_.join();
}

Status ServiceSink::Begin(std::shared_ptr<const RestMesh> mesh, const sim::Model&) {
  SessionSpec spec;
  spec.X = mesh->X;
  spec.tets = mesh->tets;
  spec.bonds = mesh->bonds;
  spec.options = options_;
  SHARDMESH_ASSIGN_OR_RETURN(session_, client_->CreateSession(spec));
  SHARDMESH_ASSIGN_OR_RETURN(int64_t next, session_->OpenStream());
  if (next != 0) return Internal("new session {} starts at frame {}, not 0", session_->id(), next);
  receiver_ = std::thread([this] { Receive(); });
  return absl::OkStatus();
}

void ServiceSink::Receive() {
  for (;;) {
    Surface s;
    SurfaceMeta meta;
    Status st = session_->ReceiveSurface(&s, &meta);
    if (absl::IsOutOfRange(st)) return;  // the stream ended after CloseWrites
    if (!st.ok()) {
      recv_status_ = st;
      return;
    }
    bytes_ += meta.bytes;
    const auto& t = meta.header.times();
    mesh_ms_ += t.topology_ms() + t.rotations_ms() + t.positions_ms();
    if (on_surface_) {
      st = on_surface_(s);
      if (!st.ok()) {
        recv_status_ = st;
        session_->CancelStream();
        return;
      }
    }
  }
}

Status ServiceSink::Consume(const sim::FrameMsg& f) {
  if (!session_) return FailedPrecondition("service sink: Consume before Begin");
  Status st = session_->SendFrame(f.frame, f.positions.data(), f.positions.size(), f.broken_bonds);
  if (!st.ok() && !recv_status_.ok()) return recv_status_;
  return st;
}

Status ServiceSink::Finish() {
  if (!session_) return absl::OkStatus();
  Status w = session_->CloseWrites();
  if (receiver_.joinable()) receiver_.join();
  SHARDMESH_RETURN_IF_ERROR(recv_status_);
  SHARDMESH_RETURN_IF_ERROR(w);
  Status end = session_->CloseStream();
  if (!end.ok() && !absl::IsOutOfRange(end)) return end;
  return session_->Close();
}

}  // namespace shardmesh::client
