#include "server/Service.h"

#include "core/io/Cache.h"
#include "core/io/RestMeshFile.h"
#include "wire/StatusMap.h"
#include "wire/Wire.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <random>

namespace shardmesh::server {

using wire::ArrayAssembler;
using wire::ToGrpc;

namespace {
using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

std::string Meta(const grpc::CallbackServerContext* ctx, const char* key) {
  const auto& md = ctx->client_metadata();
  auto it = md.find(key);
  return it == md.end() ? std::string() : std::string(it->second.data(), it->second.size());
}

grpc::ServerUnaryReactor* Respond(grpc::CallbackServerContext* ctx, const grpc::Status& s) {
  auto* r = ctx->DefaultReactor();
  r->Finish(s);
  return r;
}
}  // namespace

// ------------------------------------------------------------------------------------------
// CreateSession: a client-streaming reactor. Chunks are copied into the announced buffers; the
// mesh is built on the worker pool; Finish runs there.
class CreateReactor final : public grpc::ServerReadReactor<grpc::ByteBuffer> {
 public:
  CreateReactor(Service* svc, grpc::CallbackServerContext* ctx, grpc::ByteBuffer* resp)
      : svc_(svc), ctx_(ctx), resp_bytes_(resp), asm_(svc->limits().max_chunk_bytes) {
    if (Status a = svc->CheckAuthKey(ctx); !a.ok()) {
      Fail(a);
      return;
    }
    if (Status p = svc->BeginPendingCreate(this); !p.ok()) {
      Fail(p);
      return;
    }
    counted_ = true;
    StartRead(&bytes_);
  }
  ~CreateReactor() override {
    if (counted_) svc_->EndPendingCreate(this, pending_bytes_);
  }
  /// A create with no message for longer than `limit_s` (a client that announced a session and
  /// stopped): takes the call's end for FailStalled and returns true. Nothing else ends it
  /// then, so it stays alive until FailStalled (called by the reaper without its lock).
  bool TakeStall(double limit_s) {
    std::lock_guard<std::mutex> l(mu_);
    if (finished_ || building_) return false;
    stalled_s_ = std::chrono::duration<double>(Clock::now() - t_last_).count();
    if (stalled_s_ <= limit_s) return false;
    finished_ = true;
    return true;
  }
  void FailStalled() {
    const Status s = absl::DeadlineExceededError(
        fmt::format("create stream: no message for {:.0f} s before its CreateEnd", stalled_s_));
    svc_->CountRejected();
    spdlog::warn("CreateSession from {} rejected: {}", ctx_->peer(), s.ToString());
    Finish(ToGrpc(s));
  }
  void OnReadDone(bool ok) override {
    {
      std::lock_guard<std::mutex> l(mu_);
      if (finished_) return;  // failed meanwhile (a stall): this read ended with the call
      t_last_ = Clock::now();
    }
    if (!ok) return Fail(InvalidArgument("create stream ended before its CreateEnd message"));
    ++messages_;
    Status s = wire::ParseMessage(&bytes_, &msg_, fmt::format("create stream message {}", messages_));
    if (s.ok()) s = Consume();
    if (!s.ok()) return Fail(s);
    if (done_reading_) return Build();
    StartRead(&bytes_);
  }
  void OnDone() override { delete this; }

 private:
  std::mutex mu_;              // finished_, building_, t_last_: reads and the stall check race
  bool finished_ = false, building_ = false;
  double stalled_s_ = 0;
  Clock::time_point t_last_ = Clock::now();
  bool counted_ = false;       // counted among the server's unfinished creates
  int64_t pending_bytes_ = 0;  // the arrays' bytes, counted against the memory bound until done
  Status Consume() {
    switch (msg_.msg_case()) {
      case v1::CreateMessage::kHeader: return Header(msg_.header());
      case v1::CreateMessage::kChunk:
        if (!have_header_) return InvalidArgument("create stream: a chunk came before the CreateHeader");
        SHARDMESH_RETURN_IF_ERROR(asm_.Add(msg_.chunk()));
        return svc_->CheckPendingCreates();
      case v1::CreateMessage::kEnd:
        if (!have_header_) return InvalidArgument("create stream: CreateEnd came before the CreateHeader");
        SHARDMESH_RETURN_IF_ERROR(asm_.Complete());
        done_reading_ = true;
        return absl::OkStatus();
      default: return InvalidArgument("create stream: empty CreateMessage");
    }
  }
  Status Header(const v1::CreateHeader& h) {
    if (have_header_) return InvalidArgument("create stream: a second CreateHeader");
    have_header_ = true;
    header_ = h;
    const Limits& L = svc_->limits();
    if (h.num_particles() < 0 || h.num_tets() < 0 || h.num_bonds() < 0 || h.mesh_file_bytes() < 0 || h.num_cut_t() < 0)
      return InvalidArgument("CreateHeader: negative count (particles {}, tets {}, bonds {}, mesh_file_bytes {}, cut_t {})",
                             h.num_particles(), h.num_tets(), h.num_bonds(), h.mesh_file_bytes(), h.num_cut_t());
    if (h.mesh_file_bytes() > 0 && (h.num_particles() > 0 || h.num_tets() > 0 || h.num_bonds() > 0))
      return InvalidArgument("CreateHeader: give either a rest-mesh file (mesh_file_bytes) or particles, not both");
    if (h.mesh_file_bytes() > L.max_memory_bytes / 4)
      return ResourceExhausted("CreateHeader.mesh_file_bytes: {} bytes exceed the server's limit of {}",
                               h.mesh_file_bytes(), L.max_memory_bytes / 4);
    if (h.num_particles() == 0 && h.mesh_file_bytes() == 0)
      return InvalidArgument("CreateHeader.num_particles: a session needs particles or a rest-mesh file");
    if (h.num_particles() > L.max_particles)
      return ResourceExhausted("CreateHeader.num_particles: {} particles exceed the server's limit of {}",
                               h.num_particles(), L.max_particles);
    if (h.num_tets() > L.max_tets)
      return ResourceExhausted("CreateHeader.num_tets: {} tets exceed the server's limit of {}", h.num_tets(),
                               L.max_tets);
    if (h.num_bonds() > 64 * std::max<int64_t>(h.num_particles(), 1))
      return ResourceExhausted("CreateHeader.num_bonds: {} bonds, more than 64 per particle", h.num_bonds());
    if (h.options().has_cut_t() != (h.num_cut_t() > 0))
      return InvalidArgument("CreateHeader: options.has_cut_t is {} but num_cut_t is {}", h.options().has_cut_t(),
                             h.num_cut_t());
    if (h.num_cut_t() > 0 && h.num_tets() == 0)
      return InvalidArgument("CreateHeader.num_cut_t: per-edge cut points need explicit tets (the edges must be known)");
    if (!std::isfinite(h.max_edge()) || h.max_edge() < 0)
      return InvalidArgument("CreateHeader.max_edge: {} must be finite and >= 0", h.max_edge());
    SHARDMESH_RETURN_IF_ERROR(ToExtractOptions(h.options(), {}).status());
    const int64_t est_tets = h.num_tets() > 0 ? h.num_tets() : 7 * h.num_particles();
    SHARDMESH_RETURN_IF_ERROR(svc_->CheckCapacity(h.num_particles(), est_tets, h.num_bonds()));
    // The arrays grow as their chunks arrive (a header alone reserves nothing); the bytes of
    // every unfinished create count against the server's memory bound.
    auto grow = [this](auto& v) {
      return [this, &v](int64_t bytes) {
        using T = typename std::decay_t<decltype(v)>::value_type;
        const size_t n = size_t((bytes + int64_t(sizeof(T)) - 1) / int64_t(sizeof(T)));
        const int64_t before = int64_t(v.capacity() * sizeof(T));
        v.resize(n);
        pending_bytes_ += int64_t(v.capacity() * sizeof(T)) - before;
        svc_->AddPendingCreateBytes(int64_t(v.capacity() * sizeof(T)) - before);
        return reinterpret_cast<char*>(v.data());
      };
    };
    asm_.ExpectGrowing(v1::ARRAY_MESH_FILE, h.mesh_file_bytes(), grow(file_));
    asm_.ExpectGrowing(v1::ARRAY_REST_POSITIONS, h.num_particles() * int64_t(sizeof(Vec3d)), grow(X_));
    asm_.ExpectGrowing(v1::ARRAY_TETS, h.num_tets() * int64_t(sizeof(Tet)), grow(tets_));
    asm_.ExpectGrowing(v1::ARRAY_BONDS, h.num_bonds() * int64_t(sizeof(Edge)), grow(bonds_));
    asm_.ExpectGrowing(v1::ARRAY_CUT_T, h.num_cut_t() * int64_t(sizeof(float)), grow(cut_t_));
    return absl::OkStatus();
  }
  void Build() {
    {
      std::lock_guard<std::mutex> l(mu_);
      building_ = true;
    }
    svc_->pool()->Post([this] {
      Status s = DoBuild();
      if (!s.ok()) return Fail(s);
      if (!TakeFinish()) return;
      wire::SerializeMessage(resp_, resp_bytes_);
      Finish(grpc::Status::OK);
    });
  }
  // Whether this call may finish now (once only: a stall and a read can both end it).
  bool TakeFinish() {
    std::lock_guard<std::mutex> l(mu_);
    if (finished_) return false;
    finished_ = true;
    return true;
  }
  Status DoBuild() {
    CacheRest rest;
    rest.X = std::move(X_);
    rest.tets = std::move(tets_);
    rest.bonds = std::move(bonds_);
    rest.max_edge = header_.max_edge();
    for (size_t i = 0; i < rest.X.size(); ++i)
      for (int c = 0; c < 3; ++c)
        if (!std::isfinite(rest.X[i][c]))
          return InvalidArgument("ARRAY_REST_POSITIONS: particle {}: coordinate {} is not finite", i, "xyz"[c]);
    for (size_t k = 0; k < rest.bonds.size(); ++k)
      for (int c = 0; c < 2; ++c)
        if (rest.bonds[k][size_t(c)] < 0 || rest.bonds[k][size_t(c)] >= int32_t(rest.X.size()))
          return InvalidArgument("ARRAY_BONDS: bond {}: particle {} out of range [0, {})", k, rest.bonds[k][size_t(c)],
                                 rest.X.size());
    MeshReport report;
    double used_max_edge = 0;
    RestMesh mesh;
    if (!file_.empty()) {
      SHARDMESH_ASSIGN_OR_RETURN(mesh, RestMeshFromBytes(file_.data(), file_.size(), &report, nullptr, "ARRAY_MESH_FILE"));
      file_.clear();
      if (mesh.num_particles() > svc_->limits().max_particles)
        return ResourceExhausted("rest mesh: {} particles exceed the server's limit of {}", mesh.num_particles(),
                                 svc_->limits().max_particles);
      SHARDMESH_RETURN_IF_ERROR(svc_->CheckCapacity(mesh.num_particles(), mesh.num_tets(), mesh.num_bonds()));
    } else {
      SHARDMESH_ASSIGN_OR_RETURN(mesh, BuildRestMesh(rest, &report, &used_max_edge));
    }
    if (mesh.num_tets() == 0) return InvalidArgument("rest mesh: no tets (all {} particles were carved away)", mesh.num_particles());
    if (mesh.num_tets() > svc_->limits().max_tets)
      return ResourceExhausted("rest mesh: {} tets exceed the server's limit of {}", mesh.num_tets(),
                               svc_->limits().max_tets);
    Session::Spec spec;
    spec.id = svc_->NewId();
    spec.token = svc_->NewToken();
    spec.options = header_.options();
    spec.cut_t = std::move(cut_t_);
    spec.notes = report.notes;
    if (used_max_edge > 0) spec.notes.push_back(fmt::format("Delaunay carved with max edge {}", used_max_edge));
    spec.mesh = std::make_shared<const RestMesh>(std::move(mesh));
    spec.backend = svc_->backend();
    SHARDMESH_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Session::Create(std::move(spec), svc_->pool()));
    if (svc_->store()) SHARDMESH_RETURN_IF_ERROR(svc_->store()->SaveSpec(*s));
    SHARDMESH_RETURN_IF_ERROR(svc_->Register(s));
    resp_.set_session_id(s->id());
    resp_.set_token(s->token());
    *resp_.mutable_info() = s->Info();
    spdlog::info("session {} created: {} particles, {} tets, {} bonds, method {}, output {}", s->id(),
                 s->spec().mesh->num_particles(), s->spec().mesh->num_tets(), s->spec().mesh->num_bonds(),
                 v1::TransformMethod_Name(s->spec().options.method()), v1::OutputForm_Name(s->spec().options.output()));
    return absl::OkStatus();
  }
  void Fail(const Status& s) {
    if (!TakeFinish()) return;
    svc_->CountRejected();
    spdlog::warn("CreateSession from {} rejected: {}", ctx_->peer(), s.ToString());
    Finish(ToGrpc(s));
  }

  Service* svc_;
  grpc::CallbackServerContext* ctx_;
  grpc::ByteBuffer* resp_bytes_;  // the call's response, serialized from resp_ when OK
  v1::SessionCreated resp_;
  grpc::ByteBuffer bytes_;         // the message read, parsed into msg_
  v1::CreateMessage msg_;
  int64_t messages_ = 0;
  v1::CreateHeader header_;
  bool have_header_ = false, done_reading_ = false;
  ArrayAssembler asm_;
  std::vector<Vec3d> X_;
  std::vector<Tet> tets_;
  std::vector<Edge> bonds_;
  std::vector<float> cut_t_;
  std::string file_;
};

// ------------------------------------------------------------------------------------------
// Stream: the frame pipeline of one session.
class StreamReactor final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  StreamReactor(Service* svc, grpc::CallbackServerContext* ctx) : svc_(svc), ctx_(ctx) {
    auto s = svc->Authenticate(ctx);
    if (!s.ok()) {
      svc_->CountRejected();
      finished_ = true;
      Finish(ToGrpc(s.status()));
      return;
    }
    if (!(*s)->TryAttach()) {
      svc_->CountRejected();
      finished_ = true;
      Finish(ToGrpc(FailedPrecondition("session {} already has a stream attached", (*s)->id())));
      return;
    }
    session_ = *s;
    expected_ = session_->next_frame();
    svc_->StreamStarted(this);
    registered_ = true;
    spdlog::info("session {}: stream opened by {} at frame {}", session_->id(), ctx_->peer(), expected_);
    std::lock_guard<std::recursive_mutex> l(mu_);
    // A client that resumes names the last frame whose surface it holds: the surfaces after it
    // are sent again first (the session's resend buffer), before any new frame's.
    const std::string resume = Meta(ctx, "x-shardmesh-resume-after");
    if (!resume.empty()) {
      char* end = nullptr;
      const long long after = std::strtoll(resume.c_str(), &end, 10);
      if (end == resume.c_str() || *end != '\0' || after < -1) {
        error_ = InvalidArgument("metadata x-shardmesh-resume-after: '{}' is not a frame number (-1 or more)", resume);
      } else {
        ++jobs_in_flight_;
        std::shared_ptr<Session> sess = session_;
        sess->strand().Post([this, sess, after] {
          std::vector<v1::FrameOut> msgs;
          Status st = sess->Resend(after, &enc_, svc_->limits().out_chunk_bytes, &msgs);
          JobDone(std::move(st), std::move(msgs), /*resend=*/true);
        });
      }
    }
    if (error_.ok()) {
      read_in_flight_ = true;
      StartRead(&in_bytes_);
    } else {
      grpc::Status fs;
      if (DecideFinishLocked(&fs)) DoFinish(fs);
    }
  }

  void OnReadDone(bool ok) override {
    bool finish = false;
    grpc::Status fs;
    {
      std::lock_guard<std::recursive_mutex> l(mu_);
      read_in_flight_ = false;
      if (!ok) {
        client_done_ = true;
        if (assembling_ && error_.ok())
          error_ = InvalidArgument("frame {}: stream ended before its FrameEnd", job_ ? job_->frame : -1);
      } else if (error_.ok() && !draining_) {
        t_last_ = Clock::now();
        ++messages_;
        Status s = wire::ParseMessage(&in_bytes_, &in_, fmt::format("stream message {}", messages_));
        if (s.ok()) s = Consume();
        if (!s.ok()) error_ = s;
      }
      if (error_.ok() && !client_done_ && !draining_) MaybeReadLocked();
      finish = DecideFinishLocked(&fs);
    }
    if (finish) DoFinish(fs);
  }

  void OnWriteDone(bool ok) override {
    bool finish = false;
    grpc::Status fs;
    {
      std::lock_guard<std::recursive_mutex> l(mu_);
      write_in_flight_ = false;
      if (!ok) {
        if (error_.ok()) error_ = Cancelled("client stopped reading surfaces");
        out_.clear();
      } else if (!out_.empty()) {
        const bool was_end = out_.front().has_end();
        out_.pop_front();
        if (was_end) {
          // resent surfaces are queued before any frame read on this stream (the strand's order)
          if (resend_ends_ > 0)
            --resend_ends_;
          else
            --unfinished_;
          MaybeReadLocked();
        }
        WriteNextLocked();
      }
      finish = DecideFinishLocked(&fs);
    }
    if (finish) DoFinish(fs);
  }

  void OnCancel() override {
    bool finish = false;
    grpc::Status fs;
    {
      std::lock_guard<std::recursive_mutex> l(mu_);
      cancelled_ = true;
      if (error_.ok()) error_ = Cancelled("stream cancelled");
      // The message of a write in flight must live until its OnWriteDone (which still comes,
      // possibly with ok = true); only the queued ones behind it are dropped.
      out_.erase(write_in_flight_ && !out_.empty() ? out_.begin() + 1 : out_.begin(), out_.end());
      finish = DecideFinishLocked(&fs);
    }
    if (finish) DoFinish(fs);
  }

  void OnDone() override {
    if (registered_) svc_->StreamEnded(this);
    { std::lock_guard<std::recursive_mutex> l(mu_); }
    delete this;
  }

  /// Graceful shutdown: stop reading, finish in-flight frames, end with UNAVAILABLE.
  void Drain() {
    bool finish = false;
    grpc::Status fs;
    {
      std::lock_guard<std::recursive_mutex> l(mu_);
      draining_ = true;
      finish = DecideFinishLocked(&fs);
    }
    if (finish) DoFinish(fs);
  }

  bool failed() {
    std::lock_guard<std::recursive_mutex> l(mu_);
    return !error_.ok();
  }

  /// Ends the stream with DEADLINE_EXCEEDED when a frame under assembly has had no message for
  /// longer than `limit_s` (the client stopped mid-frame), so that its session can go idle.
  void CheckStall(double limit_s) {
    bool finish = false;
    grpc::Status fs;
    {
      std::lock_guard<std::recursive_mutex> l(mu_);
      if (!assembling_ || !error_.ok() || finished_ || MsSince(t_last_) <= 1000 * limit_s) return;
      error_ = absl::DeadlineExceededError(fmt::format("frame {}: no message for {:.0f} s before its FrameEnd", job_->frame,
                                                       MsSince(t_last_) / 1000));
      finish = DecideFinishLocked(&fs);
    }
    if (finish) DoFinish(fs);
  }

 private:
  // The session is free for a new stream before the client sees this stream's status, so a
  // client that reconnects right after never finds it still attached.
  void DoFinish(const grpc::Status& fs) {
    if (registered_) {
      session_->Detach();
      svc_->StreamFinished();
    }
    Finish(fs);
  }

  // Parses one FrameIn into the frame being assembled. Cheap checks only (counts, order).
  Status Consume() {
    const Limits& L = svc_->limits();
    const RestMesh& m = *session_->spec().mesh;
    switch (in_.msg_case()) {
      case v1::FrameIn::kHeader: {
        const v1::FrameHeader& h = in_.header();
        if (assembling_) return InvalidArgument("frame {}: a FrameHeader came before the FrameEnd of frame {}", h.frame(), job_->frame);
        if (h.frame() != expected_)
          return FailedPrecondition("frame {} out of order: session {} expects frame {}", h.frame(), session_->id(),
                                    expected_);
        const int64_t n = m.num_particles();
        if (h.moved_only() ? (h.num_positions() < 0 || h.num_positions() > n) : h.num_positions() != n)
          return InvalidArgument("frame {}: num_positions {} but the session has {} particles{}", h.frame(),
                                 h.num_positions(), n, h.moved_only() ? " (moved_only allows 0..N)" : "");
        if (h.num_broken() < 0 || h.num_broken() > m.num_bonds())
          return InvalidArgument("frame {}: num_broken {} not in [0, {} bonds]", h.frame(), h.num_broken(), m.num_bonds());
        job_ = std::make_unique<FrameJob>();
        job_->frame = h.frame();
        job_->moved_only = h.moved_only();
        job_->positions.resize(size_t(3 * h.num_positions()));
        job_->ids.resize(h.moved_only() ? size_t(h.num_positions()) : 0);
        job_->broken.resize(size_t(h.num_broken()));
        asm_ = ArrayAssembler(L.max_chunk_bytes);
        asm_.Expect(v1::ARRAY_POSITIONS, job_->positions.data(), int64_t(job_->positions.size() * 4));
        if (h.moved_only()) asm_.Expect(v1::ARRAY_POSITION_IDS, job_->ids.data(), int64_t(job_->ids.size() * 4));
        asm_.Expect(v1::ARRAY_BROKEN_BONDS, job_->broken.data(), int64_t(job_->broken.size() * 4));
        assembling_ = true;
        t_start_ = Clock::now();
        return absl::OkStatus();
      }
      case v1::FrameIn::kChunk:
        if (!assembling_) return InvalidArgument("frame {}: a chunk came before its FrameHeader", expected_);
        {
          Status s = asm_.Add(in_.chunk());
          if (!s.ok()) return Status(s.code(), fmt::format("frame {}: {}", job_->frame, std::string(s.message())));
        }
        return absl::OkStatus();
      case v1::FrameIn::kEnd: {
        if (!assembling_) return InvalidArgument("frame {}: FrameEnd without a FrameHeader", expected_);
        Status s = asm_.Complete();
        if (!s.ok()) return Status(s.code(), fmt::format("frame {}: {}", job_->frame, std::string(s.message())));
        assembling_ = false;
        job_->bytes_in = asm_.bytes_received();
        job_->assemble_ms = MsSince(t_start_);
        job_->enqueued = Clock::now();
        ++expected_;
        ++unfinished_;
        ++jobs_in_flight_;
        Enqueue(std::move(job_));
        return absl::OkStatus();
      }
      default: return InvalidArgument("frame {}: empty FrameIn message", expected_);
    }
  }

  void Enqueue(std::unique_ptr<FrameJob> job) {
    std::shared_ptr<FrameJob> j(std::move(job));
    std::shared_ptr<Session> s = session_;
    s->strand().Post([this, s, j] {
      std::vector<v1::FrameOut> msgs;
      int64_t bytes = 0;
      Status st = failed() ? Cancelled("frame {} dropped: the stream had failed", j->frame)
                           : s->RunFrame(*j, &enc_, svc_->limits().out_chunk_bytes, svc_->limits().resend_frames,
                                         &msgs, &bytes);
      if (st.ok() && svc_->store()) {
        // Not persisted, not final: the stream ends with DATA_LOSS instead of this surface (the
        // session keeps it for a resume; a restarted server resumes before this frame).
        Status ps = svc_->store()->SaveKept(*s);
        if (ps.ok()) ps = svc_->store()->SaveState(*s);
        if (!ps.ok()) {
          spdlog::error("session {}: persisting frame {} failed: {}", s->id(), j->frame, ps.ToString());
          st = DataLoss("frame {}: its state could not be persisted: {}", j->frame, std::string(ps.message()));
          msgs.clear();
        }
      }
      if (st.ok()) {
        GlobalStats& g = svc_->stats();
        g.frames++;
        g.bytes_in += j->bytes_in;
        g.bytes_out += bytes;
        std::lock_guard<std::mutex> gl(g.mu);
        for (const auto& m : msgs)
          if (m.has_header()) AddTimes(m.header().times(), &g.total_times);
      }
      JobDone(std::move(st), std::move(msgs));
    });
  }

  // A finished frame's surface (or a resend's) is written even when the stream has failed
  // since (a bad message after it): the stream ends with the error only after it.
  void JobDone(Status st, std::vector<v1::FrameOut> msgs, bool resend = false) {
    bool finish = false;
    grpc::Status fs;
    {
      std::lock_guard<std::recursive_mutex> l(mu_);
      --jobs_in_flight_;
      if (!st.ok()) {
        if (error_.ok()) error_ = st;
      } else if (!cancelled_) {
        for (auto& m : msgs) {
          if (resend && m.has_end()) ++resend_ends_;
          out_.push_back(std::move(m));
        }
        WriteNextLocked();
      }
      finish = DecideFinishLocked(&fs);
    }
    if (finish) DoFinish(fs);
  }

  void WriteNextLocked() {
    if (write_in_flight_ || out_.empty() || finished_ || cancelled_) return;
    write_in_flight_ = true;
    out_bytes_.Clear();
    wire::SerializeMessage(out_.front(), &out_bytes_);
    StartWrite(&out_bytes_);
  }

  void MaybeReadLocked() {
    if (read_in_flight_ || client_done_ || finished_ || draining_ || cancelled_ || !error_.ok()) return;
    if (unfinished_ >= svc_->limits().queue_depth) return;  // backpressure: resumed by OnWriteDone
    read_in_flight_ = true;
    StartRead(&in_bytes_);
  }

  // Finish once: after an error (or cancel) when no job is in flight and no write pending; after
  // the client's half-close or a drain when everything read was also written.
  bool DecideFinishLocked(grpc::Status* out) {
    if (finished_ || jobs_in_flight_ > 0 || write_in_flight_) return false;
    if (!error_.ok() && !cancelled_ && !out_.empty()) return false;  // finished surfaces first
    if (!error_.ok()) {
      *out = ToGrpc(error_);
      if (!cancelled_) {
        svc_->CountRejected();
        spdlog::warn("session {}: stream ended: {}", session_->id(), error_.ToString());
      }
    } else if ((client_done_ || draining_) && out_.empty() && unfinished_ == 0) {
      if (draining_ && !client_done_)
        *out = ToGrpc(Unavailable("server shutting down; session {} resumes at frame {}", session_->id(),
                                  session_->next_frame()));
      else
        *out = grpc::Status::OK;
    } else {
      return false;
    }
    // An outstanding read is allowed here: it completes with ok = false after Finish.
    finished_ = true;
    return true;
  }

  Service* svc_;
  grpc::CallbackServerContext* ctx_;
  std::shared_ptr<Session> session_;
  bool registered_ = false;
  std::recursive_mutex mu_;
  grpc::ByteBuffer in_bytes_;   // the message read, parsed into in_
  v1::FrameIn in_;
  int64_t messages_ = 0;         // messages read on this stream
  std::deque<v1::FrameOut> out_;
  grpc::ByteBuffer out_bytes_;  // out_.front() serialized, while its write is in flight
  std::unique_ptr<FrameJob> job_;
  ArrayAssembler asm_;
  EncodeState enc_;  // touched only on the session's strand
  Clock::time_point t_start_, t_last_;
  int64_t expected_ = 0, unfinished_ = 0, jobs_in_flight_ = 0;
  int64_t resend_ends_ = 0;  // resent surfaces queued but not yet written
  bool assembling_ = false, read_in_flight_ = false, write_in_flight_ = false;
  bool client_done_ = false, cancelled_ = false, draining_ = false, finished_ = false;
  Status error_;
};

// ------------------------------------------------------------------------------------------

Service::Service(Limits limits, int worker_threads, std::unique_ptr<StateStore> store, BackendChoice backend)
    : limits_(limits), backend_(backend), pool_(std::make_unique<WorkerPool>(worker_threads)), store_(std::move(store)),
      started_(Clock::now()) {
  if (store_) {
    std::vector<std::string> errors;
    for (auto& s : store_->LoadAll(pool_.get(), backend_, &errors)) {
      spdlog::info("session {} restored from {} at frame {}", s->id(), store_->dir(), s->next_frame());
      sessions_[s->id()] = s;
    }
    for (const auto& e : errors) spdlog::error("state dir {}: session {} not restored", store_->dir(), e);
  }
  reaper_ = std::thread([this] { ReaperLoop(); });
}

Service::~Service() {
  {
    std::lock_guard<std::mutex> l(reaper_mu_);
    stop_reaper_ = true;
  }
  reaper_cv_.notify_all();
  reaper_.join();
  pool_.reset();  // finishes queued jobs before the sessions go
}

void Service::ReaperLoop() {
  std::unique_lock<std::mutex> l(reaper_mu_);
  while (!stop_reaper_) {
    reaper_cv_.wait_for(l, std::chrono::milliseconds(200));
    if (stop_reaper_) break;
    std::vector<std::string> expired;
    std::vector<CreateReactor*> stalled;
    {
      std::lock_guard<std::mutex> sl(mu_);
      for (auto it = sessions_.begin(); it != sessions_.end();) {
        if (!it->second->attached() && it->second->IdleSeconds() > limits_.idle_timeout_s) {
          expired.push_back(it->first);
          it = sessions_.erase(it);
        } else {
          ++it;
        }
      }
    }
    {
      std::lock_guard<std::mutex> sl(mu_);
      for (StreamReactor* r : streams_) r->CheckStall(limits_.stall_timeout_s);
      for (auto it = creates_.begin(); it != creates_.end();) {
        if ((*it)->TakeStall(limits_.stall_timeout_s)) {
          stalled.push_back(*it);  // its place is free from now on
          it = creates_.erase(it);
        } else {
          ++it;
        }
      }
    }
    for (CreateReactor* r : stalled) r->FailStalled();
    stalled.clear();
    for (const auto& id : expired) {
      stats_.sessions_expired++;
      if (store_) store_->Remove(id);
      spdlog::info("session {} closed after {:.0f} s idle", id, limits_.idle_timeout_s);
    }
  }
}

std::string Service::NewId() {
  static std::atomic<uint64_t> counter{0};
  std::random_device rd;
  return fmt::format("s{:04x}{:08x}", ++counter & 0xffff, uint32_t(rd()));
}

std::string Service::NewToken() {
  std::random_device rd;
  std::string t;
  for (int i = 0; i < 4; ++i) t += fmt::format("{:08x}", uint32_t(rd()));
  return t;
}

Status Service::CheckCapacity(int64_t particles, int64_t tets, int64_t bonds) {
  std::lock_guard<std::mutex> l(mu_);
  if (int64_t(sessions_.size()) >= limits_.max_sessions)
    return ResourceExhausted("the server holds {} sessions, its limit", sessions_.size());
  int64_t used = pending_create_bytes_.load();
  for (const auto& [id, s] : sessions_) used += s->memory_bytes();
  const int64_t need = Session::EstimateMemory(particles, tets, bonds);
  if (used + need > limits_.max_memory_bytes)
    return ResourceExhausted(
        "a session of {} particles needs about {} MB; {} MB of the server's {} MB are in use (sessions and "
        "unfinished creates)",
        particles, need >> 20, used >> 20, limits_.max_memory_bytes >> 20);
  return absl::OkStatus();
}

Status Service::BeginPendingCreate(CreateReactor* r) {
  std::lock_guard<std::mutex> l(mu_);
  if (int64_t(creates_.size()) >= limits_.max_pending_creates)
    return ResourceExhausted("{} sessions are being created already, the server's limit (--max-pending-creates)",
                             creates_.size());
  creates_.insert(r);
  return absl::OkStatus();
}

void Service::EndPendingCreate(CreateReactor* r, int64_t bytes) {
  pending_create_bytes_ -= bytes;
  std::lock_guard<std::mutex> l(mu_);
  creates_.erase(r);
}

Status Service::CheckPendingCreates() {
  const int64_t pending = pending_create_bytes_.load();
  std::lock_guard<std::mutex> l(mu_);
  int64_t used = 0;
  for (const auto& [id, s] : sessions_) used += s->memory_bytes();
  if (pending + used > limits_.max_memory_bytes)
    return ResourceExhausted("unfinished creates hold {} MB; with the sessions' {} MB that is over the server's {} MB",
                             pending >> 20, used >> 20, limits_.max_memory_bytes >> 20);
  return absl::OkStatus();
}

Status Service::Register(std::shared_ptr<Session> s) {
  SHARDMESH_RETURN_IF_ERROR(CheckCapacity(0, 0, 0));
  std::lock_guard<std::mutex> l(mu_);
  sessions_[s->id()] = std::move(s);
  stats_.sessions_created++;
  return absl::OkStatus();
}

Status Service::CheckAuthKey(const grpc::CallbackServerContext* ctx) const {
  if (auth_key_sha256_.empty()) return absl::OkStatus();
  const std::string key = Meta(ctx, "x-shardmesh-auth-key");
  if (key.empty()) return absl::UnauthenticatedError("this server needs an access key: metadata x-shardmesh-auth-key");
  if (!MatchesHash(key, auth_key_sha256_))
    return absl::UnauthenticatedError("wrong access key (metadata x-shardmesh-auth-key)");
  return absl::OkStatus();
}

StatusOr<std::shared_ptr<Session>> Service::Authenticate(const grpc::CallbackServerContext* ctx) {
  const std::string id = Meta(ctx, "x-shardmesh-session");
  const std::string token = Meta(ctx, "x-shardmesh-token");
  if (id.empty()) return absl::UnauthenticatedError("metadata x-shardmesh-session missing: which session?");
  std::shared_ptr<Session> s;
  {
    std::lock_guard<std::mutex> l(mu_);
    auto it = sessions_.find(id);
    if (it == sessions_.end()) return NotFound("session {} not found (closed, expired or never created)", id);
    s = it->second;
  }
  if (!s->CheckToken(token))
    return absl::UnauthenticatedError(fmt::format("session {}: wrong or missing x-shardmesh-token", id));
  s->Touch();
  return s;
}

void Service::StreamStarted(StreamReactor* r) {
  {
    std::lock_guard<std::mutex> l(mu_);
    streams_.insert(r);
  }
  std::lock_guard<std::mutex> l(active_mu_);
  ++active_streams_;
}
void Service::StreamFinished() {
  std::lock_guard<std::mutex> l(active_mu_);
  --active_streams_;
  streams_cv_.notify_all();
}
void Service::StreamEnded(StreamReactor* r) {
  std::lock_guard<std::mutex> l(mu_);
  streams_.erase(r);
}

void Service::BeginShutdown() {
  shutting_down_ = true;
  std::lock_guard<std::mutex> l(mu_);
  for (StreamReactor* r : streams_) r->Drain();
}

bool Service::WaitStreamsEnded(double timeout_s) {
  std::unique_lock<std::mutex> l(active_mu_);
  return streams_cv_.wait_for(l, std::chrono::duration<double>(timeout_s), [&] { return active_streams_ == 0; });
}

grpc::ServerReadReactor<grpc::ByteBuffer>* Service::CreateSession(grpc::CallbackServerContext* ctx,
                                                                  grpc::ByteBuffer* response) {
  return new CreateReactor(this, ctx, response);
}

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* Service::Stream(grpc::CallbackServerContext* ctx) {
  return new StreamReactor(this, ctx);
}

namespace {
// A unary method on raw bytes: the request parsed (INVALID_ARGUMENT naming the method where
// it is not a valid Req), `body` run, the response serialized when it answers OK.
template <class Req, class Resp, class Body>
grpc::ServerUnaryReactor* Unary(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* in, grpc::ByteBuffer* out,
                                const char* method, Body&& body) {
  grpc::ByteBuffer bytes(*in);
  Req req;
  if (Status p = wire::ParseMessage(&bytes, &req, fmt::format("{} request", method)); !p.ok())
    return Respond(ctx, ToGrpc(p));
  Resp resp;
  const grpc::Status st = body(req, &resp);
  if (st.ok()) wire::SerializeMessage(resp, out);
  return Respond(ctx, st);
}
}  // namespace

grpc::ServerUnaryReactor* Service::ListSessions(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                                grpc::ByteBuffer* resp) {
  return Unary<v1::ListSessionsRequest, v1::ListSessionsResponse>(
      ctx, req, resp, "ListSessions", [&](const auto& q, auto* r) { return DoListSessions(ctx, q, r); });
}
grpc::ServerUnaryReactor* Service::GetSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                              grpc::ByteBuffer* resp) {
  return Unary<v1::GetSessionRequest, v1::SessionInfo>(
      ctx, req, resp, "GetSession", [&](const auto& q, auto* r) { return DoGetSession(ctx, q, r); });
}
grpc::ServerUnaryReactor* Service::CloseSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                                grpc::ByteBuffer* resp) {
  return Unary<v1::CloseSessionRequest, v1::CloseSessionResponse>(
      ctx, req, resp, "CloseSession", [&](const auto& q, auto* r) { return DoCloseSession(ctx, q, r); });
}
grpc::ServerUnaryReactor* Service::GetStats(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                            grpc::ByteBuffer* resp) {
  return Unary<v1::GetStatsRequest, v1::ServerStats>(
      ctx, req, resp, "GetStats", [&](const auto& q, auto* r) { return DoGetStats(ctx, q, r); });
}

grpc::Status Service::DoListSessions(grpc::CallbackServerContext* ctx, const v1::ListSessionsRequest&,
                                     v1::ListSessionsResponse* resp) {
  if (Status a = CheckAuthKey(ctx); !a.ok()) {
    CountRejected();
    return ToGrpc(a);
  }
  std::lock_guard<std::mutex> l(mu_);
  for (const auto& [id, s] : sessions_) *resp->add_sessions() = s->Info();
  return grpc::Status::OK;
}

grpc::Status Service::DoGetSession(grpc::CallbackServerContext* ctx, const v1::GetSessionRequest&,
                                   v1::SessionInfo* resp) {
  auto s = Authenticate(ctx);
  if (!s.ok()) {
    CountRejected();
    return ToGrpc(s.status());
  }
  *resp = (*s)->Info();
  return grpc::Status::OK;
}

grpc::Status Service::DoCloseSession(grpc::CallbackServerContext* ctx, const v1::CloseSessionRequest&,
                                     v1::CloseSessionResponse*) {
  auto s = Authenticate(ctx);
  if (!s.ok()) {
    CountRejected();
    return ToGrpc(s.status());
  }
  if ((*s)->attached()) {
    CountRejected();
    return ToGrpc(FailedPrecondition("session {} has a stream attached; end it first", (*s)->id()));
  }
  {
    std::lock_guard<std::mutex> l(mu_);
    sessions_.erase((*s)->id());
  }
  if (store_) store_->Remove((*s)->id());
  spdlog::info("session {} closed by {}", (*s)->id(), ctx->peer());
  return grpc::Status::OK;
}

grpc::Status Service::DoGetStats(grpc::CallbackServerContext*, const v1::GetStatsRequest&,
                                 v1::ServerStats* resp) {
  v1::ServerInfo* i = resp->mutable_info();
  i->set_version("shardmesh 0.1.0");
  i->set_max_chunk_bytes(limits_.max_chunk_bytes);
  i->set_max_particles(limits_.max_particles);
  i->set_max_tets(limits_.max_tets);
  i->set_max_sessions(limits_.max_sessions);
  i->set_max_memory_bytes(limits_.max_memory_bytes);
  i->set_idle_timeout_s(limits_.idle_timeout_s);
  i->set_queue_depth(limits_.queue_depth);
  i->set_resend_frames(limits_.resend_frames);
  i->set_worker_threads(pool_->threads());
  i->set_persistent(store_ != nullptr);
  {
    std::lock_guard<std::mutex> l(mu_);
    resp->set_sessions(int64_t(sessions_.size()));
    int64_t mem = 0;
    for (const auto& [id, s] : sessions_) mem += s->memory_bytes();
    resp->set_memory_bytes(mem);
  }
  resp->set_sessions_created(stats_.sessions_created);
  resp->set_sessions_expired(stats_.sessions_expired);
  resp->set_frames(stats_.frames);
  resp->set_bytes_in(stats_.bytes_in);
  resp->set_bytes_out(stats_.bytes_out);
  resp->set_rejected(stats_.rejected);
  {
    std::lock_guard<std::mutex> l(stats_.mu);
    *resp->mutable_total_times() = stats_.total_times;
  }
  resp->set_uptime_s(std::chrono::duration<double>(Clock::now() - started_).count());
  return grpc::Status::OK;
}

}  // namespace shardmesh::server
