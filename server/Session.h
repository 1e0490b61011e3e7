// shardmesh: one server session, gRPC-free apart from the generated message types: the rest
// mesh, the Extractor (core/extract/Extractor.h), the broken bits used by break inference
// (core/extract/BreakInference.h), the last full positions (for moved-only frames), the frame
// counter and the statistics. Jobs run on the session's Strand (server/Workers.h), one at a
// time, in frame order.
#pragma once

#include "core/extract/BreakInference.h"
#include "core/extract/Extractor.h"
#include "proto/shardmesh.pb.h"
#include "server/Workers.h"

#include <atomic>
#include <chrono>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace shardmesh::server {

/// Limits a server enforces (RESOURCE_EXHAUSTED past them).
struct Limits {
  int64_t max_particles = 20'000'000;   ///< per session
  int64_t max_tets = 150'000'000;       ///< per session
  int64_t max_sessions = 64;
  /// All sessions together (estimates); 0: half the machine's physical memory (Server::Start).
  int64_t max_memory_bytes = 0;
  double idle_timeout_s = 3600;         ///< sessions idle longer (and not streaming) are closed
  int64_t queue_depth = 4;              ///< frames read but not yet fully written back, per stream
  int64_t max_chunk_bytes = 4 << 20;    ///< largest Chunk.data accepted
  int64_t out_chunk_bytes = 1 << 20;    ///< chunk size of surfaces sent back
  /// Surfaces kept per session for a client that reconnects (Stream's resume point; counted
  /// in the session's memory), the last ones served.
  int64_t resend_frames = 8;
  /// Connections: keepalive pings every this many s (a dead peer is dropped), and a connection
  /// with no call for this many s is closed, so idle clients cannot hold file descriptors.
  double keepalive_s = 60, max_connection_idle_s = 600;
  /// CreateSession calls under way at once (each holds the arrays received so far, counted
  /// against max_memory_bytes).
  int64_t max_pending_creates = 16;
  /// A frame (or a create) whose messages stop coming for this many s mid-way ends its stream
  /// with DEADLINE_EXCEEDED, so a stuck client cannot hold its session (or the memory) forever.
  double stall_timeout_s = 60;
  /// Every this many s (0: never) the server connects to its own port; where it has stopped
  /// accepting connections (gRPC's accept loop can stay stuck after the process ran out of file
  /// descriptors, even once they are free again) three times in a row while descriptors are
  /// free, it exits with status 3 so that its supervisor restarts it (the state dir is whole).
  double self_check_s = 10;
};

/// One frame as received: the arrays exactly as the client sent them.
struct FrameJob {
  int64_t frame = 0;
  bool moved_only = false;
  std::vector<float> positions;    ///< M x 3
  std::vector<int32_t> ids;        ///< M, with moved_only
  std::vector<int32_t> broken;     ///< K newly broken bond ids
  int64_t bytes_in = 0;
  double assemble_ms = 0;
  std::chrono::steady_clock::time_point enqueued;
};

/// What a stream has already sent (the indexed form omits unchanged topology).
struct EncodeState {
  bool sent_topology = false;
  uint64_t topology_version = 0;
  uint64_t pieces_version = 0;  ///< of the last piece ids sent
};

/// Expands proto options into core ones; InvalidArgument naming the field.
StatusOr<ExtractOptions> ToExtractOptions(const v1::SessionOptions& o, std::vector<float> cut_t);

/// Encodes one surface as FrameOut messages (header, chunks, end) in the session's output
/// form and selection, given what the stream already has. `header` carries the fields the
/// caller filled (times, broken counts).
void EncodeSurface(const Surface& s, const v1::SessionOptions& o, int64_t chunk_bytes, v1::SurfaceHeader header,
                   EncodeState* state, std::vector<v1::FrameOut>* out);

/// The SHA-256 of a session token, as 64 lowercase hex digits (OpenSSL).
std::string TokenHash(const std::string& token);
/// Whether `secret` (as sent; empty never matches) hashes to `hash`, in time that does not
/// depend on where they differ.
bool MatchesHash(const std::string& secret, const std::string& hash);

class Session {
 public:
  struct Spec {
    std::string id;
    std::string token;         ///< the secret, for a new session's reply only (never stored)
    std::string token_sha256;  ///< TokenHash(token): what is kept, and what CheckToken compares
    std::shared_ptr<const RestMesh> mesh;
    v1::SessionOptions options;
    std::vector<float> cut_t;
    std::vector<std::string> notes;
    BackendChoice backend = BackendChoice::Auto;  ///< the server's choice (ServerOptions::backend)
  };
  /// Creates the Extractor. Errors from Extractor::Create pass through.
  static StatusOr<std::shared_ptr<Session>> Create(Spec spec, WorkerPool* pool);

  const std::string& id() const { return spec_.id; }
  const std::string& token() const { return spec_.token; }
  const Spec& spec() const { return spec_; }
  bool CheckToken(const std::string& t) const;  ///< its hash against token_sha256, constant-time
  Strand& strand() { return strand_; }

  /// Runs one frame (on the strand): checks the frame number, ids, counts and values, infers
  /// breaks, feeds the extractor and encodes the surface. On error nothing changes.
  /// The surface is kept for Resend (the last `resend_frames`).
  Status RunFrame(const FrameJob& job, EncodeState* enc, int64_t out_chunk, int64_t resend_frames,
                  std::vector<v1::FrameOut>* out, int64_t* bytes_out);

  /// Keeps the surface just served by RunFrame (`header` as sent) for Resend, dropping the
  /// oldest beyond `keep` (on the strand).
  void KeepForResend(const v1::SurfaceHeader& header, int64_t keep);
  /// Encodes again, into `out`, the kept surfaces of the frames after `after` up to the last
  /// one served, for a new stream (`enc` fresh) that resumes with the client holding frames
  /// up to `after` (on the strand). OUT_OF_RANGE, naming the frames, when some of them are no
  /// longer kept; INVALID_ARGUMENT when `after` is beyond the last frame served.
  Status Resend(int64_t after, EncodeState* enc, int64_t out_chunk, std::vector<v1::FrameOut>* out) const;

  /// Info for GetSession/ListSessions (thread-safe).
  v1::SessionInfo Info() const;
  int64_t next_frame() const { return next_frame_.load(); }
  int64_t memory_bytes() const;
  static int64_t EstimateMemory(int64_t particles, int64_t tets, int64_t bonds);

  /// One stream at a time.
  bool TryAttach();
  void Detach();
  bool attached() const { return attached_.load(); }
  void Touch();
  double IdleSeconds() const;

  /// Persistence (server/StateStore.h): the mutable part of the session.
  struct Persisted {
    Extractor::State extractor;
    std::vector<uint8_t> broken;     ///< B, sticky broken bits (sent + inferred)
    std::vector<float> last_positions;  ///< N x 3, empty before the first frame
    int64_t next_frame = 0;
  };
  Persisted SaveState() const;     ///< call on the strand (or with no stream attached)
  Status RestoreState(const Persisted& p);

  /// Resend buffer: the last surfaces served, oldest first. Consecutive frames of one topology
  /// and pieces version share those arrays. Persisted by StateStore::SaveKept, so that a
  /// restarted server can still send a surface the killed one had served but the client had
  /// not received.
  struct Kept {
    v1::SurfaceHeader header;
    std::shared_ptr<const Surface> topology;  // indices, interior, owner, piece, rest of its versions
    std::vector<float> positions, normals;
  };
  const std::deque<Kept>& kept() const { return kept_; }  ///< call on the strand
  /// Replaces the resend buffer (at load, before any stream), oldest first.
  void RestoreKept(std::deque<Kept> kept);

 private:
  Session(Spec spec, WorkerPool* pool) : spec_(std::move(spec)), strand_(pool) {}
  // Declared first, so destroyed last: once every other member has freed its memory, the
  // allocator gives its free pages back to the system (malloc_trim), so that the process
  // shrinks when sessions close instead of keeping their peak.
  struct ReturnFreedMemory {
    ~ReturnFreedMemory();
  } return_freed_memory_;
  Spec spec_;
  Strand strand_;
  std::unique_ptr<Extractor> ex_;
  std::vector<uint8_t> broken_;
  std::atomic<int64_t> broken_count_{0};
  std::vector<float> last_positions_;
  std::vector<float> scratch_;
  std::atomic<int64_t> next_frame_{0};
  std::atomic<bool> attached_{false};
  std::atomic<int64_t> last_touch_ns_{0};
  mutable std::mutex stats_mu_;
  v1::SessionStats stats_;
  void CountKeptBytes();
  std::deque<Kept> kept_;
  std::atomic<int64_t> kept_bytes_{0};
};

void AddTimes(const v1::StageTimes& a, v1::StageTimes* sum);

}  // namespace shardmesh::server
