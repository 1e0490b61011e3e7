// shardmesh: one interface over everything a run can be replayed or recorded from
// (`shardmesh replay`, `shardmesh record`): a shardmesh cache (core/io/Cache.h), a LAMMPS
// text dump of one or more files (core/io/LammpsDump.h), or a folder of per-frame particle
// files as `shardmesh sim --out` writes them (particles_<frame>.bin, N x 3 little-endian
// float32; sim/Stream.h ParticleFileSink).
//
// Detection (OpenFrameSource), by content first:
//   - a file starting with the HDF5 signature: a cache;
//   - a file whose first line starts with "ITEM:": a LAMMPS dump; several such files (or a
//     glob pattern matching them) are one dump ordered by timestep;
//   - a folder: its particles_*.bin files when there are any, else its LAMMPS dump files.
// Anything else is refused with a message saying what each form would need.
//
// Sources other than a cache carry positions only: rest() is the first frame (as double),
// with no tets and no bonds, and lists_breaks() is false (breaks must be inferred from
// stretch, core/extract/BreakInference.h).
#pragma once

#include "core/io/Cache.h"

#include <memory>
#include <string>
#include <vector>

namespace shardmesh {

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// Rest configuration (N particles); break_stretch / max_edge as stored (0 when unknown).
  virtual const CacheRest& rest() const = 0;
  virtual int64_t num_frames() const = 0;
  /// Frame f in [0, num_frames()): positions N x 3 float32, bonds newly broken (always empty
  /// when lists_breaks() is false), simulated time (NaN when unknown).
  virtual Status ReadFrame(int64_t f, std::vector<float>* positions, std::vector<int32_t>* broken,
                           double* time = nullptr) const = 0;
  /// True for a cache that lists its breaks (break_stretch attribute 0).
  virtual bool lists_breaks() const = 0;
  /// "cache", "LAMMPS dump" or "particle files", for messages.
  virtual const char* kind() const = 0;
  /// What was read but left out, for the user (e.g. a dump's last snapshot, incomplete).
  virtual std::vector<std::string> warnings() const { return {}; }
};

/// Opens `inputs` (one path, a glob pattern, a folder, or several dump files) as above.
StatusOr<std::unique_ptr<FrameSource>> OpenFrameSource(const std::vector<std::string>& inputs);

/// The rest configuration a run of `src` uses: src.rest() with `break_stretch` (>= 0) and
/// `max_edge` (> 0) in place of the stored values where given (-1 and 0 keep them). Refuses
/// non-finite values, a negative max edge, and a source that lists no breaks and has no break
/// stretch from either place (the message names `what` and the option to pass).
StatusOr<CacheRest> ResolveRest(const FrameSource& src, double break_stretch, double max_edge,
                                const std::string& what);

}  // namespace shardmesh
