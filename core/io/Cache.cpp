#include "core/io/Cache.h"

#include "core/io/H5.h"
#include "core/mesh/Build.h"

#include <algorithm>

#include <cmath>

namespace shardmesh {

namespace {
constexpr const char* kFormat = "shardmesh-cache";
constexpr int64_t kVersion = 1;

Status CheckIds(const std::string& what, const int32_t* ids, size_t count, int per, int64_t n) {
  for (size_t k = 0; k < count; ++k)
    if (ids[k] < 0 || ids[k] >= n)
      return InvalidArgument("{} {}: particle id {} out of range [0, {})", what, k / size_t(per), ids[k], n);
  return absl::OkStatus();
}
}  // namespace

namespace {
// The Delaunay tets the spacing is measured on (at least 4 particles).
StatusOr<std::vector<Tet>> SpacingDelaunay(const std::vector<Vec3d>& X) {
  if (X.size() < 4) return InvalidArgument("nearest-neighbour spacing needs at least 4 particles, got {}", X.size());
  return DelaunayTets(X);
}

// Median nearest-neighbour distance from the Delaunay tets of X (a nearest neighbour is
// always a Delaunay neighbour).
StatusOr<double> MedianSpacingOfDelaunay(const std::vector<Vec3d>& X, const std::vector<Tet>& tets) {
  std::vector<double> nn(X.size(), std::numeric_limits<double>::infinity());
  for (const Tet& t : tets)
    for (const auto& e : kTetEdgeVerts) {
      const int32_t a = t[size_t(e[0])], b = t[size_t(e[1])];
      const double d = Norm(X[size_t(a)] - X[size_t(b)]);
      nn[size_t(a)] = std::min(nn[size_t(a)], d);
      nn[size_t(b)] = std::min(nn[size_t(b)], d);
    }
  nn.erase(std::remove_if(nn.begin(), nn.end(), [](double d) { return !std::isfinite(d) || d <= 0; }), nn.end());
  if (nn.empty()) return InvalidArgument("nearest-neighbour spacing: all {} particles coincide", X.size());
  std::nth_element(nn.begin(), nn.begin() + std::ptrdiff_t(nn.size() / 2), nn.end());
  return nn[nn.size() / 2];
}
}  // namespace

StatusOr<double> MedianNeighbourSpacing(const std::vector<Vec3d>& X) {
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<Tet> tets, SpacingDelaunay(X));
  return MedianSpacingOfDelaunay(X, tets);
}

StatusOr<RestMesh> BuildRestMesh(const CacheRest& rest, MeshReport* report, double* used_max_edge) {
  if (!rest.tets.empty()) {
    if (used_max_edge) *used_max_edge = 0;
    return FinalizeRestMesh(rest.X, rest.tets, rest.bonds, report);
  }
  CarveOptions carve;
  if (!rest.bonds.empty()) {
    carve.rule = CarveRule::Bonds;
    carve.bonds = rest.bonds;
    if (used_max_edge) *used_max_edge = 0;
  } else {
    carve.rule = CarveRule::Length;
    double L = rest.max_edge;
    if (!(L > 0)) {  // the default bound needs the spacing: one Delaunay serves both
      SHARDMESH_ASSIGN_OR_RETURN(std::vector<Tet> tets, SpacingDelaunay(rest.X));
      SHARDMESH_ASSIGN_OR_RETURN(double h, MedianSpacingOfDelaunay(rest.X, tets));
      carve.max_edge = kDefaultMaxEdgeFactor * h;
      carve.delaunay = &tets;
      if (used_max_edge) *used_max_edge = carve.max_edge;
      return BuildFromParticles(rest.X, carve, report);
    }
    carve.max_edge = L;
    if (used_max_edge) *used_max_edge = L;
  }
  return BuildFromParticles(rest.X, carve, report);
}

struct CacheWriter::Impl {
  h5::File file;
};
struct CacheReader::Impl {
  h5::File file;
};

CacheWriter::CacheWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
CacheWriter::~CacheWriter() { (void)Close(); }

StatusOr<std::unique_ptr<CacheWriter>> CacheWriter::Create(const std::string& path, const CacheRest& rest,
                                                           const CacheWriteOptions& options) {
  const int64_t n = int64_t(rest.X.size());
  if (n == 0) return InvalidArgument("{}: a cache needs at least one rest particle", path);
  for (size_t i = 0; i < rest.X.size(); ++i)
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(rest.X[i][c]))
        return InvalidArgument("{}: rest particle {}: coordinate {} is not finite", path, i, "xyz"[c]);
  SHARDMESH_RETURN_IF_ERROR(CheckIds("tet", rest.tets.empty() ? nullptr : rest.tets[0].data(), 4 * rest.tets.size(), 4, n));
  SHARDMESH_RETURN_IF_ERROR(CheckIds("bond", rest.bonds.empty() ? nullptr : rest.bonds[0].data(), 2 * rest.bonds.size(), 2, n));
  if (!std::isfinite(rest.break_stretch) || rest.break_stretch < 0)
    return InvalidArgument("{}: break_stretch {} must be finite and >= 0", path, rest.break_stretch);
  if (options.deflate < 0 || options.deflate > 9)
    return InvalidArgument("{}: deflate level {} not in [0, 9]", path, options.deflate);

  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::Create(path));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "format", kFormat));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "version", kVersion));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "break_stretch", rest.break_stretch));
  SHARDMESH_RETURN_IF_ERROR(f.WriteAttr("/", "max_edge", rest.max_edge));
  SHARDMESH_RETURN_IF_ERROR(f.Write<double>("/rest/positions", &rest.X[0].x, {n, 3}));
  if (!rest.tets.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<int32_t>("/rest/tets", rest.tets[0].data(), {int64_t(rest.tets.size()), 4}));
  if (!rest.bonds.empty())
    SHARDMESH_RETURN_IF_ERROR(f.Write<int32_t>("/rest/bonds", rest.bonds[0].data(), {int64_t(rest.bonds.size()), 2}));
  const int64_t zero = 0;
  SHARDMESH_RETURN_IF_ERROR(f.AppendRows<int64_t>("/frames/broken_offsets", &zero, 1, {}, {0, 4096}).status());
  if (options.flush_every_frame) SHARDMESH_RETURN_IF_ERROR(f.Flush());
  auto impl = std::make_unique<Impl>(Impl{std::move(f)});
  std::unique_ptr<CacheWriter> w(new CacheWriter(std::move(impl)));
  w->n_ = n;
  w->b_ = int64_t(rest.bonds.size());
  w->flush_ = options.flush_every_frame;
  w->deflate_ = options.deflate;
  return w;
}

Status CacheWriter::AppendFrame(const float* positions, size_t num_floats, const std::vector<int32_t>& broken,
                                double time) {
  if (!impl_) return FailedPrecondition("cache writer is closed");
  const std::string& name = impl_->file.name();
  if (num_floats != size_t(3 * n_))
    return InvalidArgument("{}: frame {}: {} floats, expected 3 x {} particles", name, frames_, num_floats, n_);
  for (size_t i = 0; i < num_floats; ++i)
    if (!std::isfinite(positions[i]))
      return InvalidArgument("{}: frame {}: particle {}: coordinate {} is not finite", name, frames_, i / 3,
                             "xyz"[i % 3]);
  for (size_t k = 0; k < broken.size(); ++k)
    if (broken[k] < 0 || (b_ > 0 && broken[k] >= b_))
      return InvalidArgument("{}: frame {}: broken bond {} (entry {}) out of range [0, {})", name, frames_,
                             broken[k], k, b_);
  h5::File& f = impl_->file;
  SHARDMESH_RETURN_IF_ERROR(
      f.AppendRows<float>("/frames/positions", positions, 1, {n_, 3}, {deflate_, 1}).status());
  SHARDMESH_RETURN_IF_ERROR(f.AppendRows<double>("/frames/time", &time, 1, {}, {0, 4096}).status());
  if (!broken.empty())
    SHARDMESH_RETURN_IF_ERROR(
        f.AppendRows<int32_t>("/frames/broken_ids", broken.data(), int64_t(broken.size()), {}, {deflate_, 65536}).status());
  broken_total_ += int64_t(broken.size());
  SHARDMESH_RETURN_IF_ERROR(f.AppendRows<int64_t>("/frames/broken_offsets", &broken_total_, 1, {}, {0, 4096}).status());
  ++frames_;
  if (flush_) SHARDMESH_RETURN_IF_ERROR(f.Flush());
  return absl::OkStatus();
}

Status CacheWriter::Close() {
  if (!impl_) return absl::OkStatus();
  Status s = impl_->file.Flush();
  impl_.reset();
  return s;
}

CacheReader::CacheReader(std::unique_ptr<Impl> impl, std::string path) : impl_(std::move(impl)), path_(std::move(path)) {}
CacheReader::~CacheReader() = default;

StatusOr<std::unique_ptr<CacheReader>> CacheReader::Open(const std::string& path) {
  SHARDMESH_ASSIGN_OR_RETURN(h5::File f, h5::File::Open(path));
  if (!f.HasAttr("/", "format")) return InvalidArgument("{}: not a shardmesh cache (no format attribute)", path);
  SHARDMESH_ASSIGN_OR_RETURN(std::string format, f.ReadStringAttr("/", "format"));
  if (format != kFormat) return InvalidArgument("{}: format attribute is '{}', expected '{}'", path, format, kFormat);
  SHARDMESH_ASSIGN_OR_RETURN(int64_t version, f.ReadIntAttr("/", "version"));
  if (version != kVersion) return InvalidArgument("{}: cache version {} not supported (this build reads {})", path, version, kVersion);

  CacheRest rest;
  if (f.HasAttr("/", "break_stretch")) {
    SHARDMESH_ASSIGN_OR_RETURN(rest.break_stretch, f.ReadDoubleAttr("/", "break_stretch"));
  }
  if (f.HasAttr("/", "max_edge")) {
    SHARDMESH_ASSIGN_OR_RETURN(rest.max_edge, f.ReadDoubleAttr("/", "max_edge"));
  }
  SHARDMESH_ASSIGN_OR_RETURN(std::vector<double> X, f.Read<double>("/rest/positions", nullptr, 2, {3}));
  const int64_t n = int64_t(X.size() / 3);
  if (n == 0) return InvalidArgument("{}: /rest/positions is empty", path);
  rest.X.resize(size_t(n));
  for (int64_t i = 0; i < n; ++i) {
    rest.X[size_t(i)] = {X[3 * i], X[3 * i + 1], X[3 * i + 2]};
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(X[3 * i + c]))
        return InvalidArgument("{}: /rest/positions row {}: coordinate {} is not finite", path, i, "xyz"[c]);
  }
  if (f.Has("/rest/tets")) {
    SHARDMESH_ASSIGN_OR_RETURN(std::vector<int32_t> t, f.Read<int32_t>("/rest/tets", nullptr, 2, {4}));
    SHARDMESH_RETURN_IF_ERROR(CheckIds(path + ": /rest/tets row", t.data(), t.size(), 4, n));
    rest.tets.resize(t.size() / 4);
    for (size_t k = 0; k < rest.tets.size(); ++k) rest.tets[k] = {t[4 * k], t[4 * k + 1], t[4 * k + 2], t[4 * k + 3]};
  }
  if (f.Has("/rest/bonds")) {
    SHARDMESH_ASSIGN_OR_RETURN(std::vector<int32_t> b, f.Read<int32_t>("/rest/bonds", nullptr, 2, {2}));
    SHARDMESH_RETURN_IF_ERROR(CheckIds(path + ": /rest/bonds row", b.data(), b.size(), 2, n));
    rest.bonds.resize(b.size() / 2);
    for (size_t k = 0; k < rest.bonds.size(); ++k) rest.bonds[k] = {b[2 * k], b[2 * k + 1]};
  }

  std::vector<int64_t> offsets = {0};
  int64_t frames = 0;
  if (f.Has("/frames/positions")) {
    SHARDMESH_ASSIGN_OR_RETURN(h5::DatasetInfo info, f.Info("/frames/positions"));
    if (info.dims.size() != 3 || info.dims[1] != n || info.dims[2] != 3)
      return InvalidArgument("{}: /frames/positions must be F x {} x 3", path, n);
    frames = info.dims[0];
    SHARDMESH_ASSIGN_OR_RETURN(offsets, f.Read<int64_t>("/frames/broken_offsets", nullptr, 1));
  }
  if (int64_t(offsets.size()) != frames + 1)
    return InvalidArgument("{}: /frames/broken_offsets has {} entries, expected frames + 1 = {}", path,
                           offsets.size(), frames + 1);
  int64_t ids = 0;
  if (f.Has("/frames/broken_ids")) {
    SHARDMESH_ASSIGN_OR_RETURN(h5::DatasetInfo info, f.Info("/frames/broken_ids"));
    if (info.dims.size() != 1) return InvalidArgument("{}: /frames/broken_ids must be 1-dimensional", path);
    ids = info.dims[0];
  }
  if (offsets[0] != 0) return InvalidArgument("{}: /frames/broken_offsets[0] is {}, expected 0", path, offsets[0]);
  for (size_t k = 1; k < offsets.size(); ++k)
    if (offsets[k] < offsets[k - 1] || offsets[k] > ids)
      return InvalidArgument("{}: /frames/broken_offsets[{}] = {} not in [{}, {}]", path, k, offsets[k],
                             offsets[k - 1], ids);
  std::vector<double> times;
  if (frames > 0 && f.Has("/frames/time")) {
    SHARDMESH_ASSIGN_OR_RETURN(times, f.Read<double>("/frames/time", nullptr, 1));
    if (int64_t(times.size()) != frames)
      return InvalidArgument("{}: /frames/time has {} entries, expected {}", path, times.size(), frames);
  }
  std::unique_ptr<CacheReader> r(new CacheReader(std::make_unique<Impl>(Impl{std::move(f)}), path));
  r->rest_ = std::move(rest);
  r->offsets_ = std::move(offsets);
  r->times_ = std::move(times);
  return r;
}

Status CacheReader::ReadFrame(int64_t f, std::vector<float>* positions, std::vector<int32_t>* broken,
                              double* time) const {
  if (f < 0 || f >= num_frames())
    return InvalidArgument("{}: frame {} out of range [0, {})", path_, f, num_frames());
  if (positions) {
    SHARDMESH_ASSIGN_OR_RETURN(*positions, impl_->file.ReadRows<float>("/frames/positions", f, 1));
  }
  if (broken) {
    const int64_t a = offsets_[size_t(f)], b = offsets_[size_t(f) + 1];
    broken->clear();
    if (b > a) {
      SHARDMESH_ASSIGN_OR_RETURN(*broken, impl_->file.ReadRows<int32_t>("/frames/broken_ids", a, b - a));
    }
  }
  if (time) *time = times_.empty() ? std::numeric_limits<double>::quiet_NaN() : times_[size_t(f)];
  return absl::OkStatus();
}

}  // namespace shardmesh
