// shardmesh: RAII helpers over the HDF5 C API (see H5.h).
#include "core/io/H5.h"

#include <hdf5.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <mutex>
#include <type_traits>

namespace shardmesh::h5 {

static_assert(std::is_same_v<hid_t, int64_t>, "H5.h stores hid_t as int64_t");

namespace {

std::recursive_mutex& Lock() {
  static std::recursive_mutex m;
  return m;
}

// Switches off HDF5's automatic error printing once (errors come back as Status values).
void Init() {
  static bool done = [] {
    H5open();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)done;
}

struct Guard {
  std::lock_guard<std::recursive_mutex> lock{Lock()};
  Guard() { Init(); }
};

herr_t WalkCb(unsigned n, const H5E_error2_t* e, void* out) {
  auto* s = static_cast<std::string*>(out);
  if (s->empty() && e->desc) *s = e->desc;
  return 0;
}

// The innermost HDF5 error description (then clears the stack), or "" when there is none.
std::string LastError() {
  std::string s;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, WalkCb, &s);
  H5Eclear2(H5E_DEFAULT);
  return s;
}

std::string Why() {
  std::string e = LastError();
  return e.empty() ? std::string() : " (" + e + ")";
}

// One hid_t with its closing function.
class Id {
 public:
  Id() = default;
  Id(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Id(Id&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Id& operator=(Id&& o) noexcept {
    std::swap(id_, o.id_);
    std::swap(close_, o.close_);
    return *this;
  }
  Id(const Id&) = delete;
  Id& operator=(const Id&) = delete;
  ~Id() {
    if (id_ >= 0 && close_) close_(id_);
  }
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

template <class T>
hid_t NativeType() {
  if constexpr (std::is_same_v<T, double>) return H5T_NATIVE_DOUBLE;
  else if constexpr (std::is_same_v<T, float>) return H5T_NATIVE_FLOAT;
  else if constexpr (std::is_same_v<T, int32_t>) return H5T_NATIVE_INT32;
  else if constexpr (std::is_same_v<T, int64_t>) return H5T_NATIVE_INT64;
  else if constexpr (std::is_same_v<T, uint8_t>) return H5T_NATIVE_UINT8;
  else if constexpr (std::is_same_v<T, uint32_t>) return H5T_NATIVE_UINT32;
  else if constexpr (std::is_same_v<T, uint64_t>) return H5T_NATIVE_UINT64;
  else static_assert(sizeof(T) == 0, "unsupported HDF5 element type");
}

std::atomic<int64_t> g_memory_files{0};

std::string UniqueMemoryName() { return "shardmesh-memory-" + std::to_string(g_memory_files++) + ".h5"; }

Id CoreFapl() {
  Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (fapl.ok()) H5Pset_fapl_core(fapl.get(), 1 << 20, /*backing_store=*/0);
  return fapl;
}

std::string Join(const std::vector<int64_t>& d) {
  std::string s;
  for (size_t i = 0; i < d.size(); ++i) s += (i ? " x " : "") + std::to_string(d[i]);
  return s;
}

// Chunk shape: about 1 MiB, whole trailing rows.
std::vector<hsize_t> ChunkDims(const std::vector<int64_t>& dims, size_t elem, int64_t rows_req) {
  std::vector<hsize_t> c(dims.begin(), dims.end());
  int64_t row_elems = 1;
  for (size_t i = 1; i < dims.size(); ++i) row_elems *= std::max<int64_t>(dims[i], 1);
  int64_t rows = rows_req > 0 ? rows_req : std::max<int64_t>(1, (int64_t(1) << 20) / int64_t(row_elems * elem));
  c[0] = hsize_t(rows);
  return c;
}

Id MakeDcpl(const std::vector<hsize_t>& chunk, int deflate) {
  Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (!dcpl.ok()) return dcpl;
  H5Pset_chunk(dcpl.get(), int(chunk.size()), chunk.data());
  if (deflate > 0 && H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0) {
    H5Pset_shuffle(dcpl.get());
    H5Pset_deflate(dcpl.get(), unsigned(std::min(deflate, 9)));
  }
  return dcpl;
}

// A dataset's shape is read from the file, and a damaged or forged one over a few bytes can
// announce terabytes. What a dataset may hold is bounded by the file's size: deflate, the
// strongest filter these files use, stores at best about 1032 bytes in one, so a shape of more
// than kMaxExpansion bytes per byte of the file (plus kExpansionSlack, for a dataset whose
// chunks are not all written) cannot be the file's data and is refused before anything is
// allocated for it. (Found by tests/fuzz.)
constexpr int64_t kMaxExpansion = 1100;
constexpr int64_t kExpansionSlack = 1 << 20;

// The element count of `dims`, checked against the file's size as above; errors name the
// dataset.
StatusOr<int64_t> CheckedElements(hid_t file, const std::string& fname, const std::string& path,
                                  const std::vector<int64_t>& dims, size_t elem) {
  int64_t total = 1;
  for (int64_t d : dims)
    if (d < 0 || __builtin_mul_overflow(total, d, &total))
      return InvalidArgument("{}: dataset {}: shape {} out of range", fname, path, Join(dims));
  hsize_t file_bytes = 0;
  if (H5Fget_filesize(file, &file_bytes) < 0) return Internal("{}: cannot size the file{}", fname, Why());
  int64_t bytes = 0;
  if (__builtin_mul_overflow(total, int64_t(elem), &bytes) ||
      double(bytes) > double(kMaxExpansion) * double(file_bytes) + double(kExpansionSlack))
    return InvalidArgument("{}: dataset {}: shape {} is more data than a file of {} bytes holds", fname, path,
                           Join(dims), file_bytes);
  return total;
}

// The same bound on what reading a dataset makes HDF5 allocate on its own, from the stored
// element size (a numeric element is 1 to 16 bytes) and, for a chunked dataset, one chunk (a
// chunk is read whole). Found by tests/fuzz: a damaged chunk shape (27 x 13434883 doubles in
// a 12 kB file) had HDF5 allocate 2.9 GB, and "doubles" of 40 or 155 bytes led HDF5's own
// reading out of its buffers.
Status CheckStorage(hid_t file, hid_t ds, const std::string& fname, const std::string& path, int64_t element_size) {
  if (element_size < 1 || element_size > 16)
    return InvalidArgument("{}: dataset {}: elements of {} bytes are not numbers", fname, path, element_size);
  Id dcpl(H5Dget_create_plist(ds), H5Pclose);
  if (!dcpl.ok()) return InvalidArgument("{}: dataset {}: no creation properties{}", fname, path, Why());
  if (H5Pget_layout(dcpl.get()) != H5D_CHUNKED) return absl::OkStatus();
  const int rank = H5Pget_chunk(dcpl.get(), 0, nullptr);
  if (rank < 0 || rank > 32) return InvalidArgument("{}: dataset {}: cannot read its chunk shape{}", fname, path, Why());
  std::vector<hsize_t> chunk(size_t(rank) + 1);
  H5Pget_chunk(dcpl.get(), rank, chunk.data());
  std::vector<int64_t> dims(chunk.begin(), chunk.begin() + rank);
  return CheckedElements(file, fname, path + " (one chunk)", dims, size_t(element_size)).status();
}

Id LinkCreateProps() {
  Id lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  if (lcpl.ok()) H5Pset_create_intermediate_group(lcpl.get(), 1);
  return lcpl;
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Files

StatusOr<File> File::Create(const std::string& path) {
  Guard g;
  hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (id < 0) return Unavailable("{}: cannot create HDF5 file{}", path, Why());
  return File(id, path);
}

StatusOr<File> File::Open(const std::string& path, bool writable) {
  Guard g;
  htri_t is = H5Fis_hdf5(path.c_str());
  if (is < 0) {
    LastError();
    return NotFound("{}: cannot open (no such file or not readable)", path);
  }
  if (is == 0) return InvalidArgument("{}: not an HDF5 file", path);
  hid_t id = H5Fopen(path.c_str(), writable ? H5F_ACC_RDWR : H5F_ACC_RDONLY, H5P_DEFAULT);
  if (id < 0) return Unavailable("{}: cannot open HDF5 file{}", path, Why());
  return File(id, path);
}

StatusOr<File> File::CreateInMemory(const std::string& name) {
  Guard g;
  Id fapl = CoreFapl();
  hid_t id = H5Fcreate(UniqueMemoryName().c_str(), H5F_ACC_EXCL, H5P_DEFAULT, fapl.get());
  if (id < 0) return Internal("{}: cannot create in-memory HDF5 file{}", name, Why());
  return File(id, name);
}

StatusOr<File> File::OpenImage(const void* data, size_t size, const std::string& name) {
  Guard g;
  static const char kMagic[8] = {'\x89', 'H', 'D', 'F', '\r', '\n', '\x1a', '\n'};
  if (size < 8 || std::memcmp(data, kMagic, 8) != 0)
    return InvalidArgument("{}: not an HDF5 file image ({} bytes, no HDF5 signature)", name, size);
  Id fapl = CoreFapl();
  if (H5Pset_file_image(fapl.get(), const_cast<void*>(data), size) < 0)
    return Internal("{}: cannot set file image{}", name, Why());
  hid_t id = H5Fopen(UniqueMemoryName().c_str(), H5F_ACC_RDONLY, fapl.get());
  if (id < 0) return InvalidArgument("{}: cannot open HDF5 file image of {} bytes{}", name, size, Why());
  return File(id, name);
}

File::File(File&& o) noexcept : id_(o.id_), name_(std::move(o.name_)) { o.id_ = -1; }
File& File::operator=(File&& o) noexcept {
  std::swap(id_, o.id_);
  std::swap(name_, o.name_);
  return *this;
}
File::~File() {
  if (id_ >= 0) {
    Guard g;
    H5Fclose(id_);
  }
}

Status File::Flush() {
  Guard g;
  if (H5Fflush(id_, H5F_SCOPE_GLOBAL) < 0) return Internal("{}: flush failed{}", name_, Why());
  return absl::OkStatus();
}

StatusOr<std::string> File::Image() {
  Guard g;
  SHARDMESH_RETURN_IF_ERROR(Flush());
  ssize_t n = H5Fget_file_image(id_, nullptr, 0);
  if (n < 0) return Internal("{}: cannot size the file image{}", name_, Why());
  std::string buf(size_t(n), '\0');
  if (H5Fget_file_image(id_, buf.data(), size_t(n)) < 0)
    return Internal("{}: cannot copy the file image{}", name_, Why());
  return buf;
}

bool File::Has(const std::string& path) const {
  Guard g;
  if (path.empty() || path == "/") return true;
  // H5Lexists fails (rather than answering no) when an intermediate group is missing.
  size_t pos = 0;
  while (pos != std::string::npos) {
    size_t next = path.find('/', pos + 1);
    std::string prefix = path.substr(0, next);
    if (!prefix.empty() && prefix != "/") {
      htri_t e = H5Lexists(id_, prefix.c_str(), H5P_DEFAULT);
      if (e <= 0) {
        LastError();
        return false;
      }
    }
    pos = next;
  }
  return true;
}

Status File::CreateGroup(const std::string& path) {
  Guard g;
  if (Has(path)) return absl::OkStatus();
  Id lcpl = LinkCreateProps();
  Id grp(H5Gcreate2(id_, path.c_str(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  if (!grp.ok()) return Internal("{}: cannot create group {}{}", name_, path, Why());
  return absl::OkStatus();
}

StatusOr<DatasetInfo> File::Info(const std::string& path) const {
  Guard g;
  if (!Has(path)) return NotFound("{}: dataset {} missing", name_, path);
  Id ds(H5Dopen2(id_, path.c_str(), H5P_DEFAULT), H5Dclose);
  if (!ds.ok()) return InvalidArgument("{}: {} is not a dataset{}", name_, path, Why());
  Id space(H5Dget_space(ds.get()), H5Sclose);
  int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) return Internal("{}: dataset {}: cannot read its shape{}", name_, path, Why());
  std::vector<hsize_t> d(static_cast<size_t>(rank));
  H5Sget_simple_extent_dims(space.get(), d.data(), nullptr);
  DatasetInfo info;
  info.dims.assign(d.begin(), d.end());
  Id type(H5Dget_type(ds.get()), H5Tclose);
  switch (H5Tget_class(type.get())) {
    case H5T_INTEGER:
      info.cls = DatasetInfo::Class::Integer;
      info.is_signed = H5Tget_sign(type.get()) == H5T_SGN_2;
      break;
    case H5T_FLOAT: info.cls = DatasetInfo::Class::Float; break;
    case H5T_STRING: info.cls = DatasetInfo::Class::String; break;
    default: info.cls = DatasetInfo::Class::Other;
  }
  info.element_size = int64_t(H5Tget_size(type.get()));
  return info;
}

// ---------------------------------------------------------------------------------------
// Datasets

template <class T>
Status File::Write(const std::string& path, const T* data, const std::vector<int64_t>& dims,
                   const WriteOptions& opt) {
  Guard g;
  if (dims.empty()) return InvalidArgument("{}: dataset {}: rank 0 is not supported", name_, path);
  int64_t total = 1;
  for (int64_t d : dims) {
    if (d < 0) return InvalidArgument("{}: dataset {}: negative dimension in {}", name_, path, Join(dims));
    total *= d;
  }
  if (Has(path)) return FailedPrecondition("{}: dataset {} already exists", name_, path);
  std::vector<hsize_t> hd(dims.begin(), dims.end());
  Id space(H5Screate_simple(int(hd.size()), hd.data(), nullptr), H5Sclose);
  Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (total > 0) {
    std::vector<hsize_t> chunk = ChunkDims(dims, sizeof(T), opt.chunk_rows);
    chunk[0] = std::min<hsize_t>(chunk[0], hd[0]);
    dcpl = MakeDcpl(chunk, opt.deflate);
  }
  Id lcpl = LinkCreateProps();
  Id ds(H5Dcreate2(id_, path.c_str(), NativeType<T>(), space.get(), lcpl.get(), dcpl.get(), H5P_DEFAULT),
        H5Dclose);
  if (!ds.ok()) return Internal("{}: cannot create dataset {} ({}){}", name_, path, Join(dims), Why());
  if (total > 0 && H5Dwrite(ds.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    return Internal("{}: cannot write dataset {}{}", name_, path, Why());
  return absl::OkStatus();
}

template <class T>
StatusOr<int64_t> File::AppendRows(const std::string& path, const T* data, int64_t rows,
                                   const std::vector<int64_t>& row_dims, const WriteOptions& opt) {
  Guard g;
  if (rows < 0) return InvalidArgument("{}: dataset {}: negative row count {}", name_, path, rows);
  std::vector<int64_t> dims = {0};
  dims.insert(dims.end(), row_dims.begin(), row_dims.end());
  for (int64_t d : row_dims)
    if (d <= 0) return InvalidArgument("{}: dataset {}: row shape {} must be positive", name_, path, Join(row_dims));
  std::vector<hsize_t> hd(dims.begin(), dims.end());
  if (!Has(path)) {
    std::vector<hsize_t> maxd = hd;
    maxd[0] = H5S_UNLIMITED;
    Id space(H5Screate_simple(int(hd.size()), hd.data(), maxd.data()), H5Sclose);
    Id dcpl = MakeDcpl(ChunkDims(dims, sizeof(T), opt.chunk_rows), opt.deflate);
    Id lcpl = LinkCreateProps();
    Id ds(H5Dcreate2(id_, path.c_str(), NativeType<T>(), space.get(), lcpl.get(), dcpl.get(), H5P_DEFAULT),
          H5Dclose);
    if (!ds.ok()) return Internal("{}: cannot create dataset {}{}", name_, path, Why());
  }
  Id ds(H5Dopen2(id_, path.c_str(), H5P_DEFAULT), H5Dclose);
  if (!ds.ok()) return InvalidArgument("{}: {} is not a dataset{}", name_, path, Why());
  Id space(H5Dget_space(ds.get()), H5Sclose);
  int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank != int(hd.size()))
    return InvalidArgument("{}: dataset {}: has rank {}, appended rows have rank {}", name_, path, rank, hd.size() - 1);
  std::vector<hsize_t> cur(static_cast<size_t>(rank)), maxd(static_cast<size_t>(rank));
  H5Sget_simple_extent_dims(space.get(), cur.data(), maxd.data());
  for (int i = 1; i < rank; ++i)
    if (cur[size_t(i)] != hd[size_t(i)])
      return InvalidArgument("{}: dataset {}: rows of shape {} do not match the stored rows", name_, path,
                             Join(row_dims));
  if (maxd[0] != H5S_UNLIMITED)
    return FailedPrecondition("{}: dataset {} was not created for appending", name_, path);
  const int64_t first = int64_t(cur[0]);
  if (rows == 0) return first;
  std::vector<hsize_t> next = cur;
  next[0] += hsize_t(rows);
  if (H5Dset_extent(ds.get(), next.data()) < 0) return Internal("{}: cannot extend dataset {}{}", name_, path, Why());
  Id fspace(H5Dget_space(ds.get()), H5Sclose);
  std::vector<hsize_t> start(static_cast<size_t>(rank), 0), count = next;
  start[0] = cur[0];
  count[0] = hsize_t(rows);
  H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
  Id mspace(H5Screate_simple(rank, count.data(), nullptr), H5Sclose);
  if (H5Dwrite(ds.get(), NativeType<T>(), mspace.get(), fspace.get(), H5P_DEFAULT, data) < 0)
    return Internal("{}: cannot append to dataset {}{}", name_, path, Why());
  return first;
}

template <class T>
StatusOr<std::vector<T>> File::Read(const std::string& path, std::vector<int64_t>* dims, int expect_rank,
                                    const std::vector<int64_t>& expect_trailing) const {
  Guard g;
  SHARDMESH_ASSIGN_OR_RETURN(DatasetInfo info, Info(path));
  if (info.cls != DatasetInfo::Class::Integer && info.cls != DatasetInfo::Class::Float)
    return InvalidArgument("{}: dataset {}: not numeric", name_, path);
  if (expect_rank >= 0) {
    if (int(info.dims.size()) != expect_rank)
      return InvalidArgument("{}: dataset {}: expected {} dimensions, found {} ({})", name_, path, expect_rank,
                             info.dims.size(), Join(info.dims));
    for (size_t i = 0; i < expect_trailing.size() && i + 1 < info.dims.size(); ++i)
      if (expect_trailing[i] >= 0 && info.dims[i + 1] != expect_trailing[i])
        return InvalidArgument("{}: dataset {}: dimension {} is {}, expected {}", name_, path, i + 1,
                               info.dims[i + 1], expect_trailing[i]);
  }
  SHARDMESH_ASSIGN_OR_RETURN(const int64_t total, CheckedElements(id_, name_, path, info.dims, sizeof(T)));
  std::vector<T> out(static_cast<size_t>(total));
  if (total > 0) {
    Id ds(H5Dopen2(id_, path.c_str(), H5P_DEFAULT), H5Dclose);
    SHARDMESH_RETURN_IF_ERROR(CheckStorage(id_, ds.get(), name_, path, info.element_size));
    if (H5Dread(ds.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0)
      return InvalidArgument("{}: cannot read dataset {}{}", name_, path, Why());
  }
  if (dims) *dims = info.dims;
  return out;
}

template <class T>
StatusOr<std::vector<T>> File::ReadRows(const std::string& path, int64_t first, int64_t count,
                                        std::vector<int64_t>* dims) const {
  Guard g;
  SHARDMESH_ASSIGN_OR_RETURN(DatasetInfo info, Info(path));
  if (info.dims.empty()) return InvalidArgument("{}: dataset {}: scalar, has no rows", name_, path);
  if (first < 0 || count < 0 || info.dims[0] < 0 || first > info.dims[0] || count > info.dims[0] - first)
    return InvalidArgument("{}: dataset {}: rows [{}, {}) outside [0, {})", name_, path, first,
                           __int128(first) + count, info.dims[0]);
  std::vector<int64_t> d = info.dims;
  d[0] = count;
  SHARDMESH_ASSIGN_OR_RETURN(const int64_t total, CheckedElements(id_, name_, path, d, sizeof(T)));
  std::vector<T> out(static_cast<size_t>(total));
  if (total > 0) {
    Id ds(H5Dopen2(id_, path.c_str(), H5P_DEFAULT), H5Dclose);
    SHARDMESH_RETURN_IF_ERROR(CheckStorage(id_, ds.get(), name_, path, info.element_size));
    Id fspace(H5Dget_space(ds.get()), H5Sclose);
    std::vector<hsize_t> start(d.size(), 0), cnt(d.begin(), d.end());
    start[0] = hsize_t(first);
    H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start.data(), nullptr, cnt.data(), nullptr);
    Id mspace(H5Screate_simple(int(cnt.size()), cnt.data(), nullptr), H5Sclose);
    if (H5Dread(ds.get(), NativeType<T>(), mspace.get(), fspace.get(), H5P_DEFAULT, out.data()) < 0)
      return InvalidArgument("{}: cannot read rows of dataset {}{}", name_, path, Why());
  }
  if (dims) *dims = d;
  return out;
}

#define SHARDMESH_H5_INSTANTIATE(T)                                                                         \
  template Status File::Write<T>(const std::string&, const T*, const std::vector<int64_t>&,                  \
                                 const WriteOptions&);                                                      \
  template StatusOr<int64_t> File::AppendRows<T>(const std::string&, const T*, int64_t,                     \
                                                 const std::vector<int64_t>&, const WriteOptions&);          \
  template StatusOr<std::vector<T>> File::Read<T>(const std::string&, std::vector<int64_t>*, int,            \
                                                  const std::vector<int64_t>&) const;                       \
  template StatusOr<std::vector<T>> File::ReadRows<T>(const std::string&, int64_t, int64_t,                  \
                                                      std::vector<int64_t>*) const;
SHARDMESH_H5_INSTANTIATE(double)
SHARDMESH_H5_INSTANTIATE(float)
SHARDMESH_H5_INSTANTIATE(int32_t)
SHARDMESH_H5_INSTANTIATE(int64_t)
SHARDMESH_H5_INSTANTIATE(uint8_t)
SHARDMESH_H5_INSTANTIATE(uint32_t)
SHARDMESH_H5_INSTANTIATE(uint64_t)
#undef SHARDMESH_H5_INSTANTIATE

// ---------------------------------------------------------------------------------------
// Attributes

namespace {

Status WriteAttrRaw(hid_t file, const std::string& fname, const std::string& obj, const std::string& attr,
                    hid_t type, const void* value) {
  htri_t ex = H5Aexists_by_name(file, obj.c_str(), attr.c_str(), H5P_DEFAULT);
  if (ex < 0) return NotFound("{}: object {} missing (writing attribute {}){}", fname, obj, attr, Why());
  if (ex > 0 && H5Adelete_by_name(file, obj.c_str(), attr.c_str(), H5P_DEFAULT) < 0)
    return Internal("{}: cannot replace attribute {} of {}{}", fname, attr, obj, Why());
  Id space(H5Screate(H5S_SCALAR), H5Sclose);
  Id a(H5Acreate_by_name(file, obj.c_str(), attr.c_str(), type, space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
       H5Aclose);
  if (!a.ok()) return Internal("{}: cannot create attribute {} of {}{}", fname, attr, obj, Why());
  if (H5Awrite(a.get(), type, value) < 0) return Internal("{}: cannot write attribute {} of {}{}", fname, attr, obj, Why());
  return absl::OkStatus();
}

StatusOr<Id> OpenAttr(hid_t file, const std::string& fname, const std::string& obj, const std::string& attr) {
  htri_t ex = H5Aexists_by_name(file, obj.c_str(), attr.c_str(), H5P_DEFAULT);
  if (ex < 0) return NotFound("{}: object {} missing (reading attribute {}){}", fname, obj, attr, Why());
  if (ex == 0) return NotFound("{}: attribute {} of {} missing", fname, attr, obj);
  Id a(H5Aopen_by_name(file, obj.c_str(), attr.c_str(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!a.ok()) return Internal("{}: cannot open attribute {} of {}{}", fname, attr, obj, Why());
  return a;
}

template <class T>
StatusOr<T> ReadNumAttr(hid_t file, const std::string& fname, const std::string& obj, const std::string& attr) {
  SHARDMESH_ASSIGN_OR_RETURN(Id a, OpenAttr(file, fname, obj, attr));
  Id type(H5Aget_type(a.get()), H5Tclose);
  H5T_class_t c = H5Tget_class(type.get());
  if (c != H5T_INTEGER && c != H5T_FLOAT) return InvalidArgument("{}: attribute {} of {}: not a number", fname, attr, obj);
  Id space(H5Aget_space(a.get()), H5Sclose);
  if (H5Sget_simple_extent_npoints(space.get()) != 1)
    return InvalidArgument("{}: attribute {} of {}: not a scalar", fname, attr, obj);
  T v{};
  if (H5Aread(a.get(), NativeType<T>(), &v) < 0)
    return InvalidArgument("{}: cannot read attribute {} of {}{}", fname, attr, obj, Why());
  return v;
}

}  // namespace

Status File::WriteAttr(const std::string& obj, const std::string& attr, const std::string& value) {
  Guard g;
  Id type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), std::max<size_t>(1, value.size()));
  H5Tset_strpad(type.get(), H5T_STR_NULLPAD);
  std::string padded = value.empty() ? std::string(1, '\0') : value;
  return WriteAttrRaw(id_, name_, obj, attr, type.get(), padded.data());
}

Status File::WriteAttr(const std::string& obj, const std::string& attr, double value) {
  Guard g;
  return WriteAttrRaw(id_, name_, obj, attr, H5T_NATIVE_DOUBLE, &value);
}

Status File::WriteAttr(const std::string& obj, const std::string& attr, int64_t value) {
  Guard g;
  return WriteAttrRaw(id_, name_, obj, attr, H5T_NATIVE_INT64, &value);
}

bool File::HasAttr(const std::string& obj, const std::string& attr) const {
  Guard g;
  htri_t ex = H5Aexists_by_name(id_, obj.c_str(), attr.c_str(), H5P_DEFAULT);
  if (ex < 0) LastError();
  return ex > 0;
}

StatusOr<std::string> File::ReadStringAttr(const std::string& obj, const std::string& attr) const {
  Guard g;
  SHARDMESH_ASSIGN_OR_RETURN(Id a, OpenAttr(id_, name_, obj, attr));
  Id type(H5Aget_type(a.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING)
    return InvalidArgument("{}: attribute {} of {}: not a string", name_, attr, obj);
  if (H5Tis_variable_str(type.get()) > 0) {  // e.g. written by h5py
    Id mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem.get(), H5T_VARIABLE);
    H5Tset_cset(mem.get(), H5Tget_cset(type.get()));
    char* s = nullptr;
    if (H5Aread(a.get(), mem.get(), &s) < 0)
      return InvalidArgument("{}: cannot read attribute {} of {}{}", name_, attr, obj, Why());
    std::string out = s ? s : "";
    Id space(H5Aget_space(a.get()), H5Sclose);
    H5Dvlen_reclaim(mem.get(), space.get(), H5P_DEFAULT, &s);
    return out;
  }
  size_t n = H5Tget_size(type.get());
  hsize_t file_bytes = 0;
  if (H5Fget_filesize(id_, &file_bytes) < 0) return Internal("{}: cannot size the file{}", name_, Why());
  if (n > file_bytes)  // a fixed-length string is stored whole in the file
    return InvalidArgument("{}: attribute {} of {}: a string of {} bytes in a file of {}", name_, attr, obj, n, file_bytes);
  std::string buf(n, '\0');
  if (H5Aread(a.get(), type.get(), buf.data()) < 0)
    return InvalidArgument("{}: cannot read attribute {} of {}{}", name_, attr, obj, Why());
  buf.resize(std::strlen(buf.c_str()));
  return buf;
}

StatusOr<double> File::ReadDoubleAttr(const std::string& obj, const std::string& attr) const {
  Guard g;
  return ReadNumAttr<double>(id_, name_, obj, attr);
}

StatusOr<int64_t> File::ReadIntAttr(const std::string& obj, const std::string& attr) const {
  Guard g;
  return ReadNumAttr<int64_t>(id_, name_, obj, attr);
}

}  // namespace shardmesh::h5
