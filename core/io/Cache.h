// shardmesh: simulation caches, an HDF5 file of a whole run (layout: docs/cache-format.md).
//
// Shapes (N particles, T tets, B bonds, F frames, K_f bonds newly broken in frame f):
//   /rest/positions          N x 3      float64  rest positions X
//   /rest/tets               T x 4      int32    optional; absent = build by Delaunay
//   /rest/bonds              B x 2      int32    optional; absent = the mesh edges
//   /frames/positions        F x N x 3  float32  world positions, one chunk per frame, deflated
//   /frames/time             F          float64  simulated time of each frame (NaN = unknown)
//   /frames/broken_offsets   F + 1      int64    frame f's ids are broken_ids[off[f], off[f+1])
//   /frames/broken_ids       sum K_f    int32    bond ids (rows of /rest/bonds), newly broken
// Root attributes: format = "shardmesh-cache", version = 1, break_stretch (float64, 0 = the
// cache lists its breaks; > 0 = breaks are to be inferred from stretch at that threshold),
// max_edge (float64, 0 = default carving bound for a Delaunay rest mesh).
//
// The writer is what a simulator calls (append a frame at a time; the file is valid after
// every AppendFrame, so a crashed run can still be replayed up to its last frame); the reader
// serves `shardmesh replay`. Both are move-only and single-threaded.
#pragma once

#include "core/common/Status.h"
#include "core/mesh/RestMesh.h"

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

namespace shardmesh {

/// What a cache says about the rest configuration.
struct CacheRest {
  std::vector<Vec3d> X;        ///< N rest positions
  std::vector<Tet> tets;       ///< T x 4, empty = build by Delaunay
  std::vector<Edge> bonds;     ///< B x 2, empty = the mesh edges
  double break_stretch = 0;    ///< > 0: infer breaks from stretch at this threshold
  double max_edge = 0;         ///< carving bound for Delaunay (0 = default)
};

struct CacheWriteOptions {
  int deflate = 1;           ///< zlib level 0..9 for frame positions (shuffle applied too)
  bool flush_every_frame = true;  ///< flush after each frame (crash-safe, a little slower)
};

/// Multiple of the median nearest-neighbour spacing used as the default carving bound.
inline constexpr double kDefaultMaxEdgeFactor = 3.0;

/// Median over the particles of the distance to the nearest other particle (the nearest
/// neighbour is always a Delaunay neighbour, so this runs one Delaunay). InvalidArgument for
/// fewer than 4 particles.
StatusOr<double> MedianNeighbourSpacing(const std::vector<Vec3d>& X);

/// The rest mesh a cache (or a session created from particles) describes: with tets,
/// FinalizeRestMesh(X, tets, bonds); without, Delaunay of X carved (core/mesh/Build.h) by the
/// bonds when there are bonds (every tet edge a bond), else by the length bound max_edge
/// (0 = kDefaultMaxEdgeFactor x MedianNeighbourSpacing). `used_max_edge` receives the bound.
StatusOr<RestMesh> BuildRestMesh(const CacheRest& rest, MeshReport* report = nullptr,
                                 double* used_max_edge = nullptr);

class CacheWriter {
 public:
  /// Creates (truncates) `path` and writes the rest configuration. Errors name the element:
  /// non-finite rest coordinates, tet/bond ids out of range [0, N), negative break_stretch.
  static StatusOr<std::unique_ptr<CacheWriter>> Create(const std::string& path, const CacheRest& rest,
                                                       const CacheWriteOptions& options = {});
  ~CacheWriter();

  /// Appends one frame: `positions` N x 3 float32, `broken` the ids of bonds newly broken in
  /// this frame (each in [0, B), B = the bonds given, or unchecked when the cache has no
  /// bonds), `time` the simulated time (NaN when unknown). Non-finite positions are refused.
  Status AppendFrame(const float* positions, size_t num_floats, const std::vector<int32_t>& broken,
                     double time = std::numeric_limits<double>::quiet_NaN());
  /// Flushes and closes the file; further calls fail. The destructor closes too.
  Status Close();

  int64_t num_frames() const { return frames_; }
  int64_t num_particles() const { return n_; }

 private:
  struct Impl;
  explicit CacheWriter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  int64_t frames_ = 0, n_ = 0, b_ = 0, broken_total_ = 0;
  bool flush_ = true;
  int deflate_ = 1;
};

class CacheReader {
 public:
  /// Opens a cache and reads its rest configuration and frame index; checks the format
  /// attribute, the shapes and the offsets (errors name the dataset).
  static StatusOr<std::unique_ptr<CacheReader>> Open(const std::string& path);
  ~CacheReader();

  const CacheRest& rest() const { return rest_; }
  int64_t num_frames() const { return int64_t(offsets_.empty() ? 0 : offsets_.size() - 1); }
  int64_t num_particles() const { return int64_t(rest_.X.size()); }
  const std::string& path() const { return path_; }

  /// Reads frame `f` in [0, num_frames()): positions (N x 3 float32) and newly broken ids.
  Status ReadFrame(int64_t f, std::vector<float>* positions, std::vector<int32_t>* broken,
                   double* time = nullptr) const;

 private:
  struct Impl;
  CacheReader(std::unique_ptr<Impl> impl, std::string path);
  std::unique_ptr<Impl> impl_;
  std::string path_;
  CacheRest rest_;
  std::vector<int64_t> offsets_;
  std::vector<double> times_;
};

}  // namespace shardmesh
