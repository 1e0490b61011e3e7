// shardmesh: closed-surface input (OFF / OBJ / PLY through CGAL's polygon-soup readers) and
// checks on it (see Build.h).
#include "core/mesh/Build.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/IO/OFF.h>
#include <CGAL/IO/polygon_soup_io.h>

#include <algorithm>
#include <charconv>
#include <cctype>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

namespace shardmesh {

namespace {
// CGAL 5.5's PLY reader (CGAL/IO/PLY/PLY_reader.h, CGAL/IO/PLY.h) trusts the header in ways a
// damaged or hostile file breaks, so the header is checked first:
//   - a property must follow an element line (the reader adds it to the last element, and
//     reads past the end of an empty list of elements);
//   - a vertex's x, y and z must be float or double (it reads any other type through a null
//     pointer);
//   - a list's length must be an unsigned 8- or 16-bit integer (a length of a signed or wider
//     type, -1 or 4e9, is one allocation of that many entries);
//   - no "halfedge" element (the reader expects its fields' types without checking them; no
//     closed surface needs it);
//   - an element's count is at most the file's size in bytes, and an element with items has a
//     property (the reader loops over the count reading the properties: with none it never
//     reaches the end of the file, and "element vertex -1" is 2^64 - 1 items).
// Lines 1 and 2 ("ply" and the format) are skipped as the reader skips them: it takes no
// keyword from them, whatever they say. The first two checks and the last were found by
// tests/fuzz/surface_fuzz; the others are the same unchecked assumptions, seen in its code.
Status CheckPlyHeader(const std::string& path, size_t file_bytes) {
  std::ifstream in(path, std::ios::binary);
  std::string line, element;
  bool have_element = false;
  size_t items = 0, properties = 0;
  int element_line = 0;
  auto element_done = [&] {
    if (have_element && items > 0 && properties == 0)
      return InvalidArgument("{}:{}: PLY element {} has {} items and no property", path, element_line, element, items);
    return absl::OkStatus();
  };
  for (int no = 1; std::getline(in, line); ++no) {
    if (no <= 2) continue;  // "ply" and the format line: the reader takes no keyword from them
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "end_header") break;
    if (keyword == "element") {
      SHARDMESH_RETURN_IF_ERROR(element_done());
      words >> element >> items;  // as the reader reads it: "-1" is 2^64 - 1
      have_element = true;
      properties = 0;
      element_line = no;
      if (element == "halfedge") return InvalidArgument("{}:{}: PLY halfedge elements are not read", path, no);
      if (items > file_bytes)
        return InvalidArgument("{}:{}: PLY element {} of {} items in a file of {} bytes", path, no, element, items,
                               file_bytes);
    } else if (keyword == "property") {
      ++properties;
      if (!have_element) return InvalidArgument("{}:{}: PLY property before any element", path, no);
      std::string type, name;
      words >> type >> name;
      if (type == "list") {
        const std::string length_type = name;
        std::string index_type;
        words >> index_type >> name;
        if (length_type != "uchar" && length_type != "uint8" && length_type != "ushort" && length_type != "uint16")
          return InvalidArgument("{}:{}: PLY list length of type '{}' (uchar or ushort expected)", path, no,
                                 length_type);
      }
      const bool coordinate = (element == "vertex" || element == "vertices") && (name == "x" || name == "y" || name == "z");
      if (coordinate && type != "float" && type != "float32" && type != "double" && type != "float64")
        return InvalidArgument("{}:{}: PLY vertex coordinate {} of type '{}' (float or double expected)", path, no, name,
                               type);
    }
  }
  return element_done();
}

// CGAL 5.5's OFF reader (CGAL/IO/OFF/) trusts a file in two ways a damaged one breaks:
//   - a line holds the values the keyword's prefixes announce: with "COFF" a facet line's colour
//     is read at entries past the line's end (a heap overflow, found by tests/fuzz/surface_fuzz),
//     and normals and texture coordinates are located the same way. None of them is used here,
//     so the prefixes ST, C and N are dropped from the keyword ("CNOFF" is read as "OFF": the
//     first three values of a vertex line, the indices of a facet line, the rest ignored), and
//     a binary file with them, whose layout they change, is refused;
//   - the header's counts go into ints unchecked: the edge count is doubled (found by
//     tests/fuzz/surface_fuzz: 2 x 1600482916) and 2.1 (vertices + facets) converted to int
//     (found alike: 4.2e9), so an edge count past 2^30 is refused (it is not used), and so
//     are vertex and facet counts that are negative or more than the file's bytes or 10^9.
// `text` is the file; returns what CGAL is to read.
StatusOr<std::string> PrepareOff(const std::string& path, std::string text) {
  auto skip = [&](size_t i) {  // blanks and comments, as CGAL skips them before and after the keyword
    while (i < text.size()) {
      if (std::isspace(static_cast<unsigned char>(text[i]))) {
        ++i;
      } else if (text[i] == '#') {
        while (i < text.size() && text[i] != '\n') ++i;
      } else {
        break;
      }
    }
    return i;
  };
  const size_t i = skip(0);
  size_t end = i;
  while (end < text.size() && std::isalnum(static_cast<unsigned char>(text[end]))) ++end;
  size_t j = i;
  if (text.compare(j, 2, "ST") == 0 && j + 2 < end) j += 2;
  if (j < end && text[j] == 'C') ++j;
  if (j < end && text[j] == 'N') ++j;
  const size_t prefixes = j - i;
  if (j < end && text[j] == '4') ++j;
  const bool dimension = j < end && text[j] == 'n';
  const size_t k = skip(end);
  const bool binary = text.compare(k, 6, "BINARY") == 0;
  if (prefixes > 0 && binary)
    return InvalidArgument("{}: binary OFF with colours, normals or texture coordinates ({}) is not read", path,
                           text.substr(i, end - i));
  // The counts: [dimension] vertices facets edges.
  std::vector<int64_t> counts;
  const size_t want = dimension ? 4 : 3;
  if (binary) {
    size_t p = text.find('\n', k);
    for (p = p == std::string::npos ? text.size() : p + 1; counts.size() < want && p + 4 <= text.size(); p += 4)
      counts.push_back(int32_t(uint32_t(uint8_t(text[p])) << 24 | uint32_t(uint8_t(text[p + 1])) << 16 |
                               uint32_t(uint8_t(text[p + 2])) << 8 | uint32_t(uint8_t(text[p + 3]))));
  } else {
    size_t p = k;
    while (counts.size() < want) {
      while (p < text.size() && std::isspace(static_cast<unsigned char>(text[p]))) ++p;
      int64_t v = 0;
      auto r = std::from_chars(text.data() + p, text.data() + text.size(), v);
      if (r.ec != std::errc()) break;
      counts.push_back(v);
      p = size_t(r.ptr - text.data());
    }
  }
  if (counts.size() >= want - 1) {
    const int64_t nv = counts[want - 3], nf = counts[want - 2];
    const int64_t bound = std::min<int64_t>(int64_t(text.size()), 1000000000);
    if (nv < 0 || nf < 0 || nv + nf > bound)
      return InvalidArgument("{}: OFF counts of {} vertices and {} facets in a file of {} bytes", path, nv, nf,
                             text.size());
  }
  if (counts.size() == want && (counts.back() >= (int64_t(1) << 30) || counts.back() <= -(int64_t(1) << 30)))
    return InvalidArgument("{}: OFF edge count {} out of range", path, counts.back());
  text.erase(i, prefixes);
  return text;
}

// The containers CGAL's readers fill, with a bound on what a count read from the file may
// make them hold: an OFF facet's vertex count (and the header's counts, checked before too)
// is resized to as read: a facet of 2^62 vertices threw std::length_error out of the reader
// (found by tests/fuzz/surface_fuzz), and 10^9 vertices would take 24 GB. A file of S
// bytes holds at most S points, S polygons and S vertices in a polygon, so resizing past S
// throws TooLarge, which ReadClosedSurface turns into an error.
struct TooLarge {
  size_t n;
};
thread_local size_t g_bound = 0;
template <class T>
struct BoundedVector : std::vector<T> {
  using std::vector<T>::vector;
  void resize(size_t n) {
    if (n > g_bound) throw TooLarge{n};
    std::vector<T>::resize(n);
  }
  void reserve(size_t n) {
    if (n > g_bound) throw TooLarge{n};
    std::vector<T>::reserve(n);
  }
};
}  // namespace

StatusOr<ClosedSurface> ReadClosedSurface(const std::string& path) {
  std::string ext = path.substr(path.find_last_of('.') == std::string::npos ? path.size() : path.find_last_of('.'));
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (ext != ".off" && ext != ".obj" && ext != ".ply")
    return InvalidArgument("{}: unknown surface format '{}' (expected .off, .obj or .ply)", path, ext);
  std::ifstream probe(path, std::ios::binary | std::ios::ate);
  if (!probe.good()) return NotFound("{}: cannot open", path);
  const size_t file_bytes = size_t(std::max<std::streamoff>(probe.tellg(), 0));
  probe.close();
  if (ext == ".ply") SHARDMESH_RETURN_IF_ERROR(CheckPlyHeader(path, file_bytes));
  using Point = CGAL::Exact_predicates_inexact_constructions_kernel::Point_3;
  BoundedVector<Point> pts;
  BoundedVector<BoundedVector<std::size_t>> polys;
  g_bound = file_bytes;
  try {
    bool read = false;
    if (ext == ".off") {
      std::ifstream in(path, std::ios::binary);
      std::ostringstream text;
      text << in.rdbuf();
      SHARDMESH_ASSIGN_OR_RETURN(std::string off, PrepareOff(path, text.str()));
      std::istringstream is(std::move(off));
      read = CGAL::IO::read_OFF(is, pts, polys, CGAL::parameters::verbose(false));
    } else {
      read = CGAL::IO::read_polygon_soup(path, pts, polys, CGAL::parameters::verbose(false));
    }
    if (!read) return InvalidArgument("{}: not a readable {} surface", path, ext.substr(1));
  } catch (const TooLarge& e) {
    return InvalidArgument("{}: a count of {} in a file of {} bytes", path, e.n, file_bytes);
  } catch (const std::exception& e) {  // CGAL's readers may throw on what they cannot parse
    return InvalidArgument("{}: not a readable {} surface ({})", path, ext.substr(1), e.what());
  }
  ClosedSurface s;
  s.V.reserve(pts.size());
  for (const Point& p : pts) s.V.push_back({p.x(), p.y(), p.z()});
  for (size_t k = 0; k < polys.size(); ++k) {
    const auto& q = polys[k];
    if (q.size() < 3) return InvalidArgument("{}: polygon {} has {} vertices", path, k, q.size());
    for (size_t v : q)
      if (v >= pts.size()) return InvalidArgument("{}: polygon {}: vertex {} out of range [0, {})", path, k, v, pts.size());
    for (size_t j = 1; j + 1 < q.size(); ++j) s.F.push_back({int32_t(q[0]), int32_t(q[j]), int32_t(q[j + 1])});
  }
  Status st = ValidateClosedSurface(s);
  if (!st.ok()) return InvalidArgument("{}: {}", path, std::string(st.message()));
  // Orientation: outward when the enclosed volume is positive; flip inward-facing files.
  if (SurfaceVolume(s) < 0)
    for (Face& f : s.F) std::swap(f[1], f[2]);
  return s;
}

Status ValidateClosedSurface(const ClosedSurface& s) {
  if (s.F.empty()) return InvalidArgument("surface has no triangles");
  for (size_t i = 0; i < s.V.size(); ++i)
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(s.V[i][c])) return InvalidArgument("surface vertex {}: coordinate {} is not finite", i, "xyz"[c]);
  const int64_t nv = int64_t(s.V.size());
  // Directed edges: each must appear once, and its reverse once (closed and consistently oriented).
  std::vector<std::pair<std::pair<int32_t, int32_t>, int64_t>> de;
  de.reserve(3 * s.F.size());
  for (size_t t = 0; t < s.F.size(); ++t) {
    const Face& f = s.F[t];
    for (int k = 0; k < 3; ++k) {
      if (f[size_t(k)] < 0 || f[size_t(k)] >= nv)
        return InvalidArgument("surface triangle {}: vertex {} out of range [0, {})", t, f[size_t(k)], nv);
    }
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2])
      return InvalidArgument("surface triangle {}: repeated vertex ({}, {}, {})", t, f[0], f[1], f[2]);
    for (int k = 0; k < 3; ++k) de.push_back({{f[size_t(k)], f[size_t((k + 1) % 3)]}, int64_t(t)});
  }
  std::sort(de.begin(), de.end());
  for (size_t i = 0; i + 1 < de.size(); ++i)
    if (de[i].first == de[i + 1].first)
      return InvalidArgument("surface edge ({}, {}): in more than one triangle with the same direction (triangles {}, {}): "
                             "not a consistently oriented 2-manifold",
                             de[i].first.first, de[i].first.second, de[i].second, de[i + 1].second);
  for (const auto& d : de) {
    auto it = std::lower_bound(de.begin(), de.end(), std::make_pair(std::make_pair(d.first.second, d.first.first), int64_t(-1)));
    if (it == de.end() || it->first != std::make_pair(d.first.second, d.first.first))
      return InvalidArgument("surface edge ({}, {}) of triangle {}: no opposite triangle (surface not closed)",
                             d.first.first, d.first.second, d.second);
  }
  return absl::OkStatus();
}

double SurfaceVolume(const ClosedSurface& s) {
  double v = 0;
  for (const Face& f : s.F) v += Dot(s.V[size_t(f[0])], Cross(s.V[size_t(f[1])], s.V[size_t(f[2])]));
  return v / 6.0;
}

double SurfaceArea(const ClosedSurface& s) {
  double a = 0;
  for (const Face& f : s.F)
    a += 0.5 * Norm(Cross(s.V[size_t(f[1])] - s.V[size_t(f[0])], s.V[size_t(f[2])] - s.V[size_t(f[0])]));
  return a;
}

}  // namespace shardmesh
