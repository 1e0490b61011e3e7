// shardmesh: `--state-dir` persistence, so that sessions survive a restart of the server.
//
// Layout (docs/protocol.md, "Persistence"): one folder per session, <dir>/<session id>/, with
//   spec.h5   written once at creation: /X (N x 3 float64), /tets (T x 4 int32, the finalized
//             tets, so the rebuilt mesh is identical), /bonds (B x 2 int32), /cut_t (E float32,
//             optional), /options (the SessionOptions message, serialized bytes as uint8);
//             root attributes token, created (unix seconds)
//   state.h5  rewritten after every frame through state.h5.tmp + rename (never half written):
//             /rotations (N x 9 float32), /bond_broken (B uint8: the extractor's bits), /vertex_keys
//             (int64, the extractor's vertex identities in id order),
//             /broken (B uint8: sent + inferred, the inference's bits), /positions (N x 3
//             float32, the last full positions; absent before the first frame); root
//             attributes next_frame, extractor_frames
// Files are created with the process umask; the token is a secret, keep the folder private.
#pragma once

#include "core/common/Status.h"
#include "server/Session.h"

#include <string>
#include <vector>

namespace shardmesh::server {

class StateStore {
 public:
  explicit StateStore(std::string dir) : dir_(std::move(dir)) {}
  const std::string& dir() const { return dir_; }

  /// Creates the folder of a new session and writes spec.h5.
  Status SaveSpec(const Session& s) const;
  /// Rewrites state.h5 (call on the session's strand, after a frame).
  Status SaveState(const Session& s) const;
  /// Removes a session's folder.
  void Remove(const std::string& id) const;
  /// Loads every session folder; a folder that fails to load is reported in `errors` (with
  /// the folder's name) and skipped.
  std::vector<std::shared_ptr<Session>> LoadAll(WorkerPool* pool, BackendChoice backend,
                                                std::vector<std::string>* errors) const;

 private:
  StatusOr<std::shared_ptr<Session>> Load(const std::string& id, WorkerPool* pool, BackendChoice backend) const;
  std::string dir_;
};

}  // namespace shardmesh::server
