#include "server/Session.h"

#include "core/extract/BreakInference.h"
#include "wire/Wire.h"

#include <malloc.h>
#include <openssl/evp.h>

#include <cmath>

namespace shardmesh::server {

using wire::EmitChunks;

namespace {
using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }
int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}
}  // namespace

void AddTimes(const v1::StageTimes& a, v1::StageTimes* s) {
  s->set_assemble_ms(s->assemble_ms() + a.assemble_ms());
  s->set_queue_ms(s->queue_ms() + a.queue_ms());
  s->set_infer_ms(s->infer_ms() + a.infer_ms());
  s->set_topology_ms(s->topology_ms() + a.topology_ms());
  s->set_rotations_ms(s->rotations_ms() + a.rotations_ms());
  s->set_positions_ms(s->positions_ms() + a.positions_ms());
  s->set_encode_ms(s->encode_ms() + a.encode_ms());
}

StatusOr<ExtractOptions> ToExtractOptions(const v1::SessionOptions& o, std::vector<float> cut_t) {
  ExtractOptions e;
  switch (o.method()) {
    case v1::TRANSFORM_PER_PARTICLE: e.method = TransformMethod::PerParticle; break;
    case v1::TRANSFORM_PER_COMPONENT: e.method = TransformMethod::PerComponent; break;
    case v1::TRANSFORM_TRANSLATION: e.method = TransformMethod::TranslationOnly; break;
    default: return InvalidArgument("options.method: unknown transform method {}", int(o.method()));
  }
  switch (o.f3()) {
    case v1::F3_SIX: e.f3 = F3Set::Six; break;
    case v1::F3_THREE: e.f3 = F3Set::Three; break;
    default: return InvalidArgument("options.f3: unknown F3 set {}", int(o.f3()));
  }
  if (o.output() != v1::OUTPUT_INDEXED && o.output() != v1::OUTPUT_SOUP)
    return InvalidArgument("options.output: unknown output form {}", int(o.output()));
  if (o.selection() != v1::SELECT_BOTH && o.selection() != v1::SELECT_BOUNDARY && o.selection() != v1::SELECT_INTERIOR)
    return InvalidArgument("options.selection: unknown selection {}", int(o.selection()));
  SHARDMESH_RETURN_IF_ERROR(CheckBreakThreshold(o.break_stretch(), "options.break_stretch"));
  if (o.label().size() > 256) return InvalidArgument("options.label: {} bytes, at most 256", o.label().size());
  for (size_t k = 0; k < cut_t.size(); ++k)
    if (!(cut_t[k] > 0.f && cut_t[k] < 1.f))
      return InvalidArgument("ARRAY_CUT_T entry {} (edge {}): {} not in (0, 1)", k, k, cut_t[k]);
  e.cut_t = std::move(cut_t);
  e.backend = BackendChoice::Auto;
  return e;
}

void EncodeSurface(const Surface& s, const v1::SessionOptions& o, int64_t chunk, v1::SurfaceHeader header,
                   EncodeState* state, std::vector<v1::FrameOut>* out) {
  auto emit = [&](v1::Chunk&& c) {
    v1::FrameOut m;
    *m.mutable_chunk() = std::move(c);
    out->push_back(std::move(m));
  };
  const SurfaceSelect sel = o.selection() == v1::SELECT_BOUNDARY   ? SurfaceSelect::BoundaryOnly
                            : o.selection() == v1::SELECT_INTERIOR ? SurfaceSelect::InteriorOnly
                                                                   : SurfaceSelect::Both;
  header.set_topology_version(s.topology_version);
  header.set_form(o.output());
  const size_t first = out->size();
  out->emplace_back();  // header, filled at the end
  if (o.output() == v1::OUTPUT_SOUP) {
    const Surface soup = ToSoup(s, sel);
    header.set_num_vertices(int64_t(soup.num_vertices()));
    header.set_num_triangles(int64_t(soup.num_triangles()));
    header.set_has_topology(true);
    EmitChunks(v1::ARRAY_VERTICES, soup.positions, chunk, emit);
    EmitChunks(v1::ARRAY_NORMALS, soup.normals, chunk, emit);
    EmitChunks(v1::ARRAY_OWNER, soup.owner, chunk, emit);
    EmitChunks(v1::ARRAY_PIECE, soup.piece, chunk, emit);
    header.set_has_piece(true);
    EmitChunks(v1::ARRAY_FLAGS, soup.interior, chunk, emit);
    if (o.send_rest()) EmitChunks(v1::ARRAY_REST, soup.rest, chunk, emit);
  } else {
    const bool topo = !state->sent_topology || state->topology_version != s.topology_version;
    header.set_num_vertices(int64_t(s.num_vertices()));
    header.set_has_topology(topo);
    EmitChunks(v1::ARRAY_VERTICES, s.positions, chunk, emit);
    EmitChunks(v1::ARRAY_NORMALS, s.normals, chunk, emit);
    int64_t tris = int64_t(s.num_triangles());
    if (sel != SurfaceSelect::Both) {
      tris = 0;
      for (uint8_t f : s.interior) tris += (f != 0) == (sel == SurfaceSelect::InteriorOnly);
    }
    header.set_num_triangles(tris);
    if (topo) {
      EmitChunks(v1::ARRAY_OWNER, s.owner, chunk, emit);
      if (o.send_rest()) EmitChunks(v1::ARRAY_REST, s.rest, chunk, emit);
      if (sel == SurfaceSelect::Both) {
        EmitChunks(v1::ARRAY_FLAGS, s.interior, chunk, emit);
        EmitChunks(v1::ARRAY_INDICES, s.indices, chunk, emit);
      } else {
        const Surface picked = Select(s, sel);
        EmitChunks(v1::ARRAY_FLAGS, picked.interior, chunk, emit);
        EmitChunks(v1::ARRAY_INDICES, picked.indices, chunk, emit);
      }
      state->sent_topology = true;
      state->topology_version = s.topology_version;
    }
    if (topo || state->pieces_version != s.pieces_version) {
      EmitChunks(v1::ARRAY_PIECE, s.piece, chunk, emit);
      header.set_has_piece(true);
      state->pieces_version = s.pieces_version;
    }
  }
  *(*out)[first].mutable_header() = std::move(header);
  out->emplace_back().mutable_end();
}

StatusOr<std::shared_ptr<Session>> Session::Create(Spec spec, WorkerPool* pool) {
  SHARDMESH_ASSIGN_OR_RETURN(ExtractOptions eo, ToExtractOptions(spec.options, spec.cut_t));
  if (!eo.cut_t.empty() && int64_t(eo.cut_t.size()) != spec.mesh->num_edges())
    return InvalidArgument("ARRAY_CUT_T holds {} values, the rest mesh has {} edges", eo.cut_t.size(),
                           spec.mesh->num_edges());
  eo.backend = spec.backend;
  if (spec.token_sha256.empty()) spec.token_sha256 = TokenHash(spec.token);
  std::shared_ptr<Session> s(new Session(std::move(spec), pool));
  SHARDMESH_ASSIGN_OR_RETURN(s->ex_, Extractor::Create(s->spec_.mesh, std::move(eo)));
  s->broken_.assign(size_t(s->spec_.mesh->num_bonds()), 0);
  s->Touch();
  return s;
}

Session::ReturnFreedMemory::~ReturnFreedMemory() { malloc_trim(0); }

std::string TokenHash(const std::string& token) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (EVP_Digest(token.data(), token.size(), md, &len, EVP_sha256(), nullptr) != 1) return std::string();
  static const char* kHex = "0123456789abcdef";
  std::string hex(2 * size_t(len), '0');
  for (unsigned i = 0; i < len; ++i) {
    hex[2 * i] = kHex[md[i] >> 4];
    hex[2 * i + 1] = kHex[md[i] & 15];
  }
  return hex;
}

bool MatchesHash(const std::string& secret, const std::string& hash) {
  if (secret.empty() || hash.empty()) return false;
  const std::string h = TokenHash(secret);  // both 64 hex digits: compare every one
  unsigned diff = unsigned(hash.size() ^ h.size());
  for (size_t i = 0; i < h.size() && i < hash.size(); ++i) diff |= unsigned(uint8_t(h[i]) ^ uint8_t(hash[i]));
  return diff == 0;
}

bool Session::CheckToken(const std::string& t) const { return MatchesHash(t, spec_.token_sha256); }

bool Session::TryAttach() {
  bool expected = false;
  return attached_.compare_exchange_strong(expected, true);
}
void Session::Detach() {
  attached_.store(false);
  Touch();
}
void Session::Touch() { last_touch_ns_.store(NowNs()); }
double Session::IdleSeconds() const { return double(NowNs() - last_touch_ns_.load()) * 1e-9; }

int64_t Session::EstimateMemory(int64_t particles, int64_t tets, int64_t bonds) {
  // Rest mesh arrays (RestMesh.h) plus the extractor's per-particle state and a surface of a
  // few vertices per boundary/fractured tet: a deliberate overestimate.
  return 160 * particles + 220 * tets + 26 * bonds;
}

int64_t Session::memory_bytes() const {
  const RestMesh& m = *spec_.mesh;
  return EstimateMemory(m.num_particles(), m.num_tets(), m.num_bonds()) + kept_bytes_.load();
}

void Session::KeepForResend(const v1::SurfaceHeader& header, int64_t keep) {
  if (keep <= 0) return;
  const Surface& s = ex_->surface();
  Kept k;
  k.header = header;
  if (!kept_.empty() && kept_.back().topology->topology_version == s.topology_version &&
      kept_.back().topology->pieces_version == s.pieces_version) {
    k.topology = kept_.back().topology;
  } else {
    auto t = std::make_shared<Surface>();
    t->topology_version = s.topology_version;
    t->pieces_version = s.pieces_version;
    t->indices = s.indices;
    t->interior = s.interior;
    t->owner = s.owner;
    t->piece = s.piece;
    t->rest = s.rest;
    k.topology = std::move(t);
  }
  k.positions = s.positions;
  k.normals = s.normals;
  kept_.push_back(std::move(k));
  while (int64_t(kept_.size()) > keep) kept_.pop_front();
  CountKeptBytes();
}

void Session::RestoreKept(std::deque<Kept> kept) {
  kept_ = std::move(kept);
  CountKeptBytes();
}

void Session::CountKeptBytes() {
  // the per-frame arrays, and each topology version's once
  int64_t bytes = 0;
  const Surface* last = nullptr;
  for (const Kept& e : kept_) {
    bytes += int64_t((e.positions.size() + e.normals.size()) * sizeof(float));
    if (e.topology.get() != last) {
      const Surface& t = *e.topology;
      bytes += int64_t(t.indices.size() * 4 + t.interior.size() + t.owner.size() * 4 + t.piece.size() * 4 +
                       t.rest.size() * 4);
      last = e.topology.get();
    }
  }
  kept_bytes_.store(bytes);
}

Status Session::Resend(int64_t after, EncodeState* enc, int64_t out_chunk, std::vector<v1::FrameOut>* out) const {
  const int64_t last = next_frame_.load() - 1;
  if (after > last)
    return InvalidArgument("resume after frame {}: session {} has served frames up to {} only", after, spec_.id,
                           last);
  if (after == last) return absl::OkStatus();
  const int64_t oldest = kept_.empty() ? last + 1 : kept_.front().header.frame();
  if (after + 1 < oldest)
    return OutOfRange("resume after frame {}: session {} keeps the surfaces of frames {}..{} only (frames {}..{} "
                      "are no longer kept; --resend-frames sets how many are)",
                      after, spec_.id, oldest, last, after + 1, oldest - 1);
  for (const Kept& k : kept_) {
    if (k.header.frame() <= after) continue;
    Surface s;
    s.frame = k.header.frame();
    s.topology_version = k.topology->topology_version;
    s.indices = k.topology->indices;
    s.interior = k.topology->interior;
    s.owner = k.topology->owner;
    s.pieces_version = k.topology->pieces_version;
    s.piece = k.topology->piece;
    s.rest = k.topology->rest;
    s.positions = k.positions;
    s.normals = k.normals;
    EncodeSurface(s, spec_.options, out_chunk, k.header, enc, out);
  }
  return absl::OkStatus();
}

Status Session::RunFrame(const FrameJob& job, EncodeState* enc, int64_t out_chunk, int64_t resend_frames,
                         std::vector<v1::FrameOut>* out, int64_t* bytes_out) {
  const auto t0 = Clock::now();
  Touch();
  const RestMesh& mesh = *spec_.mesh;
  const int64_t n = mesh.num_particles(), nb = mesh.num_bonds();
  const int64_t expect = next_frame_.load();
  if (job.frame != expect)
    return FailedPrecondition("frame {} out of order: session {} expects frame {}", job.frame, spec_.id, expect);
  const float* pos = job.positions.data();
  if (job.moved_only) {
    if (last_positions_.empty())
      return FailedPrecondition("frame {}: moved-only positions need a full frame first (the session has none)",
                                job.frame);
    if (job.ids.size() * 3 != job.positions.size())
      return InvalidArgument("frame {}: {} position ids for {} positions", job.frame, job.ids.size(),
                             job.positions.size() / 3);
    for (size_t k = 0; k < job.ids.size(); ++k)
      if (job.ids[k] < 0 || job.ids[k] >= n)
        return InvalidArgument("frame {}: ARRAY_POSITION_IDS entry {}: particle {} out of range [0, {})", job.frame,
                               k, job.ids[k], n);
    scratch_ = last_positions_;
    for (size_t k = 0; k < job.ids.size(); ++k)
      for (int c = 0; c < 3; ++c) scratch_[3 * size_t(job.ids[k]) + size_t(c)] = job.positions[3 * k + size_t(c)];
    pos = scratch_.data();
  } else if (int64_t(job.positions.size()) != 3 * n) {
    return InvalidArgument("frame {}: {} positions, the session has {} particles", job.frame,
                           job.positions.size() / 3, n);
  }
  for (size_t i = 0; i < size_t(3 * n); ++i)
    if (!std::isfinite(pos[i])) {
      const size_t p = i / 3;
      return InvalidArgument("frame {}: particle {}: coordinate {} is not finite ({})", job.frame, p, "xyz"[i % 3],
                             pos[i]);
    }
  for (size_t k = 0; k < job.broken.size(); ++k)
    if (job.broken[k] < 0 || job.broken[k] >= nb)
      return InvalidArgument("frame {}: ARRAY_BROKEN_BONDS entry {}: bond {} out of range [0, {})", job.frame, k,
                             job.broken[k], nb);

  // Break bookkeeping, undone if the extractor refuses the frame: the listed breaks, then
  // those the extractor infers on its own device (FeedInference).
  std::vector<int32_t> newly, inferred;
  for (int32_t b : job.broken)
    if (!broken_[size_t(b)]) {
      broken_[size_t(b)] = 1;
      newly.push_back(b);
    }
  Status fed = ex_->Feed(pos, size_t(3 * n), newly, {spec_.options.break_stretch(), &inferred});
  if (!fed.ok()) {
    for (int32_t b : newly) broken_[size_t(b)] = 0;
    return Status(fed.code(), fmt::format("frame {}: {}", job.frame, std::string(fed.message())));
  }
  for (int32_t b : inferred) broken_[size_t(b)] = 1;
  newly.insert(newly.end(), inferred.begin(), inferred.end());
  broken_count_ += int64_t(newly.size());
  if (job.moved_only)
    last_positions_.swap(scratch_);
  else
    last_positions_.assign(job.positions.begin(), job.positions.end());
  next_frame_.store(expect + 1);

  const FeedStats& fs = ex_->last_stats();
  v1::SurfaceHeader h;
  h.set_frame(job.frame);
  h.set_newly_broken(int64_t(newly.size()));
  h.set_broken_total(broken_count_.load());
  v1::StageTimes* t = h.mutable_times();
  t->set_assemble_ms(job.assemble_ms);
  t->set_queue_ms(std::chrono::duration<double, std::milli>(t0 - job.enqueued).count());
  t->set_infer_ms(fs.infer_ms);
  t->set_topology_ms(fs.topology_ms);
  t->set_rotations_ms(fs.rotations_ms + fs.upload_ms);
  t->set_positions_ms(fs.positions_ms + fs.download_ms);
  const auto t_enc = Clock::now();
  const size_t first = out->size();
  EncodeSurface(ex_->surface(), spec_.options, out_chunk, std::move(h), enc, out);
  const double enc_ms = MsSince(t_enc);
  (*out)[first].mutable_header()->mutable_times()->set_encode_ms(enc_ms);
  KeepForResend((*out)[first].header(), resend_frames);
  int64_t bytes = 0;
  for (size_t k = first; k < out->size(); ++k)
    if ((*out)[k].has_chunk()) bytes += int64_t((*out)[k].chunk().data().size());
  if (bytes_out) *bytes_out = bytes;

  std::lock_guard<std::mutex> l(stats_mu_);
  stats_.set_frames(stats_.frames() + 1);
  stats_.set_bytes_in(stats_.bytes_in() + job.bytes_in);
  stats_.set_bytes_out(stats_.bytes_out() + bytes);
  if (fs.topology_changed) stats_.set_topology_changes(stats_.topology_changes() + 1);
  AddTimes((*out)[first].header().times(), stats_.mutable_total_times());
  return absl::OkStatus();
}

v1::SessionInfo Session::Info() const {
  v1::SessionInfo i;
  const RestMesh& m = *spec_.mesh;
  i.set_session_id(spec_.id);
  i.set_label(spec_.options.label());
  *i.mutable_options() = spec_.options;
  i.set_num_particles(m.num_particles());
  i.set_num_tets(m.num_tets());
  i.set_num_bonds(m.num_bonds());
  i.set_num_edges(m.num_edges());
  i.set_next_frame(next_frame_.load());
  i.set_broken_bonds(broken_count_.load());
  i.set_streaming(attached_.load());
  i.set_idle_seconds(IdleSeconds());
  i.set_memory_bytes(memory_bytes());
  i.set_device(DeviceName(ex_->device()));
  for (const auto& n : spec_.notes) i.add_mesh_notes(n);
  std::lock_guard<std::mutex> l(stats_mu_);
  *i.mutable_stats() = stats_;
  return i;
}

Session::Persisted Session::SaveState() const {
  Persisted p;
  p.extractor = ex_->SaveState();
  p.extractor.last_positions.clear();  // the same as last_positions_, stored once (restored below)
  p.broken = broken_;
  p.last_positions = last_positions_;
  p.next_frame = next_frame_.load();
  return p;
}

Status Session::RestoreState(const Persisted& p) {
  const RestMesh& m = *spec_.mesh;
  if (int64_t(p.broken.size()) != m.num_bonds())
    return InvalidArgument("session {}: saved broken bits hold {} entries, the mesh has {} bonds", spec_.id,
                           p.broken.size(), m.num_bonds());
  if (!p.last_positions.empty() && int64_t(p.last_positions.size()) != 3 * int64_t(m.num_particles()))
    return InvalidArgument("session {}: saved positions hold {} floats, expected {}", spec_.id,
                           p.last_positions.size(), 3 * int64_t(m.num_particles()));
  Extractor::State es = p.extractor;
  if (es.last_positions.empty()) es.last_positions = p.last_positions;  // the frame the extractor saw last
  SHARDMESH_RETURN_IF_ERROR(ex_->RestoreState(es));
  broken_ = p.broken;
  int64_t count = 0;
  for (uint8_t b : broken_) count += b != 0;
  broken_count_.store(count);
  last_positions_ = p.last_positions;
  next_frame_.store(p.next_frame);
  return absl::OkStatus();
}

}  // namespace shardmesh::server
