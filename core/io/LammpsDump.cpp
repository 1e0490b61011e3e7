#include "core/io/LammpsDump.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <string_view>
#include <sys/stat.h>

namespace shardmesh {
namespace {

/// Lines of a text file with their 1-based numbers and byte offsets ('\n' or "\r\n" ends).
class LineReader {
 public:
  explicit LineReader(const std::string& path) : f_(std::fopen(path.c_str(), "rb")) {}
  ~LineReader() {
    if (f_) std::fclose(f_);
    std::free(buf_);
  }
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;
  bool ok() const { return f_ != nullptr; }
  bool Seek(int64_t offset, int64_t line) {
    if (fseeko(f_, off_t(offset), SEEK_SET) != 0) return false;
    next_offset_ = offset;
    line_ = line - 1;
    return true;
  }
  /// The next line without its end; false at the end of the file.
  bool Next(std::string_view* out) {
    const ssize_t n = ::getline(&buf_, &cap_, f_);
    if (n < 0) return false;
    offset_ = next_offset_;
    next_offset_ += n;
    ++line_;
    size_t len = size_t(n);
    ended_line_ = buf_[len - 1] == '\n';
    while (len > 0 && (buf_[len - 1] == '\n' || buf_[len - 1] == '\r')) --len;
    *out = std::string_view(buf_, len);
    return true;
  }
  int64_t line() const { return line_; }      ///< number of the line last returned
  int64_t offset() const { return offset_; }  ///< its byte offset
  int64_t next_offset() const { return next_offset_; }
  bool ended_line() const { return ended_line_; }  ///< the line last returned ended with a newline

 private:
  bool ended_line_ = true;
  FILE* f_;
  char* buf_ = nullptr;
  size_t cap_ = 0;
  int64_t offset_ = 0, next_offset_ = 0, line_ = 0;
};

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

/// Splits on blanks into `out` (views into `s`).
void Split(std::string_view s, std::vector<std::string_view>* out) {
  out->clear();
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t')) ++i;
    const size_t b = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t') ++i;
    if (i > b) out->push_back(s.substr(b, i - b));
  }
}

bool ParseInt(std::string_view t, int64_t* v) {
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);
  auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
  return r.ec == std::errc() && r.ptr == t.data() + t.size();
}

/// A double; "nan", "inf" parse (and are refused by the caller as not finite).
bool ParseDouble(std::string_view t, double* v) {
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);
  auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
  return r.ec == std::errc() && r.ptr == t.data() + t.size();
}

bool StartsWith(std::string_view s, std::string_view p) { return s.substr(0, p.size()) == p; }

}  // namespace

bool LooksLikeLammpsDump(const std::string& path) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return false;
  LineReader r(path);
  std::string_view l;
  return r.ok() && r.Next(&l) && StartsWith(Trim(l), "ITEM:");
}

LammpsDump::~LammpsDump() = default;

// One pass over a file: the items of every snapshot, the ATOMS rows counted and skipped.
Status LammpsDump::ScanFile(size_t fi, std::vector<Snapshot>* out) const {
  const std::string& path = files_[fi];
  LineReader r(path);
  if (!r.ok()) return NotFound("{}: cannot open the LAMMPS dump", path);
  std::string_view l;
  std::vector<std::string_view> tok;
  auto where = [&] { return fmt::format("{}:{}", path, r.line()); };
  // The file ends inside a snapshot (a run still writing, or one that stopped): OUT_OF_RANGE,
  // with the whole snapshots before it in *out (Open decides).
  auto ends_inside = [&](const std::string& what) { return absl::OutOfRangeError(what); };
  // One value line after an item.
  auto value_line = [&](std::string_view item) -> StatusOr<std::string_view> {
    if (!r.Next(&l)) return absl::OutOfRangeError(fmt::format("{}: the file ends after ITEM: {} (a value line is missing)", where(), item));
    return Trim(l);
  };
  bool have_line = r.Next(&l);
  while (have_line) {
    std::string_view t = Trim(l);
    if (t.empty()) {  // blank lines are allowed only at the end of the file
      const int64_t blank = r.line();
      while ((have_line = r.Next(&l)) && Trim(l).empty()) {
      }
      if (have_line) return InvalidArgument("{}:{}: blank line inside the dump", path, blank);
      break;
    }
    // LAMMPS writes UNITS (once) and TIME (dump_modify time yes) before TIMESTEP.
    Snapshot s;
    s.file = fi;
    bool have_step = false, have_count = false, have_box = false;
    for (bool first = true;; first = false) {
      if (!first && !r.Next(&l))
        return ends_inside(fmt::format("{}: the file ends inside the snapshot of timestep {} (no ITEM: ATOMS)", where(),
                                       s.timestep));
      t = Trim(l);
      if (!StartsWith(t, "ITEM:")) return InvalidArgument("{}: expected an ITEM line, found '{}'", where(), t);
      std::string_view item = Trim(t.substr(5));
      if (!have_step && item != "TIMESTEP" && item != "TIME" && item != "UNITS")
        return InvalidArgument("{}: expected 'ITEM: TIMESTEP' to start a snapshot, found '{}'", where(), t);
      if (item == "TIMESTEP") {
        if (have_step) return InvalidArgument("{}: a second ITEM: TIMESTEP before ITEM: ATOMS", where());
        SHARDMESH_ASSIGN_OR_RETURN(std::string_view ts, value_line("TIMESTEP"));
        if (!ParseInt(ts, &s.timestep)) return InvalidArgument("{}: non-numeric timestep '{}'", where(), ts);
        s.step_line = r.line();
        have_step = true;
        continue;
      }
      if (item == "TIME") {
        SHARDMESH_ASSIGN_OR_RETURN(std::string_view v, value_line("TIME"));
        if (!ParseDouble(v, &s.time)) return InvalidArgument("{}: non-numeric time '{}'", where(), v);
      } else if (item == "UNITS") {
        SHARDMESH_RETURN_IF_ERROR(value_line("UNITS").status());
      } else if (item == "NUMBER OF ATOMS") {
        SHARDMESH_ASSIGN_OR_RETURN(std::string_view v, value_line("NUMBER OF ATOMS"));
        if (!ParseInt(v, &s.num_atoms)) return InvalidArgument("{}: non-numeric atom count '{}'", where(), v);
        if (s.num_atoms <= 0 || s.num_atoms > std::numeric_limits<int32_t>::max())
          return InvalidArgument("{}: atom count {} out of range [1, 2^31)", where(), s.num_atoms);
        have_count = true;
      } else if (StartsWith(item, "BOX BOUNDS")) {
        for (int k = 0; k < 3; ++k) {
          SHARDMESH_ASSIGN_OR_RETURN(std::string_view v, value_line("BOX BOUNDS"));
          Split(v, &tok);
          double d;
          if ((tok.size() != 2 && tok.size() != 3) ||
              !std::all_of(tok.begin(), tok.end(), [&](std::string_view x) { return ParseDouble(x, &d); }))
            return InvalidArgument("{}: a BOX BOUNDS line needs 2 or 3 numbers, found '{}'", where(), v);
        }
        have_box = true;
      } else if (StartsWith(item, "ATOMS")) {
        if (!have_count) return InvalidArgument("{}: ITEM: ATOMS before ITEM: NUMBER OF ATOMS", where());
        Split(item.substr(5), &tok);
        s.num_cols = int(tok.size());
        int x[3] = {-1, -1, -1}, xu[3] = {-1, -1, -1}, xs = -1;
        for (int c = 0; c < s.num_cols; ++c) {
          for (int d = 0; d < c; ++d)
            if (tok[size_t(d)] == tok[size_t(c)])
              return InvalidArgument("{}: ITEM: ATOMS names column '{}' twice", where(), tok[size_t(c)]);
          const std::string_view n = tok[size_t(c)];
          if (n == "id") s.id_col = c;
          for (int k = 0; k < 3; ++k) {
            if (n == std::string_view(&"xyz"[k], 1)) x[k] = c;
            if (n.size() == 2 && n[0] == "xyz"[k] && n[1] == 'u') xu[k] = c;
            if (n.size() == 2 && n[0] == "xyz"[k] && n[1] == 's') xs = c;
          }
        }
        const std::string cols = fmt::format("{}", fmt::join(tok, " "));
        if (s.id_col < 0) return InvalidArgument("{}: ITEM: ATOMS has no 'id' column (columns: {})", where(), cols);
        const bool unwrapped = xu[0] >= 0 && xu[1] >= 0 && xu[2] >= 0;
        for (int k = 0; k < 3; ++k) s.xyz_col[k] = unwrapped ? xu[k] : x[k];
        for (int k = 0; k < 3; ++k)
          if (s.xyz_col[k] < 0)
            return InvalidArgument("{}: ITEM: ATOMS has no '{}' column (needs id and x y z or xu yu zu{}; columns: {})",
                                   where(), "xyz"[k], xs >= 0 ? ", scaled xs ys zs are not supported" : "", cols);
        break;
      } else {
        return InvalidArgument("{}: unknown item 'ITEM: {}'", where(), item);
      }
    }
    if (!have_box) return InvalidArgument("{}: snapshot of timestep {} has no ITEM: BOX BOUNDS", where(), s.timestep);
    s.offset = r.next_offset();
    s.line = r.line() + 1;
    for (int64_t k = 0; k < s.num_atoms; ++k) {
      const bool got = r.Next(&l);
      if (!got || StartsWith(Trim(l), "ITEM:")) {
        const std::string what = fmt::format("{}:{}: wrong atom count: NUMBER OF ATOMS says {} but the snapshot of timestep {} has {} rows",
                                             path, s.line - 1, s.num_atoms, s.timestep, k);
        if (got) return InvalidArgument("{}", what);  // a short snapshot inside the file
        return ends_inside(what);
      }
    }
    if (s.num_atoms > 0 && !r.ended_line()) {  // the file's last line: whole, or cut off mid-row?
      Split(Trim(l), &tok);
      if (int(tok.size()) != s.num_cols)
        return ends_inside(fmt::format("{}: the file ends inside the row on line {}", path, r.line()));
    }
    have_line = r.Next(&l);
    if (have_line && !Trim(l).empty() && !StartsWith(Trim(l), "ITEM:"))
      return InvalidArgument("{}: wrong atom count: more rows than NUMBER OF ATOMS ({}) in the snapshot of timestep {}",
                             where(), s.num_atoms, s.timestep);
    out->push_back(s);
  }
  if (out->empty()) return InvalidArgument("{}: no snapshot (an empty LAMMPS dump)", path);
  return absl::OkStatus();
}

Status LammpsDump::ParseRows(const Snapshot& s, std::vector<double>* xyz, std::vector<int64_t>* row_ids,
                             bool collect_ids) const {
  const std::string& path = files_[s.file];
  LineReader r(path);
  if (!r.ok() || !r.Seek(s.offset, s.line)) return NotFound("{}: cannot read the LAMMPS dump", path);
  const int64_t n = s.num_atoms;
  xyz->assign(size_t(3 * n), 0.0);
  std::vector<int64_t> seen_line;  // later snapshots: line of each particle's row (0 = none yet)
  if (collect_ids) row_ids->assign(size_t(n), 0);
  else seen_line.assign(size_t(n), 0);
  std::string_view l;
  std::vector<std::string_view> tok;
  for (int64_t k = 0; k < n; ++k) {
    if (!r.Next(&l)) return InvalidArgument("{}:{}: the file changed since it was opened (row missing)", path, s.line + k);
    Split(l, &tok);
    if (int(tok.size()) != s.num_cols)
      return InvalidArgument("{}:{}: {} values, ITEM: ATOMS names {} columns", path, r.line(), tok.size(), s.num_cols);
    int64_t id;
    if (!ParseInt(tok[size_t(s.id_col)], &id))
      return InvalidArgument("{}:{}: non-numeric value '{}' in column id", path, r.line(), tok[size_t(s.id_col)]);
    int64_t row = k;
    if (!collect_ids) {
      row = IndexOf(id);
      if (row < 0)
        return InvalidArgument("{}:{}: atom id {} is not in the first snapshot (the id set changed)", path, r.line(), id);
      if (seen_line[size_t(row)])
        return InvalidArgument("{}:{}: duplicate atom id {} (also on line {})", path, r.line(), id,
                               seen_line[size_t(row)]);
      seen_line[size_t(row)] = r.line();
    } else {
      (*row_ids)[size_t(k)] = id;
    }
    for (int c = 0; c < 3; ++c) {
      const std::string_view t = tok[size_t(s.xyz_col[c])];
      double v;
      if (!ParseDouble(t, &v))
        return InvalidArgument("{}:{}: non-numeric value '{}' in column {} (atom id {})", path, r.line(), t,
                               "xyz"[c], id);
      if (!std::isfinite(v))
        return InvalidArgument("{}:{}: {} value '{}' in column {} (atom id {})", path, r.line(),
                               std::isnan(v) ? "NaN" : "infinite", t, "xyz"[c], id);
      (*xyz)[size_t(3 * row + c)] = v;
    }
  }
  return absl::OkStatus();
}

int64_t LammpsDump::IndexOf(int64_t id) const {
  if (dense_) {
    if (id < dense_base_) return -1;
    const uint64_t i = uint64_t(id) - uint64_t(dense_base_);  // id - base may not fit in int64
    return i < uint64_t(ids_.size()) ? int64_t(i) : -1;
  }
  auto it = index_.find(id);
  return it == index_.end() ? -1 : it->second;
}

StatusOr<std::unique_ptr<LammpsDump>> LammpsDump::Open(const std::vector<std::string>& files) {
  if (files.empty()) return InvalidArgument("LAMMPS dump: no file given");
  std::unique_ptr<LammpsDump> d(new LammpsDump());
  d->files_ = files;
  std::vector<std::vector<Snapshot>> per_file(files.size());
  for (size_t f = 0; f < files.size(); ++f) {
    Status st = d->ScanFile(f, &per_file[f]);
    if (absl::IsOutOfRange(st)) {
      // A file that ends inside a snapshot (a run still writing, or one that stopped): its whole
      // snapshots are replayed and the rest is said; with none whole, an error.
      if (per_file[f].empty()) return InvalidArgument("{}", std::string(st.message()));
      d->warnings_.push_back(fmt::format("{}; its {} whole snapshot(s) before it are used, the incomplete one is not",
                                         std::string(st.message()), per_file[f].size()));
      st = absl::OkStatus();
    }
    SHARDMESH_RETURN_IF_ERROR(st);
  }
  // Files in the order of their first timestep, then every timestep strictly after the last.
  std::vector<size_t> order(files.size());
  std::iota(order.begin(), order.end(), size_t(0));
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return per_file[a][0].timestep < per_file[b][0].timestep; });
  for (size_t f : order)
    for (const Snapshot& s : per_file[f]) {
      if (!d->frames_.empty()) {
        const Snapshot& p = d->frames_.back();
        if (s.timestep <= p.timestep)
          return InvalidArgument("{}:{}: timestep {} does not follow timestep {} ({}:{}); timesteps must increase",
                                 files[s.file], s.step_line, s.timestep, p.timestep, files[p.file], p.step_line);
        if (s.num_atoms != d->frames_[0].num_atoms)
          return InvalidArgument("{}:{}: wrong atom count: the snapshot of timestep {} has {} atoms, the first one ({}) {}",
                                 files[s.file], s.line - 1, s.timestep, s.num_atoms, files[d->frames_[0].file],
                                 d->frames_[0].num_atoms);
      }
      d->frames_.push_back(s);
    }
  // The first snapshot: ids (ascending = particle order) and rest positions.
  const Snapshot& s0 = d->frames_[0];
  std::vector<double> xyz;
  std::vector<int64_t> row_ids;
  SHARDMESH_RETURN_IF_ERROR(d->ParseRows(s0, &xyz, &row_ids, true));
  const int64_t n = s0.num_atoms;
  std::vector<int64_t> perm(static_cast<size_t>(n));
  std::iota(perm.begin(), perm.end(), int64_t(0));
  std::sort(perm.begin(), perm.end(), [&](int64_t a, int64_t b) {
    return row_ids[size_t(a)] != row_ids[size_t(b)] ? row_ids[size_t(a)] < row_ids[size_t(b)] : a < b;
  });
  d->ids_.resize(size_t(n));
  d->first_.resize(size_t(n));
  for (int64_t i = 0; i < n; ++i) {
    const int64_t k = perm[size_t(i)];
    if (i > 0 && row_ids[size_t(k)] == d->ids_[size_t(i - 1)])
      return InvalidArgument("{}:{}: duplicate atom id {} (also on line {})", files[s0.file],
                             s0.line + std::max(k, perm[size_t(i - 1)]), row_ids[size_t(k)],
                             s0.line + std::min(k, perm[size_t(i - 1)]));
    d->ids_[size_t(i)] = row_ids[size_t(k)];
    d->first_[size_t(i)] = Vec3d{xyz[size_t(3 * k)], xyz[size_t(3 * k + 1)], xyz[size_t(3 * k + 2)]};
  }
  d->dense_base_ = d->ids_.front();
  // In unsigned arithmetic: ids may span all of int64 (the difference is exact modulo 2^64,
  // and ids are ascending).
  d->dense_ = uint64_t(d->ids_.back()) - uint64_t(d->ids_.front()) == uint64_t(n - 1);
  if (!d->dense_)
    for (int64_t i = 0; i < n; ++i) d->index_.emplace(d->ids_[size_t(i)], i);
  return d;
}

Status LammpsDump::ReadFrame(int64_t f, std::vector<float>* positions, double* time) const {
  if (f < 0 || f >= num_frames()) return InvalidArgument("LAMMPS dump: frame {} out of range [0, {})", f, num_frames());
  const Snapshot& s = frames_[size_t(f)];
  std::vector<double> xyz;
  if (f == 0) {  // already read and checked at Open
    xyz.resize(3 * first_.size());
    for (size_t i = 0; i < first_.size(); ++i)
      for (int c = 0; c < 3; ++c) xyz[3 * i + size_t(c)] = first_[i][c];
  } else {
    SHARDMESH_RETURN_IF_ERROR(ParseRows(s, &xyz, nullptr, false));
  }
  positions->resize(xyz.size());
  for (size_t i = 0; i < xyz.size(); ++i) {
    const float v = float(xyz[i]);
    if (!std::isfinite(v))
      return InvalidArgument("{}: snapshot of timestep {}: atom id {}: coordinate {} = {} overflows float32",
                             files_[s.file], s.timestep, ids_[i / 3], "xyz"[i % 3], xyz[i]);
    (*positions)[i] = v;
  }
  if (time) *time = s.time;
  return absl::OkStatus();
}

}  // namespace shardmesh
