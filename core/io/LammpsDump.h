// shardmesh: LAMMPS text dumps (`dump custom`) as a frame source (docs/cache-format.md,
// section "LAMMPS dumps").
//
// A dump is one or more text files, each holding one or more snapshots:
//
//   ITEM: TIMESTEP            (first item of every snapshot)
//   100
//   ITEM: TIME                (optional, dump_modify time yes: simulated time)
//   0.5
//   ITEM: NUMBER OF ATOMS
//   8
//   ITEM: BOX BOUNDS pp pp pp (3 lines of 2 numbers, or 3 with tilt factors; not used)
//   0 1 ...
//   ITEM: ATOMS id type x y z (any columns in any order; rows in any order)
//   1 1 0.0 0.0 0.0
//   ...
//
// (ITEM: UNITS, one line, is skipped too.) The columns used are `id` and either `xu yu zu`
// (unwrapped, preferred when present) or `x y z`; all others are ignored. Scaled
// coordinates (`xs ys zs`) alone are refused. Particles are numbered by ascending LAMMPS id:
// particle i is the i-th smallest id of the first snapshot, which is the index `owner`
// reports. Every snapshot must hold exactly the first one's ids.
//
// Snapshots from several files are ordered by timestep (files need not be named in order);
// timesteps must strictly increase. Positions are the simulation's length unit, unchanged.
//
// Errors name file, line and what was wrong: a missing column, a wrong atom count (rows
// against NUMBER OF ATOMS, or a count that differs from the first snapshot), a duplicate id,
// an id that is not in the first snapshot, a non-numeric value, a NaN or infinite value, an
// unknown or misplaced ITEM. Open() checks the structure of every snapshot and the values of
// the first; ReadFrame() checks the values of the snapshot it reads.
#pragma once

#include "core/common/Status.h"
#include "core/common/Vec.h"

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

namespace shardmesh {

class LammpsDump {
 public:
  /// Scans `files` (at least one; each one or more snapshots) and reads the first snapshot.
  static StatusOr<std::unique_ptr<LammpsDump>> Open(const std::vector<std::string>& files);
  ~LammpsDump();

  int64_t num_frames() const { return int64_t(frames_.size()); }
  int64_t num_particles() const { return int64_t(ids_.size()); }
  /// The LAMMPS id of each particle, ascending (N).
  const std::vector<int64_t>& ids() const { return ids_; }
  /// Positions of the first snapshot as written (double), N x 3: the rest configuration.
  const std::vector<Vec3d>& first_positions() const { return first_; }
  /// Timestep number and simulated time (NaN without ITEM: TIME) of snapshot f.
  int64_t timestep(int64_t f) const { return frames_[size_t(f)].timestep; }
  double time(int64_t f) const { return frames_[size_t(f)].time; }
  const std::vector<std::string>& files() const { return files_; }
  /// What was left out: a file that ends inside a snapshot (a run still writing, or one that
  /// stopped mid-write) keeps its whole snapshots, and this names the incomplete one.
  const std::vector<std::string>& warnings() const { return warnings_; }

  /// Reads snapshot f in [0, num_frames()): positions N x 3 float32 in particle order.
  Status ReadFrame(int64_t f, std::vector<float>* positions, double* time = nullptr) const;

 private:
  struct Snapshot {
    size_t file = 0;
    int64_t offset = 0;       ///< byte offset of the first ATOMS row
    int64_t line = 0;         ///< 1-based line number of the first ATOMS row
    int64_t timestep = 0;
    int64_t step_line = 0;    ///< line of the timestep value
    double time = std::numeric_limits<double>::quiet_NaN();
    int64_t num_atoms = 0;
    int id_col = -1, xyz_col[3] = {-1, -1, -1}, num_cols = 0;
  };
  LammpsDump() = default;
  Status ScanFile(size_t file, std::vector<Snapshot>* out) const;
  /// Parses the rows of `s`; `positions` (3 N doubles) in particle order. With `collect_ids`
  /// (the first snapshot) the ids are gathered instead of looked up.
  Status ParseRows(const Snapshot& s, std::vector<double>* xyz, std::vector<int64_t>* row_ids,
                   bool collect_ids) const;
  int64_t IndexOf(int64_t id) const;

  std::vector<std::string> files_;
  std::vector<std::string> warnings_;
  std::vector<Snapshot> frames_;
  std::vector<int64_t> ids_;
  std::vector<Vec3d> first_;
  int64_t dense_base_ = 0;  ///< ids are dense_base_ + i when dense_ is true
  bool dense_ = false;
  std::unordered_map<int64_t, int64_t> index_;  ///< id -> particle when not dense
};

/// True when `path` is a regular file whose first line starts with "ITEM:".
bool LooksLikeLammpsDump(const std::string& path);

}  // namespace shardmesh
