#include "core/io/FrameSource.h"

#include "core/io/LammpsDump.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <glob.h>

namespace shardmesh {
namespace {

namespace fs = std::filesystem;

class CacheSource final : public FrameSource {
 public:
  explicit CacheSource(std::unique_ptr<CacheReader> r) : r_(std::move(r)) {}
  const CacheRest& rest() const override { return r_->rest(); }
  int64_t num_frames() const override { return r_->num_frames(); }
  Status ReadFrame(int64_t f, std::vector<float>* x, std::vector<int32_t>* broken, double* time) const override {
    return r_->ReadFrame(f, x, broken, time);
  }
  bool lists_breaks() const override { return !(r_->rest().break_stretch > 0); }
  const char* kind() const override { return "cache"; }

 private:
  std::unique_ptr<CacheReader> r_;
};

class DumpSource final : public FrameSource {
 public:
  explicit DumpSource(std::unique_ptr<LammpsDump> d) : d_(std::move(d)) { rest_.X = d_->first_positions(); }
  const CacheRest& rest() const override { return rest_; }
  int64_t num_frames() const override { return d_->num_frames(); }
  Status ReadFrame(int64_t f, std::vector<float>* x, std::vector<int32_t>* broken, double* time) const override {
    if (broken) broken->clear();
    return d_->ReadFrame(f, x, time);
  }
  bool lists_breaks() const override { return false; }
  const char* kind() const override { return "LAMMPS dump"; }
  std::vector<std::string> warnings() const override { return d_->warnings(); }

 private:
  std::unique_ptr<LammpsDump> d_;
  CacheRest rest_;
};

/// particles_<frame>.bin files (N x 3 float32 each), in frame order.
class ParticleFilesSource final : public FrameSource {
 public:
  static StatusOr<std::unique_ptr<FrameSource>> Open(std::vector<std::string> files) {
    std::unique_ptr<ParticleFilesSource> s(new ParticleFilesSource());
    s->files_ = std::move(files);
    std::vector<float> x;
    SHARDMESH_RETURN_IF_ERROR(s->Read(0, &x));
    s->rest_.X.resize(x.size() / 3);
    for (size_t i = 0; i < s->rest_.X.size(); ++i) s->rest_.X[i] = Vec3d{x[3 * i], x[3 * i + 1], x[3 * i + 2]};
    for (size_t f = 1; f < s->files_.size(); ++f) {
      std::error_code ec;
      const auto size = fs::file_size(s->files_[f], ec);
      if (ec || size != x.size() * sizeof(float))
        return InvalidArgument("{}: {} bytes, the first particle file {} has {} ({} particles x 12)", s->files_[f],
                               ec ? 0 : size, s->files_[0], x.size() * sizeof(float), x.size() / 3);
    }
    return std::unique_ptr<FrameSource>(std::move(s));
  }
  const CacheRest& rest() const override { return rest_; }
  int64_t num_frames() const override { return int64_t(files_.size()); }
  Status ReadFrame(int64_t f, std::vector<float>* x, std::vector<int32_t>* broken, double* time) const override {
    if (f < 0 || f >= num_frames()) return InvalidArgument("particle files: frame {} out of range [0, {})", f, num_frames());
    if (broken) broken->clear();
    if (time) *time = std::numeric_limits<double>::quiet_NaN();
    std::vector<float> tmp;
    SHARDMESH_RETURN_IF_ERROR(Read(size_t(f), &tmp));
    if (tmp.size() != 3 * rest_.X.size())
      return InvalidArgument("{}: {} particles, the first file has {}", files_[size_t(f)], tmp.size() / 3, rest_.X.size());
    *x = std::move(tmp);
    return absl::OkStatus();
  }
  bool lists_breaks() const override { return false; }
  const char* kind() const override { return "particle files"; }

 private:
  Status Read(size_t f, std::vector<float>* x) const {
    std::ifstream in(files_[f], std::ios::binary);
    if (!in) return NotFound("{}: cannot open the particle file", files_[f]);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (bytes.empty() || bytes.size() % 12 != 0)
      return InvalidArgument("{}: {} bytes is not a positive multiple of 12 (N x 3 float32)", files_[f], bytes.size());
    x->resize(bytes.size() / 4);
    std::memcpy(x->data(), bytes.data(), bytes.size());
    for (size_t i = 0; i < x->size(); ++i)
      if (!std::isfinite((*x)[i]))
        return InvalidArgument("{}: particle {}: coordinate {} is not finite", files_[f], i / 3, "xyz"[i % 3]);
    return absl::OkStatus();
  }
  std::vector<std::string> files_;
  CacheRest rest_;
};

bool IsHdf5(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char sig[8] = {};
  return in.read(sig, 8) && std::memcmp(sig, "\x89HDF\r\n\x1a\n", 8) == 0;
}

/// Frame number of "particles_<digits>.bin", or -1.
int64_t ParticleFrameOf(const std::string& name) {
  const std::string pre = "particles_", post = ".bin";
  if (name.size() <= pre.size() + post.size() || name.compare(0, pre.size(), pre) != 0 ||
      name.compare(name.size() - post.size(), post.size(), post) != 0)
    return -1;
  const std::string digits = name.substr(pre.size(), name.size() - pre.size() - post.size());
  if (!std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; })) return -1;
  return std::stoll(digits);
}

StatusOr<std::unique_ptr<FrameSource>> OpenDump(const std::vector<std::string>& files) {
  SHARDMESH_ASSIGN_OR_RETURN(std::unique_ptr<LammpsDump> d, LammpsDump::Open(files));
  return std::unique_ptr<FrameSource>(new DumpSource(std::move(d)));
}

StatusOr<std::unique_ptr<FrameSource>> OpenFolder(const std::string& dir) {
  std::vector<std::pair<int64_t, std::string>> particles;
  std::vector<std::string> dumps;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (!e.is_regular_file()) continue;
    const std::string name = e.path().filename().string();
    const int64_t k = ParticleFrameOf(name);
    if (k >= 0) particles.push_back({k, e.path().string()});
    else if (LooksLikeLammpsDump(e.path().string())) dumps.push_back(e.path().string());
  }
  if (ec) return NotFound("{}: cannot list the folder: {}", dir, ec.message());
  if (!particles.empty()) {
    std::sort(particles.begin(), particles.end());
    std::vector<std::string> files;
    for (auto& p : particles) files.push_back(p.second);
    return ParticleFilesSource::Open(std::move(files));
  }
  if (!dumps.empty()) {
    std::sort(dumps.begin(), dumps.end());
    return OpenDump(dumps);
  }
  return InvalidArgument("{}: the folder holds no particles_<frame>.bin files and no LAMMPS dump files "
                         "(first line 'ITEM: TIMESTEP')",
                         dir);
}

}  // namespace

StatusOr<std::unique_ptr<FrameSource>> OpenFrameSource(const std::vector<std::string>& inputs) {
  if (inputs.empty()) return InvalidArgument("no input given");
  // Expand glob patterns that name no existing file.
  std::vector<std::string> paths;
  for (const std::string& p : inputs) {
    std::error_code ec;
    if (fs::exists(p, ec) || p.find_first_of("*?[") == std::string::npos) {
      paths.push_back(p);
      continue;
    }
    glob_t g;
    const int rc = glob(p.c_str(), 0, nullptr, &g);
    if (rc == 0)
      for (size_t k = 0; k < g.gl_pathc; ++k) paths.push_back(g.gl_pathv[k]);
    globfree(&g);
    if (rc != 0) return NotFound("{}: the pattern matches no file", p);
  }
  for (const std::string& p : paths) {
    std::error_code ec;
    if (!fs::exists(p, ec)) return NotFound("{}: no such file or folder", p);
  }
  if (paths.size() == 1) {
    const std::string& p = paths[0];
    std::error_code ec;
    if (fs::is_directory(p, ec)) return OpenFolder(p);
    if (IsHdf5(p)) {
      SHARDMESH_ASSIGN_OR_RETURN(std::unique_ptr<CacheReader> r, CacheReader::Open(p));
      return std::unique_ptr<FrameSource>(new CacheSource(std::move(r)));
    }
    if (LooksLikeLammpsDump(p)) return OpenDump(paths);
    return InvalidArgument("{}: neither a shardmesh cache (an HDF5 file, docs/cache-format.md) nor a LAMMPS text "
                           "dump (first line 'ITEM: TIMESTEP'), nor a folder of particles_<frame>.bin files",
                           p);
  }
  for (const std::string& p : paths)
    if (!LooksLikeLammpsDump(p))
      return InvalidArgument("{}: several inputs must all be LAMMPS text dumps (first line 'ITEM: TIMESTEP'); "
                             "this one is not",
                             p);
  return OpenDump(paths);
}

StatusOr<CacheRest> ResolveRest(const FrameSource& src, double break_stretch, double max_edge,
                                const std::string& what) {
  if (!std::isfinite(break_stretch) || !std::isfinite(max_edge) || max_edge < 0)
    return InvalidArgument("--break-stretch and --max-edge must be finite, --max-edge >= 0 (got {} and {})",
                           break_stretch, max_edge);
  const CacheRest& in = src.rest();
  if (!src.lists_breaks() && !(in.break_stretch > 0) && break_stretch < 0)
    return InvalidArgument("{} is a {} without bond breaks: pass --break-stretch S to infer them from stretch (S: "
                           "strain threshold, e.g. 0.05; 0 = no breaks)",
                           what, src.kind());
  CacheRest rest = in;
  rest.break_stretch = break_stretch >= 0 ? break_stretch : in.break_stretch;
  rest.max_edge = max_edge > 0 ? max_edge : in.max_edge;
  return rest;
}

}  // namespace shardmesh
