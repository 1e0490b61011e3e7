// shardmesh: writing output surfaces (core/extract/Surface.h) to files that renderers and
// viewers open: PLY, OBJ, glTF binary and VTK XML PolyData, one frame a file, and a frame
// sequence writer that names files by frame (docs/output-formats.md describes each layout).
//
//   SHARDMESH_RETURN_IF_ERROR(WriteSurface(surface, SurfaceFormat::Ply, "out.ply"));
//
//   SHARDMESH_ASSIGN_OR_RETURN(auto seq, FrameSequenceWriter::Create("out", SurfaceFormat::Vtp));
//   for (...) SHARDMESH_RETURN_IF_ERROR(seq->Write(extractor->surface()));  // out/frame_000042.vtp
//   SHARDMESH_RETURN_IF_ERROR(seq->Finish());                                // out/frame.pvd
//
// Conventions shared by every format:
//   - Vertex ids in the file are the Surface's vertex ids (0-based in PLY, glTF and VTP, 1-based
//     in OBJ as OBJ requires). Every vertex is written, also those that no selected triangle
//     uses, so that ids match what the extractor and the server report for the same frame.
//   - Triangles keep the Surface's order (boundary faces, then interior ones); `select` drops
//     the unwanted group. Winding is counter-clockwise seen from outside the piece.
//   - Positions are in the simulation's length unit; nothing is rescaled or re-centred.
//   - Each file is built in memory and then written to `path` through a temporary file
//     (`path` + ".tmp") renamed into place, so a reader never sees half a file.
#pragma once

#include "core/common/Status.h"
#include "core/extract/Surface.h"

#include <map>
#include <memory>
#include <string>

namespace shardmesh {

enum class SurfaceFormat : uint8_t { Ply = 0, Obj = 1, Glb = 2, Vtp = 3 };

/// "ply" | "obj" | "glb" | "vtp" (lower case, also accepted with a leading dot);
/// InvalidArgument naming the string otherwise.
StatusOr<SurfaceFormat> ParseSurfaceFormat(const std::string& s);
/// The name ParseSurfaceFormat accepts, which is also the file extension (without the dot).
const char* SurfaceFormatName(SurfaceFormat f);

/// Checks that a Surface's arrays agree: positions, normals and rest V x 3, owner V,
/// indices T x 3 with every id in [0, V), interior T with values 0 or 1, owner >= 0, and
/// V < 2^31 (PLY and VTP store ids as int32). InvalidArgument naming the first bad element.
Status ValidateSurface(const Surface& s);

/// Encodes one frame in `format` (the file's bytes). Validates first (ValidateSurface).
StatusOr<std::string> EncodeSurface(const Surface& s, SurfaceFormat format,
                                    SurfaceSelect select = SurfaceSelect::Both);

/// Encodes and writes one frame to `path` (which should carry the format's extension; it is
/// not added). Errors name the path: Unavailable when it cannot be created or written.
Status WriteSurface(const Surface& s, SurfaceFormat format, const std::string& path,
                    SurfaceSelect select = SurfaceSelect::Both);

/// How WriteFileAtomically writes.
struct AtomicWriteOptions {
  unsigned mode = 0644;  ///< permission bits of the new file (before the process umask)
  /// Durable: the file's data is flushed to the device (fsync) before the rename, and the
  /// folder after it, so that a crash at any point leaves the old file or the new one whole.
  bool sync = false;
};
/// Writes `bytes` to `path` through `path`.tmp and a rename, so readers see the old file or
/// the new one, never a part. Unavailable naming the path.
Status WriteFileAtomically(const std::string& path, const std::string& bytes, const AtomicWriteOptions& options = {});

struct FrameSequenceOptions {
  std::string prefix = "frame";  ///< files are <prefix>_<frame, zero-padded>.<ext>
  int digits = 6;                ///< zero padding of the frame number, 1..19
  /// Writes each vertex's velocity (SetVelocity against the frame written before; 0 on the
  /// first) where the format has a place for it: PLY vx vy vz, glTF _VELOCITY, VTP velocity.
  bool velocity = false;
  /// OBJ only: a group per piece (`g piece_<id>`, boundary and interior as materials).
  bool obj_pieces = false;
};

/// One file per frame in a folder: <folder>/<prefix>_000042.<ext> for frame 42. For Vtp it
/// also keeps <folder>/<prefix>.pvd, a ParaView collection listing every frame written so
/// far (timestep = frame), rewritten after each Write so the sequence opens at any time.
/// Writing a frame number again replaces that frame's file (and its .pvd entry).
/// Not thread-safe: one writer per sequence.
class FrameSequenceWriter {
 public:
  /// Creates `folder` (and its parents) when missing. Unavailable naming the folder when it
  /// cannot be created or is not a writable directory; InvalidArgument for bad options.
  static StatusOr<std::unique_ptr<FrameSequenceWriter>> Create(
      const std::string& folder, SurfaceFormat format, SurfaceSelect select = SurfaceSelect::Both,
      FrameSequenceOptions options = {});

  /// Writes s into the file named by s.frame. InvalidArgument for a negative frame or a
  /// malformed Surface; Unavailable naming the file when writing fails; FailedPrecondition
  /// after Finish.
  Status Write(const Surface& s);

  /// Writes the .pvd a last time (Vtp) and closes the sequence; later Writes fail. Calling
  /// it twice is fine.
  Status Finish();

  /// The path the frame is (or would be) written to.
  std::string FramePath(int64_t frame) const;
  /// <folder>/<prefix>.pvd (only written for Vtp).
  std::string SeriesPath() const;
  /// Frames written so far, ascending, with their file names relative to the folder.
  const std::map<int64_t, std::string>& frames() const { return frames_; }

 private:
  FrameSequenceWriter(std::string folder, SurfaceFormat format, SurfaceSelect select,
                      FrameSequenceOptions options);
  Status WriteSeries() const;

  std::string folder_;
  SurfaceFormat format_;
  SurfaceSelect select_;
  FrameSequenceOptions options_;
  std::map<int64_t, std::string> frames_;
  bool finished_ = false;
  Surface last_;  ///< frame and positions of the frame written before (velocity)
  bool have_last_ = false;
};

}  // namespace shardmesh

namespace shardmesh::io_internal {

// The binary formats (PLY, VTP appended data) are little-endian; so is every host shardmesh
// builds for. Raw copies below rely on it.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "shardmesh writers assume a little-endian host");

/// Appends the bytes of a trivially copyable value.
template <class T>
inline void AppendRaw(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
/// Appends the bytes of n values.
template <class T>
inline void AppendRaw(std::string& out, const T* v, size_t n) {
  if (n) out.append(reinterpret_cast<const char*>(v), n * sizeof(T));
}

}  // namespace shardmesh::io_internal
