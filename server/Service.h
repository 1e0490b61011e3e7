// shardmesh: the gRPC service (callback API, gRFC L67). Reactions never block: frames are
// assembled on gRPC's threads (memcpy of chunks only) and handed to the session's Strand on
// the server's WorkerPool; surfaces come back as messages that the stream writes one at a
// time (OnWriteDone is the backpressure signal). A stream reads a frame only while fewer than
// Limits::queue_depth of its frames are unfinished (read, not yet fully written back). The
// methods are registered raw: every message is parsed here (wire::ParseMessage), so bytes that
// are not a valid message end the call with INVALID_ARGUMENT naming it.
#pragma once

#include "proto/shardmesh.grpc.pb.h"
#include "server/Session.h"
#include "server/StateStore.h"

#include <atomic>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

namespace shardmesh::server {

class StreamReactor;
class CreateReactor;

/// Counters shown by GetStats.
struct GlobalStats {
  std::atomic<int64_t> sessions_created{0}, sessions_expired{0}, frames{0}, bytes_in{0}, bytes_out{0}, rejected{0};
  std::mutex mu;
  v1::StageTimes total_times;
};

/// The service's methods, registered raw (ByteBuffer in and out): each parses its messages
/// itself (wire::ParseMessage), so malformed bytes get INVALID_ARGUMENT naming the message.
using RawShardmeshService = v1::Shardmesh::WithRawCallbackMethod_CreateSession<
    v1::Shardmesh::WithRawCallbackMethod_Stream<v1::Shardmesh::WithRawCallbackMethod_ListSessions<
        v1::Shardmesh::WithRawCallbackMethod_GetSession<v1::Shardmesh::WithRawCallbackMethod_CloseSession<
            v1::Shardmesh::WithRawCallbackMethod_GetStats<v1::Shardmesh::Service>>>>>>;

class Service final : public RawShardmeshService {
 public:
  /// `store` may be null (no persistence). Loads persisted sessions from it.
  /// `backend` runs every session's extraction (auto: the GPU where there is one).
  Service(Limits limits, int worker_threads, std::unique_ptr<StateStore> store,
          BackendChoice backend = BackendChoice::Auto);
  ~Service() override;

  grpc::ServerReadReactor<grpc::ByteBuffer>* CreateSession(grpc::CallbackServerContext* ctx,
                                                           grpc::ByteBuffer* response) override;
  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* Stream(grpc::CallbackServerContext* ctx) override;
  grpc::ServerUnaryReactor* ListSessions(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                         grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* GetSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                       grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* CloseSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                         grpc::ByteBuffer* resp) override;
  grpc::ServerUnaryReactor* GetStats(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* req,
                                     grpc::ByteBuffer* resp) override;

  /// Graceful shutdown, step 1: streams stop reading, finish their in-flight frames and end
  /// with UNAVAILABLE ("server shutting down; resume at frame K"). Then Server::Shutdown.
  void BeginShutdown();
  /// Waits until every stream has ended (or the timeout passes); true when all ended.
  bool WaitStreamsEnded(double timeout_s);

  // Used by the reactors.
  const Limits& limits() const { return limits_; }
  BackendChoice backend() const { return backend_; }
  /// The access key CreateSession and ListSessions need (empty: none); set before serving.
  void set_auth_key(const std::string& key) { auth_key_sha256_ = key.empty() ? std::string() : TokenHash(key); }
  /// OK where no key is set or `ctx` carries it (x-shardmesh-auth-key), else UNAUTHENTICATED.
  Status CheckAuthKey(const grpc::CallbackServerContext* ctx) const;
  WorkerPool* pool() { return pool_.get(); }
  GlobalStats& stats() { return stats_; }
  const StateStore* store() const { return store_.get(); }
  /// Session from the call's metadata: NOT_FOUND / UNAUTHENTICATED / INVALID_ARGUMENT.
  StatusOr<std::shared_ptr<Session>> Authenticate(const grpc::CallbackServerContext* ctx);
  /// Adds a built session (limits checked again). Returns its id.
  Status Register(std::shared_ptr<Session> s);
  /// Checks the session-count and memory limits for a session of this size.
  Status CheckCapacity(int64_t particles, int64_t tets, int64_t bonds);
  /// Unfinished creates: one more (RESOURCE_EXHAUSTED past max_pending_creates), one done
  /// (with the bytes it held), its arrays grown by `bytes`, and whether their bytes and the
  /// sessions' still fit the memory bound.
  Status BeginPendingCreate(CreateReactor* r);
  void EndPendingCreate(CreateReactor* r, int64_t bytes);
  void AddPendingCreateBytes(int64_t bytes) { pending_create_bytes_ += bytes; }
  Status CheckPendingCreates();
  std::string NewId();
  std::string NewToken();
  void StreamStarted(StreamReactor* r);
  void StreamEnded(StreamReactor* r);  ///< OnDone: the reactor is about to be deleted
  void StreamFinished();                ///< its status is decided (shutdown waits for these)
  bool shutting_down() const { return shutting_down_.load(); }
  void CountRejected() { stats_.rejected++; }

 private:
  // The unary methods on parsed messages: the status to answer with, `resp` filled when OK.
  grpc::Status DoListSessions(grpc::CallbackServerContext* ctx, const v1::ListSessionsRequest& req,
                              v1::ListSessionsResponse* resp);
  grpc::Status DoGetSession(grpc::CallbackServerContext* ctx, const v1::GetSessionRequest& req, v1::SessionInfo* resp);
  grpc::Status DoCloseSession(grpc::CallbackServerContext* ctx, const v1::CloseSessionRequest& req,
                              v1::CloseSessionResponse* resp);
  grpc::Status DoGetStats(grpc::CallbackServerContext* ctx, const v1::GetStatsRequest& req, v1::ServerStats* resp);
  void ReaperLoop();
  Limits limits_;
  BackendChoice backend_ = BackendChoice::Auto;
  std::string auth_key_sha256_;
  std::unique_ptr<WorkerPool> pool_;
  std::unique_ptr<StateStore> store_;
  std::mutex mu_;
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  std::set<StreamReactor*> streams_;
  std::mutex active_mu_;
  int64_t active_streams_ = 0;
  std::set<CreateReactor*> creates_;            // under mu_: the creates under way
  std::atomic<int64_t> pending_create_bytes_{0};
  std::condition_variable streams_cv_;
  GlobalStats stats_;
  std::atomic<bool> shutting_down_{false};
  std::chrono::steady_clock::time_point started_;
  std::mutex reaper_mu_;
  std::condition_variable reaper_cv_;
  bool stop_reaper_ = false;
  std::thread reaper_;
};

}  // namespace shardmesh::server
