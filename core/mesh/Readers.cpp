// shardmesh: TetGen, Gmsh, MEDIT and point-file readers (see Readers.h).
#include "core/mesh/Readers.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <fstream>
#include <memory>
#include <sstream>
#include <string_view>
#include <unordered_map>

namespace shardmesh {

namespace {

std::string Ext(const std::string& path) {
  size_t dot = path.find_last_of('.');
  size_t slash = path.find_last_of('/');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string e = path.substr(dot);
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return e;
}

struct Line {
  int no;
  std::vector<std::string_view> tok;
};

// A whole file split into non-empty lines of tokens. `comment` starts a comment to the end of
// the line (0 = none); `commas` treats commas as blanks.
class Lines {
 public:
  static StatusOr<Lines> Read(const std::string& path, char comment, bool commas = false) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return NotFound("{}: cannot open", path);
    Lines L;
    L.path_ = path;
    std::ostringstream ss;
    ss << in.rdbuf();
    // On the heap: the tokens point into it, and a moved std::string may move its bytes (SSO).
    L.text_ = std::make_unique<std::string>(ss.str());
    std::string_view t = *L.text_;
    int no = 0;
    size_t pos = 0;
    while (pos < t.size()) {
      size_t end = t.find('\n', pos);
      if (end == std::string_view::npos) end = t.size();
      std::string_view line = t.substr(pos, end - pos);
      ++no;
      if (comment) {
        size_t c = line.find(comment);
        if (c != std::string_view::npos) line = line.substr(0, c);
      }
      Line l{no, {}};
      size_t i = 0;
      auto blank = [&](char ch) { return std::isspace(static_cast<unsigned char>(ch)) || (commas && ch == ','); };
      while (i < line.size()) {
        while (i < line.size() && blank(line[i])) ++i;
        size_t j = i;
        while (j < line.size() && !blank(line[j])) ++j;
        if (j > i) l.tok.push_back(line.substr(i, j - i));
        i = j;
      }
      if (!l.tok.empty()) L.lines_.push_back(std::move(l));
      pos = end + 1;
    }
    return L;
  }

  bool done() const { return cur_ >= lines_.size(); }
  /// Lines not read yet: what a count a header announces (an item a line) may reserve at most,
  /// so that a large count in a short file allocates nothing big.
  int64_t remaining() const { return int64_t(lines_.size() - cur_); }
  const Line& peek() const { return lines_[cur_]; }
  const Line& next() { return lines_[cur_++]; }
  int last_line() const { return lines_.empty() ? 0 : lines_.back().no; }
  const std::string& path() const { return path_; }

  template <class... Args>
  Status Error(int line, fmt::format_string<Args...> f, Args&&... args) const {
    return InvalidArgument("{}:{}: {}", path_, line, fmt::format(f, std::forward<Args>(args)...));
  }
  Status Eof(const char* what) const { return InvalidArgument("{}:{}: unexpected end of file, expected {}", path_, last_line(), what); }

  // Next line, or an end-of-file error naming what was expected.
  StatusOr<const Line*> Need(const char* what) {
    if (done()) return Eof(what);
    return &next();
  }

 private:
  std::string path_;
  std::unique_ptr<std::string> text_;
  std::vector<Line> lines_;
  size_t cur_ = 0;
};

template <class T>
bool Parse(std::string_view s, T& v) {
  if constexpr (std::is_floating_point_v<T>) {
    // from_chars rejects a leading '+': allow it.
    if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  }
  auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

// Token k of line l as T, or an error naming `what`.
template <class T>
Status Get(const Lines& L, const Line& l, size_t k, T& v, const std::string& what) {
  if (k >= l.tok.size()) return L.Error(l.no, "{}: missing value", what);
  if (!Parse(l.tok[k], v)) return L.Error(l.no, "{}: '{}' is not a valid {}", what, l.tok[k], std::is_integral_v<T> ? "integer" : "number");
  return absl::OkStatus();
}

Status GetXyz(const Lines& L, const Line& l, size_t k, Vec3d& p, const std::string& what) {
  SHARDMESH_RETURN_IF_ERROR(Get(L, l, k, p.x, what + " x"));
  SHARDMESH_RETURN_IF_ERROR(Get(L, l, k + 1, p.y, what + " y"));
  return Get(L, l, k + 2, p.z, what + " z");
}

// Maps file node tags to particle indices.
class TagMap {
 public:
  void Add(int64_t tag) { map_.emplace(tag, int32_t(map_.size())); }
  bool Has(int64_t tag) const { return map_.count(tag) > 0; }
  int32_t At(int64_t tag) const {
    auto it = map_.find(tag);
    return it == map_.end() ? -1 : it->second;
  }

 private:
  std::unordered_map<int64_t, int32_t> map_;
};

Status ReadTetNodes(const Lines& L, const Line& l, size_t first, const TagMap& tags, Tet& t, int64_t elem) {
  for (int k = 0; k < 4; ++k) {
    int64_t tag;
    SHARDMESH_RETURN_IF_ERROR(Get(L, l, first + size_t(k), tag, fmt::format("element {} node {}", elem, k)));
    int32_t id = tags.At(tag);
    if (id < 0) return L.Error(l.no, "element {}: node {} not defined", elem, tag);
    t[size_t(k)] = id;
  }
  return absl::OkStatus();
}

// Skips to the line "$End<name>".
Status SkipSection(Lines& L, const std::string& name) {
  const std::string end = "$End" + name.substr(1);
  while (!L.done())
    if (L.next().tok[0] == end) return absl::OkStatus();
  return L.Eof(end.c_str());
}

Status ExpectEnd(Lines& L, const char* end) {
  SHARDMESH_ASSIGN_OR_RETURN(const Line* l, L.Need(end));
  if (l->tok[0] != end) return L.Error(l->no, "expected {}, found '{}'", end, l->tok[0]);
  return absl::OkStatus();
}

StatusOr<TetMeshData> GmshV2(Lines& L) {
  TetMeshData m;
  TagMap tags;
  bool have_nodes = false;
  while (!L.done()) {
    const Line& h = L.next();
    const std::string sec(h.tok[0]);
    if (sec == "$Nodes") {
      if (have_nodes) return L.Error(h.no, "second $Nodes section");
      have_nodes = true;
      SHARDMESH_ASSIGN_OR_RETURN(const Line* c, L.Need("node count"));
      int64_t n;
      SHARDMESH_RETURN_IF_ERROR(Get(L, *c, 0, n, "node count"));
      if (n < 0) return L.Error(c->no, "negative node count {}", n);
      m.X.reserve(size_t(std::min(n, L.remaining())));
      for (int64_t i = 0; i < n; ++i) {
        SHARDMESH_ASSIGN_OR_RETURN(const Line* l, L.Need("a node"));
        int64_t tag;
        Vec3d p;
        SHARDMESH_RETURN_IF_ERROR(Get(L, *l, 0, tag, "node tag"));
        SHARDMESH_RETURN_IF_ERROR(GetXyz(L, *l, 1, p, fmt::format("node {}", tag)));
        if (tags.Has(tag)) return L.Error(l->no, "node {} defined twice", tag);
        tags.Add(tag);
        m.X.push_back(p);
      }
      SHARDMESH_RETURN_IF_ERROR(ExpectEnd(L, "$EndNodes"));
    } else if (sec == "$Elements") {
      if (!have_nodes) return L.Error(h.no, "$Elements before $Nodes");
      SHARDMESH_ASSIGN_OR_RETURN(const Line* c, L.Need("element count"));
      int64_t n;
      SHARDMESH_RETURN_IF_ERROR(Get(L, *c, 0, n, "element count"));
      for (int64_t i = 0; i < n; ++i) {
        SHARDMESH_ASSIGN_OR_RETURN(const Line* l, L.Need("an element"));
        int64_t tag, type, ntags;
        SHARDMESH_RETURN_IF_ERROR(Get(L, *l, 0, tag, "element tag"));
        SHARDMESH_RETURN_IF_ERROR(Get(L, *l, 1, type, fmt::format("element {} type", tag)));
        if (type != 4) continue;
        SHARDMESH_RETURN_IF_ERROR(Get(L, *l, 2, ntags, fmt::format("element {} tag count", tag)));
        if (ntags < 0) return L.Error(l->no, "element {}: negative tag count", tag);
        if (ntags > int64_t(l->tok.size()))
          return L.Error(l->no, "element {}: {} tags on a line of {} fields", tag, ntags, l->tok.size());
        if (l->tok.size() != size_t(3 + ntags + 4))
          return L.Error(l->no, "element {}: a 4-node tet with {} tags needs {} fields, found {}", tag, ntags, 3 + ntags + 4,
                         l->tok.size());
        Tet t;
        SHARDMESH_RETURN_IF_ERROR(ReadTetNodes(L, *l, size_t(3 + ntags), tags, t, tag));
        m.tets.push_back(t);
      }
      SHARDMESH_RETURN_IF_ERROR(ExpectEnd(L, "$EndElements"));
    } else if (sec[0] == '$') {
      SHARDMESH_RETURN_IF_ERROR(SkipSection(L, sec));
    } else {
      return L.Error(h.no, "expected a $Section, found '{}'", sec);
    }
  }
  if (!have_nodes) return L.Eof("$Nodes");
  return m;
}

StatusOr<TetMeshData> GmshV4(Lines& L) {
  TetMeshData m;
  TagMap tags;
  bool have_nodes = false;
  while (!L.done()) {
    const Line& h = L.next();
    const std::string sec(h.tok[0]);
    if (sec == "$Nodes") {
      have_nodes = true;
      SHARDMESH_ASSIGN_OR_RETURN(const Line* c, L.Need("node block header"));
      int64_t blocks, n;
      SHARDMESH_RETURN_IF_ERROR(Get(L, *c, 0, blocks, "number of node blocks"));
      SHARDMESH_RETURN_IF_ERROR(Get(L, *c, 1, n, "number of nodes"));
      if (c->tok.size() != 4) return L.Error(c->no, "node header needs 4 fields (blocks, nodes, min tag, max tag)");
      m.X.reserve(size_t(std::clamp<int64_t>(n, 0, L.remaining())));
      for (int64_t b = 0; b < blocks; ++b) {
        SHARDMESH_ASSIGN_OR_RETURN(const Line* bh, L.Need("node block"));
        int64_t parametric, count;
        if (bh->tok.size() != 4) return L.Error(bh->no, "node block header needs 4 fields (dim, tag, parametric, count)");
        SHARDMESH_RETURN_IF_ERROR(Get(L, *bh, 2, parametric, "parametric flag"));
        SHARDMESH_RETURN_IF_ERROR(Get(L, *bh, 3, count, "nodes in block"));
        std::vector<int64_t> block_tags;
        block_tags.reserve(size_t(std::clamp<int64_t>(count, 0, L.remaining())));
        for (int64_t i = 0; i < count; ++i) {
          SHARDMESH_ASSIGN_OR_RETURN(const Line* l, L.Need("a node tag"));
          int64_t tag;
          SHARDMESH_RETURN_IF_ERROR(Get(L, *l, 0, tag, "node tag"));
          if (tags.Has(tag)) return L.Error(l->no, "node {} defined twice", tag);
          tags.Add(tag);
          block_tags.push_back(tag);
        }
        for (int64_t i = 0; i < count; ++i) {
          SHARDMESH_ASSIGN_OR_RETURN(const Line* l, L.Need("node coordinates"));
          Vec3d p;
          SHARDMESH_RETURN_IF_ERROR(GetXyz(L, *l, 0, p, fmt::format("node {}", block_tags[size_t(i)])));
          m.X.push_back(p);
        }
      }
      SHARDMESH_RETURN_IF_ERROR(ExpectEnd(L, "$EndNodes"));
    } else if (sec == "$Elements") {
      if (!have_nodes) return L.Error(h.no, "$Elements before $Nodes");
      SHARDMESH_ASSIGN_OR_RETURN(const Line* c, L.Need("element block header"));
      int64_t blocks;
      SHARDMESH_RETURN_IF_ERROR(Get(L, *c, 0, blocks, "number of element blocks"));
      for (int64_t b = 0; b < blocks; ++b) {
        SHARDMESH_ASSIGN_OR_RETURN(const Line* bh, L.Need("element block"));
        int64_t type, count;
        if (bh->tok.size() != 4) return L.Error(bh->no, "element block header needs 4 fields (dim, tag, type, count)");
        SHARDMESH_RETURN_IF_ERROR(Get(L, *bh, 2, type, "element type"));
        SHARDMESH_RETURN_IF_ERROR(Get(L, *bh, 3, count, "elements in block"));
        for (int64_t i = 0; i < count; ++i) {
          SHARDMESH_ASSIGN_OR_RETURN(const Line* l, L.Need("an element"));
          if (type != 4) continue;
          int64_t tag;
          SHARDMESH_RETURN_IF_ERROR(Get(L, *l, 0, tag, "element tag"));
          if (l->tok.size() != 5) return L.Error(l->no, "element {}: a 4-node tet needs 5 fields, found {}", tag, l->tok.size());
          Tet t;
          SHARDMESH_RETURN_IF_ERROR(ReadTetNodes(L, *l, 1, tags, t, tag));
          m.tets.push_back(t);
        }
      }
      SHARDMESH_RETURN_IF_ERROR(ExpectEnd(L, "$EndElements"));
    } else if (sec[0] == '$') {
      SHARDMESH_RETURN_IF_ERROR(SkipSection(L, sec));
    } else {
      return L.Error(h.no, "expected a $Section, found '{}'", sec);
    }
  }
  if (!have_nodes) return L.Eof("$Nodes");
  return m;
}

std::string Replace(const std::string& path, const std::string& ext) {
  return path.substr(0, path.find_last_of('.')) + ext;
}

}  // namespace

StatusOr<TetMeshData> ReadTetGen(const std::string& path) {
  const std::string node = Replace(path, ".node"), ele = Replace(path, ".ele");
  TetMeshData m;
  int64_t base = 0;
  {
    SHARDMESH_ASSIGN_OR_RETURN(Lines L, Lines::Read(node, '#'));
    SHARDMESH_ASSIGN_OR_RETURN(const Line* h, L.Need("the node header"));
    int64_t n, dim = 3;
    SHARDMESH_RETURN_IF_ERROR(Get(L, *h, 0, n, "number of nodes"));
    if (h->tok.size() > 1) SHARDMESH_RETURN_IF_ERROR(Get(L, *h, 1, dim, "dimension"));
    if (dim != 3) return L.Error(h->no, "dimension {} (only 3 is supported)", dim);
    if (n < 0) return L.Error(h->no, "negative node count {}", n);
    m.X.reserve(size_t(std::min(n, L.remaining())));
    for (int64_t i = 0; i < n; ++i) {
      SHARDMESH_ASSIGN_OR_RETURN(const Line* l, L.Need("a node"));
      int64_t idx;
      SHARDMESH_RETURN_IF_ERROR(Get(L, *l, 0, idx, "node index"));
      if (i == 0) {
        base = idx;
        if (base != 0 && base != 1) return InvalidArgument("{}: first node index is {} (expected 0 or 1)", node, base);
      }
      if (idx != base + i)
        return L.Error(l->no, "node index {} out of sequence (expected {})", idx, base + i);
      Vec3d p;
      SHARDMESH_RETURN_IF_ERROR(GetXyz(L, *l, 1, p, fmt::format("node {}", idx)));
      m.X.push_back(p);
    }
  }
  {
    SHARDMESH_ASSIGN_OR_RETURN(Lines L, Lines::Read(ele, '#'));
    SHARDMESH_ASSIGN_OR_RETURN(const Line* h, L.Need("the element header"));
    int64_t n, per = 4;
    SHARDMESH_RETURN_IF_ERROR(Get(L, *h, 0, n, "number of tets"));
    if (h->tok.size() > 1) SHARDMESH_RETURN_IF_ERROR(Get(L, *h, 1, per, "nodes per tet"));
    if (per != 4 && per != 10) return L.Error(h->no, "{} nodes per tet (expected 4 or 10)", per);
    if (n < 0) return L.Error(h->no, "negative tet count {}", n);
    m.tets.reserve(size_t(std::min(n, L.remaining())));
    const int64_t N = int64_t(m.X.size());
    for (int64_t i = 0; i < n; ++i) {
      SHARDMESH_ASSIGN_OR_RETURN(const Line* l, L.Need("a tet"));
      int64_t idx;
      SHARDMESH_RETURN_IF_ERROR(Get(L, *l, 0, idx, "tet index"));
      if (l->tok.size() < size_t(1 + per)) return L.Error(l->no, "tet {}: needs {} node indices, found {}", idx, per, l->tok.size() - 1);
      Tet t;
      for (int k = 0; k < 4; ++k) {
        int64_t v;
        SHARDMESH_RETURN_IF_ERROR(Get(L, *l, size_t(1 + k), v, fmt::format("tet {} node {}", idx, k)));
        if (v < base || v - base >= N)
          return L.Error(l->no, "tet {}: node {} out of range [{}, {})", idx, v, base, base + N);
        t[size_t(k)] = int32_t(v - base);
      }
      m.tets.push_back(t);
    }
  }
  return m;
}

StatusOr<TetMeshData> ReadGmsh(const std::string& path) {
  SHARDMESH_ASSIGN_OR_RETURN(Lines L, Lines::Read(path, 0));
  SHARDMESH_ASSIGN_OR_RETURN(const Line* h, L.Need("$MeshFormat"));
  if (h->tok[0] != "$MeshFormat") return L.Error(h->no, "expected $MeshFormat, found '{}'", h->tok[0]);
  SHARDMESH_ASSIGN_OR_RETURN(const Line* v, L.Need("the format version"));
  double version;
  int64_t binary = 0;
  SHARDMESH_RETURN_IF_ERROR(Get(L, *v, 0, version, "format version"));
  SHARDMESH_RETURN_IF_ERROR(Get(L, *v, 1, binary, "file type"));
  if (binary != 0) return L.Error(v->no, "binary Gmsh files are not supported (save as ASCII)");
  const int vline = v->no;
  SHARDMESH_RETURN_IF_ERROR(ExpectEnd(L, "$EndMeshFormat"));
  if (version >= 2.0 && version < 3.0) return GmshV2(L);
  if (version >= 4.1 && version < 5.0) return GmshV4(L);
  return L.Error(vline, "Gmsh format {} not supported (2.2 or 4.1)", version);
}

StatusOr<TetMeshData> ReadMedit(const std::string& path) {
  SHARDMESH_ASSIGN_OR_RETURN(Lines L, Lines::Read(path, '#'));
  // MEDIT is a stream of tokens; flatten the lines, remembering each token's line.
  std::vector<std::pair<std::string_view, int>> tok;
  while (!L.done()) {
    const Line& l = L.next();
    for (auto t : l.tok) tok.push_back({t, l.no});
  }
  size_t i = 0;
  auto need = [&](const char* what) -> Status {
    if (i >= tok.size()) return L.Eof(what);
    return absl::OkStatus();
  };
  auto integer = [&](const char* what, int64_t& v) -> Status {
    SHARDMESH_RETURN_IF_ERROR(need(what));
    if (!Parse(tok[i].first, v)) return L.Error(tok[i].second, "{}: '{}' is not a valid integer", what, tok[i].first);
    ++i;
    return absl::OkStatus();
  };
  auto real = [&](const std::string& what, double& v) -> Status {
    SHARDMESH_RETURN_IF_ERROR(need(what.c_str()));
    if (!Parse(tok[i].first, v)) return L.Error(tok[i].second, "{}: '{}' is not a valid number", what, tok[i].first);
    ++i;
    return absl::OkStatus();
  };
  // Entries per item of the keywords we skip (values + reference).
  static const std::pair<const char*, int> kSkip[] = {
      {"Edges", 3}, {"Triangles", 4}, {"Quadrilaterals", 5}, {"Hexahedra", 9}, {"Corners", 1}, {"Ridges", 1},
      {"RequiredVertices", 1}, {"RequiredEdges", 1}, {"RequiredTriangles", 1}, {"Normals", 3},
      {"NormalAtVertices", 2}, {"Tangents", 3}, {"TangentAtVertices", 2}, {"Prisms", 7}};
  TetMeshData m;
  bool have_vertices = false;
  int64_t dim = 3;
  while (i < tok.size()) {
    const auto [kw, line] = tok[i++];
    if (kw == "MeshVersionFormatted") {
      int64_t ver;
      SHARDMESH_RETURN_IF_ERROR(integer("format version", ver));
    } else if (kw == "Dimension") {
      SHARDMESH_RETURN_IF_ERROR(integer("dimension", dim));
      if (dim != 3) return L.Error(line, "dimension {} (only 3 is supported)", dim);
    } else if (kw == "Vertices") {
      int64_t n;
      SHARDMESH_RETURN_IF_ERROR(integer("vertex count", n));
      if (n < 0) return L.Error(line, "negative vertex count {}", n);
      m.X.clear();
      m.X.reserve(size_t(std::min<uint64_t>(uint64_t(n), (tok.size() - i) / 4)));  // 4 tokens a vertex
      for (int64_t v = 0; v < n; ++v) {
        Vec3d p;
        for (int c = 0; c < 3; ++c) SHARDMESH_RETURN_IF_ERROR(real(fmt::format("vertex {} {}", v + 1, "xyz"[c]), p[c]));
        int64_t ref;
        SHARDMESH_RETURN_IF_ERROR(integer("vertex reference", ref));
        m.X.push_back(p);
      }
      have_vertices = true;
    } else if (kw == "Tetrahedra") {
      if (!have_vertices) return L.Error(line, "Tetrahedra before Vertices");
      int64_t n;
      SHARDMESH_RETURN_IF_ERROR(integer("tetrahedron count", n));
      if (n < 0) return L.Error(line, "negative tetrahedron count {}", n);
      const int64_t N = int64_t(m.X.size());
      for (int64_t t = 0; t < n; ++t) {
        Tet q;
        for (int k = 0; k < 4; ++k) {
          int64_t v;
          SHARDMESH_RETURN_IF_ERROR(integer("tetrahedron vertex", v));
          if (v < 1 || v > N) return L.Error(tok[i - 1].second, "tetrahedron {}: vertex {} out of range [1, {}]", t + 1, v, N);
          q[size_t(k)] = int32_t(v - 1);
        }
        int64_t ref;
        SHARDMESH_RETURN_IF_ERROR(integer("tetrahedron reference", ref));
        m.tets.push_back(q);
      }
    } else if (kw == "End") {
      break;
    } else {
      int per = -1;
      for (const auto& s : kSkip)
        if (kw == s.first) per = s.second;
      if (per < 0) return L.Error(line, "unknown keyword '{}'", kw);
      int64_t n;
      SHARDMESH_RETURN_IF_ERROR(integer("item count", n));
      if (n < 0) return L.Error(line, "negative item count {}", n);
      if (uint64_t(n) > (tok.size() - i) / size_t(per)) return L.Eof(std::string(kw).c_str());
      i += size_t(n) * size_t(per);
    }
  }
  if (!have_vertices) return L.Eof("Vertices");
  return m;
}

bool IsTetMeshPath(const std::string& path) {
  const std::string e = Ext(path);
  return e == ".node" || e == ".ele" || e == ".msh" || e == ".mesh";
}
bool IsPointsPath(const std::string& path) {
  const std::string e = Ext(path);
  return e == ".xyz" || e == ".pts" || e == ".txt" || e == ".csv";
}
bool IsSurfacePath(const std::string& path) {
  const std::string e = Ext(path);
  return e == ".off" || e == ".obj" || e == ".ply";
}

StatusOr<TetMeshData> ReadTetMesh(const std::string& path) {
  const std::string e = Ext(path);
  if (e == ".node" || e == ".ele") return ReadTetGen(path);
  if (e == ".msh") return ReadGmsh(path);
  if (e == ".mesh") return ReadMedit(path);
  return InvalidArgument("{}: unknown tet-mesh format '{}' (expected .node/.ele, .msh or .mesh)", path, e);
}

StatusOr<std::vector<Vec3d>> ReadPoints(const std::string& path) {
  SHARDMESH_ASSIGN_OR_RETURN(Lines L, Lines::Read(path, '#', /*commas=*/true));
  std::vector<Vec3d> X;
  bool first = true;
  while (!L.done()) {
    const Line& l = L.next();
    Vec3d p;
    // A header line of names ("x,y,z") is allowed as the first line.
    if (first && !Parse(l.tok[0], p.x)) {
      first = false;
      continue;
    }
    first = false;
    if (l.tok.size() < 3) return L.Error(l.no, "particle {}: expected 3 coordinates, found {}", X.size(), l.tok.size());
    SHARDMESH_RETURN_IF_ERROR(GetXyz(L, l, 0, p, fmt::format("particle {}", X.size())));
    X.push_back(p);
  }
  if (X.empty()) return InvalidArgument("{}: no particles", path);
  return X;
}

}  // namespace shardmesh
