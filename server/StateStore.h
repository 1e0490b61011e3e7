// shardmesh: `--state-dir` persistence, so that sessions survive a restart of the server.
//
// Layout (docs/protocol.md, "Persistence"): one folder per session, <dir>/<session id>/, with
//   spec.h5   written once at creation: /X (N x 3 float64), /tets (T x 4 int32, the finalized
//             tets, so the rebuilt mesh is identical), /bonds (B x 2 int32), /cut_t (E float32,
//             optional), /options (the SessionOptions message, serialized bytes as uint8);
//             root attributes token_sha256 (the SHA-256 of the token, hex: the token itself
//             is never stored), created (unix seconds)
//   state.h5  rewritten after every frame through state.h5.tmp, fsync, rename and an fsync of
//             the folder (a crash at any point leaves the old state or the new one whole):
//             /rotations (N x 4 float32 quaternions w, x, y, z), /bond_broken (B uint8: the extractor's bits), /vertex_keys
//             (int64, the extractor's vertex identities in id order),
//             /broken (B uint8: sent + inferred, the inference's bits), /positions (N x 3
//             float32, the last full positions; absent before the first frame); root
//             attributes next_frame, extractor_frames
// The folders are 0700 and the files 0600: only the server's user reads them.
#pragma once

#include "core/common/Status.h"
#include "server/Session.h"

#include <string>
#include <vector>

namespace shardmesh::server {

class StateStore {
 public:
  /// Opens (creating it, mode 0700, where missing) a state dir and checks that a state file
  /// can be written there. FailedPrecondition naming the path and the reason otherwise (not a
  /// folder, not writable, cannot be created), so that a server never starts with a state
  /// dir it cannot use.
  static StatusOr<std::unique_ptr<StateStore>> Open(const std::string& dir);
  explicit StateStore(std::string dir) : dir_(std::move(dir)) {}
  const std::string& dir() const { return dir_; }

  /// Creates the folder of a new session and writes spec.h5.
  Status SaveSpec(const Session& s) const;
  /// Rewrites state.h5 (call on the session's strand, after a frame).
  Status SaveState(const Session& s) const;
  /// Writes the resend buffer's newest surface (kept/frame_<F>.h5, its topology in
  /// kept/topology_<version>_<pieces>.h5 once) and removes the files the buffer no longer
  /// holds. Call on the strand after a frame, before SaveState: a kill between the two leaves
  /// a surface of a frame the state does not have yet, which the load ignores (the frame runs
  /// again, with the same result).
  Status SaveKept(const Session& s) const;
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
