#include "core/io/SurfaceWriter.h"

#include "core/io/GltfWriter.h"
#include "core/io/ObjWriter.h"
#include "core/io/PlyWriter.h"
#include "core/io/VtkWriter.h"

#include <cerrno>
#include <fcntl.h>
#include <unistd.h>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <system_error>

#include <unistd.h>

namespace shardmesh {

StatusOr<SurfaceFormat> ParseSurfaceFormat(const std::string& s) {
  const std::string n = (!s.empty() && s[0] == '.') ? s.substr(1) : s;
  if (n == "ply") return SurfaceFormat::Ply;
  if (n == "obj") return SurfaceFormat::Obj;
  if (n == "glb") return SurfaceFormat::Glb;
  if (n == "vtp") return SurfaceFormat::Vtp;
  return InvalidArgument("surface format '{}': expected ply, obj, glb or vtp", s);
}

const char* SurfaceFormatName(SurfaceFormat f) {
  switch (f) {
    case SurfaceFormat::Ply: return "ply";
    case SurfaceFormat::Obj: return "obj";
    case SurfaceFormat::Glb: return "glb";
    case SurfaceFormat::Vtp: return "vtp";
  }
  return "unknown";
}

Status ValidateSurface(const Surface& s) {
  const size_t V = s.owner.size(), T = s.interior.size();
  if (V >= size_t(std::numeric_limits<int32_t>::max()))
    return InvalidArgument("surface frame {}: {} vertices, at most {} can be written", s.frame, V,
                           std::numeric_limits<int32_t>::max() - 1);
  struct Arr { const char* name; size_t have, rows; const char* what; };
  const Arr arrays[] = {{"positions", s.positions.size(), V, "vertices"},
                        {"normals", s.normals.size(), V, "vertices"},
                        {"rest", s.rest.size(), V, "vertices"},
                        {"indices", s.indices.size(), T, "triangles"}};
  for (const Arr& a : arrays)
    if (a.have != 3 * a.rows)
      return InvalidArgument("surface frame {}: {} has {} values, expected {} ({} {} x 3)", s.frame,
                             a.name, a.have, 3 * a.rows, a.rows, a.what);
  if (!s.piece.empty() && s.piece.size() != V)
    return InvalidArgument("surface frame {}: piece has {} values, expected 0 or {} (one a vertex)", s.frame,
                           s.piece.size(), V);
  if (!s.velocity.empty() && s.velocity.size() != 3 * V)
    return InvalidArgument("surface frame {}: velocity has {} values, expected 0 or {} ({} vertices x 3)", s.frame,
                           s.velocity.size(), 3 * V, V);
  for (float f : s.velocity)
    if (!std::isfinite(f)) return InvalidArgument("surface frame {}: a velocity is not finite", s.frame);
  for (size_t v = 0; v < V; ++v) {
    if (s.owner[v] < 0)
      return InvalidArgument("surface frame {}: vertex {}: owner {} is negative", s.frame, v, s.owner[v]);
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(s.positions[3 * v + c]) || !std::isfinite(s.normals[3 * v + c]) ||
          !std::isfinite(s.rest[3 * v + c]))
        return InvalidArgument("surface frame {}: vertex {}: non-finite position, normal or rest", s.frame, v);
  }
  for (size_t t = 0; t < T; ++t) {
    if (s.interior[t] > 1)
      return InvalidArgument("surface frame {}: triangle {}: interior flag {} is not 0 or 1", s.frame, t,
                             int(s.interior[t]));
    for (int k = 0; k < 3; ++k)
      if (s.indices[3 * t + k] >= V)
        return InvalidArgument("surface frame {}: triangle {}: vertex {} out of range [0, {})", s.frame, t,
                               s.indices[3 * t + k], V);
  }
  return Status();
}

StatusOr<std::string> EncodeSurface(const Surface& s, SurfaceFormat format, SurfaceSelect select) {
  SHARDMESH_RETURN_IF_ERROR(ValidateSurface(s));
  switch (format) {
    case SurfaceFormat::Ply: return EncodePly(s, select);
    case SurfaceFormat::Obj: return EncodeObj(s, select);
    case SurfaceFormat::Glb: return EncodeGlb(s, select);
    case SurfaceFormat::Vtp: return EncodeVtp(s, select);
  }
  return InvalidArgument("surface format {}: unknown", int(format));
}

Status WriteFileAtomically(const std::string& path, const std::string& bytes, const AtomicWriteOptions& options) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, mode_t(options.mode));
  if (fd < 0) return Unavailable("cannot create '{}': {}", tmp, std::strerror(errno));
  size_t done = 0;
  int err = 0;
  while (done < bytes.size()) {
    const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      err = w < 0 ? errno : EIO;
      break;
    }
    done += size_t(w);
  }
  if (!err && options.sync && ::fsync(fd) != 0) err = errno;
  if (::close(fd) != 0 && !err) err = errno;
  if (err) {
    ::unlink(tmp.c_str());
    return Unavailable("cannot write {} bytes to '{}': {}", bytes.size(), tmp, std::strerror(err));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    return Unavailable("cannot rename '{}' to '{}': {}", tmp, path, std::strerror(e));
  }
  if (options.sync) {  // the rename itself, in the folder's entry
    const std::string dir = std::filesystem::path(path).parent_path().string();
    const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd < 0) return Unavailable("cannot open folder '{}' to flush '{}': {}", dir, path, std::strerror(errno));
    const bool ok = ::fsync(dfd) == 0;
    const int e = errno;
    ::close(dfd);
    if (!ok) return Unavailable("cannot flush folder '{}' after writing '{}': {}", dir, path, std::strerror(e));
  }
  return Status();
}

Status WriteSurface(const Surface& s, SurfaceFormat format, const std::string& path, SurfaceSelect select) {
  SHARDMESH_ASSIGN_OR_RETURN(std::string bytes, EncodeSurface(s, format, select));
  return WriteFileAtomically(path, bytes);
}

// --- FrameSequenceWriter -------------------------------------------------------------------

FrameSequenceWriter::FrameSequenceWriter(std::string folder, SurfaceFormat format, SurfaceSelect select,
                                         FrameSequenceOptions options)
    : folder_(std::move(folder)), format_(format), select_(select), options_(std::move(options)) {}

StatusOr<std::unique_ptr<FrameSequenceWriter>> FrameSequenceWriter::Create(const std::string& folder,
                                                                           SurfaceFormat format,
                                                                           SurfaceSelect select,
                                                                           FrameSequenceOptions options) {
  if (folder.empty()) return InvalidArgument("frame sequence: empty folder name");
  if (options.digits < 1 || options.digits > 19)
    return InvalidArgument("frame sequence '{}': digits {} not in [1, 19]", folder, options.digits);
  if (options.prefix.empty() || options.prefix.find('/') != std::string::npos)
    return InvalidArgument("frame sequence '{}': prefix '{}' must be a non-empty file name", folder,
                           options.prefix);
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(folder, ec);
  if (ec) return Unavailable("frame sequence: cannot create folder '{}': {}", folder, ec.message());
  if (!fs::is_directory(folder, ec))
    return Unavailable("frame sequence: '{}' is not a directory", folder);
  if (::access(folder.c_str(), W_OK | X_OK) != 0)
    return Unavailable("frame sequence: folder '{}' is not writable: {}", folder, std::strerror(errno));
  return std::unique_ptr<FrameSequenceWriter>(new FrameSequenceWriter(folder, format, select, std::move(options)));
}

std::string FrameSequenceWriter::FramePath(int64_t frame) const {
  return folder_ + "/" + fmt::format("{}_{:0{}d}.{}", options_.prefix, frame, options_.digits,
                                     SurfaceFormatName(format_));
}

std::string FrameSequenceWriter::SeriesPath() const { return folder_ + "/" + options_.prefix + ".pvd"; }

Status FrameSequenceWriter::Write(const Surface& s) {
  if (finished_) return FailedPrecondition("frame sequence '{}': Write(frame {}) after Finish", folder_, s.frame);
  if (s.frame < 0) return InvalidArgument("frame sequence '{}': frame {} is negative", folder_, s.frame);
  const std::string path = FramePath(s.frame);
  auto write = [&](const Surface& out) -> Status {
    if (format_ != SurfaceFormat::Obj || !options_.obj_pieces) return WriteSurface(out, format_, path, select_);
    SHARDMESH_RETURN_IF_ERROR(ValidateSurface(out));
    return WriteFileAtomically(path, EncodeObj(out, select_, /*by_piece=*/true));
  };
  if (options_.velocity) {
    Surface with = s;  // the surface and its velocity against the frame before
    SetVelocity(have_last_ ? &last_ : nullptr, &with);
    SHARDMESH_RETURN_IF_ERROR(write(with));
    last_.frame = s.frame;
    last_.positions = s.positions;
    have_last_ = true;
  } else {
    SHARDMESH_RETURN_IF_ERROR(write(s));
  }
  frames_[s.frame] = path.substr(folder_.size() + 1);
  if (format_ == SurfaceFormat::Vtp) return WriteSeries();
  return Status();
}

Status FrameSequenceWriter::Finish() {
  if (finished_) return Status();
  finished_ = true;
  if (format_ == SurfaceFormat::Vtp) return WriteSeries();
  return Status();
}

Status FrameSequenceWriter::WriteSeries() const { return WriteFileAtomically(SeriesPath(), EncodePvd(frames_)); }

}  // namespace shardmesh
