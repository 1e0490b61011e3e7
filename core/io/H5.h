// shardmesh: a small RAII layer over the HDF5 C API (used by the rest-mesh file and the caches).
//
// What it covers, and nothing more:
//   - files on disk (create/truncate, open read-only or read-write) and in memory (the "core"
//     driver without a backing store; a file's bytes can be taken out as an image, and an
//     image received over the wire can be opened without touching the disk);
//   - typed n-dimensional datasets, chunked and deflate-compressed, written whole or appended
//     row by row along the first dimension, read whole or as a range of rows;
//   - scalar attributes (string, double, int64) on the root or on any dataset/group;
//   - groups (parents are created as needed).
//
// Errors are Status values whose message names the file and the dataset or attribute, plus
// the innermost HDF5 error description, e.g.
//   "cache.h5: dataset /frames/x: expected 2 dimensions, found 3".
// HDF5's own printing of error stacks to stderr is switched off inside these calls.
//
// Threads: the Debian serial HDF5 is not thread-safe; every function here takes one process-
// wide lock, so callers on different threads are serialised (not parallel).
//
// Element types: double, float, int32_t, int64_t, uint8_t, uint32_t, uint64_t (stored as the
// native little-endian HDF5 types). Reading converts from the stored type where HDF5 can
// (e.g. an int64 file dataset read as int32 fails on overflow only as HDF5 does: clamps);
// use Info() to check the stored class first where that matters.
#pragma once

#include "core/common/Status.h"

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace shardmesh::h5 {

/// Dataset creation settings. chunk_rows = 0 picks about 1 MiB per chunk.
struct WriteOptions {
  int deflate = 4;          ///< 0 = no compression, 1..9 = zlib level (shuffle is also applied)
  int64_t chunk_rows = 0;   ///< rows (first-dimension extent) per chunk; 0 = automatic
};

/// Shape and stored element class of a dataset.
struct DatasetInfo {
  std::vector<int64_t> dims;
  enum class Class { Integer, Float, String, Other } cls = Class::Other;
  int64_t element_size = 0;  ///< bytes per element as stored
  bool is_signed = true;     ///< for integers
};

/// An open HDF5 file (move-only; closed by the destructor).
class File {
 public:
  /// Creates (truncates) a file on disk.
  static StatusOr<File> Create(const std::string& path);
  /// Opens an existing file on disk.
  static StatusOr<File> Open(const std::string& path, bool writable = false);
  /// Creates an empty file that lives in memory only; take its bytes with Image().
  /// `name` is used in error messages only.
  static StatusOr<File> CreateInMemory(const std::string& name = "<memory>");
  /// Opens a file image (the bytes of an HDF5 file, e.g. received over gRPC), read-only.
  /// The bytes are copied; `data` may be freed after the call.
  static StatusOr<File> OpenImage(const void* data, size_t size, const std::string& name = "<memory>");

  File(File&&) noexcept;
  File& operator=(File&&) noexcept;
  File(const File&) = delete;
  File& operator=(const File&) = delete;
  ~File();

  /// The bytes of the whole file (flushes first). Works for disk and memory files.
  StatusOr<std::string> Image();
  /// Flushes buffers to the file.
  Status Flush();
  /// The name used in messages (the path, or the in-memory name).
  const std::string& name() const { return name_; }
  /// The raw hid_t, for HDF5 calls this layer does not cover (include hdf5.h yourself).
  int64_t id() const { return id_; }

  /// True when `path` (e.g. "/tets" or "/frames/x") names a link in the file.
  bool Has(const std::string& path) const;
  /// Creates a group and any missing parents; OK when it already exists.
  Status CreateGroup(const std::string& path);
  /// Shape and stored class of a dataset.
  StatusOr<DatasetInfo> Info(const std::string& path) const;

  /// Writes a new dataset of shape `dims` (row-major, prod(dims) elements at `data`).
  /// Parent groups are created. Fails when the dataset exists.
  template <class T>
  Status Write(const std::string& path, const T* data, const std::vector<int64_t>& dims,
               const WriteOptions& opt = {});
  template <class T>
  Status Write(const std::string& path, const std::vector<T>& data, const std::vector<int64_t>& dims,
               const WriteOptions& opt = {}) {
    return Write<T>(path, data.data(), dims, opt);
  }

  /// Appends `rows` rows of shape `row_dims` (the trailing dimensions) along the first
  /// dimension. The first call creates the dataset (unlimited first dimension, chunked);
  /// later calls must give the same row_dims. Returns the index of the first appended row.
  template <class T>
  StatusOr<int64_t> AppendRows(const std::string& path, const T* data, int64_t rows,
                               const std::vector<int64_t>& row_dims, const WriteOptions& opt = {});

  /// Reads a whole dataset, converting to T. When `expect_rank` >= 0 the rank must match, and
  /// each entry of `expect_trailing` (dims 1..rank-1, -1 = any) must match. A shape of more
  /// than 1100 bytes per byte of the file (deflate stores at best about 1032), plus 1 MiB, is
  /// refused before anything is allocated: no file holds that much (a damaged or forged shape).
  /// So is a chunk past the same bound, or a stored element of more than 16 bytes, which HDF5
  /// would allocate for or read on its own.
  template <class T>
  StatusOr<std::vector<T>> Read(const std::string& path, std::vector<int64_t>* dims = nullptr,
                                int expect_rank = -1, const std::vector<int64_t>& expect_trailing = {}) const;
  /// Reads rows [first, first + count) along the first dimension (the same bound on its size).
  template <class T>
  StatusOr<std::vector<T>> ReadRows(const std::string& path, int64_t first, int64_t count,
                                    std::vector<int64_t>* dims = nullptr) const;

  /// Attributes on the object at `obj` ("/" for the file). Writing replaces an existing one.
  Status WriteAttr(const std::string& obj, const std::string& attr, const std::string& value);
  Status WriteAttr(const std::string& obj, const std::string& attr, const char* value) {
    return WriteAttr(obj, attr, std::string(value));
  }
  Status WriteAttr(const std::string& obj, const std::string& attr, double value);
  Status WriteAttr(const std::string& obj, const std::string& attr, int64_t value);
  bool HasAttr(const std::string& obj, const std::string& attr) const;
  StatusOr<std::string> ReadStringAttr(const std::string& obj, const std::string& attr) const;
  StatusOr<double> ReadDoubleAttr(const std::string& obj, const std::string& attr) const;
  StatusOr<int64_t> ReadIntAttr(const std::string& obj, const std::string& attr) const;

 private:
  File(int64_t id, std::string name) : id_(id), name_(std::move(name)) {}
  int64_t id_ = -1;
  std::string name_;
};

}  // namespace shardmesh::h5
