// Helpers of the case-table tests, written independently of core/cases' internals: a test that
// reused the table's own mapping code could not catch its mistakes.
#pragma once

#include "core/cases/CaseTable.h"
#include "core/mesh/RestMesh.h"

#include <algorithm>
#include <array>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace shardmesh::test {

inline int TetEdge(int a, int b) {
  for (int k = 0; k < 6; ++k)
    if ((kTetEdgeVerts[k][0] == a && kTetEdgeVerts[k][1] == b) ||
        (kTetEdgeVerts[k][0] == b && kTetEdgeVerts[k][1] == a))
      return k;
  return -1;
}

/// The case of a broken-edge graph, from graph invariants alone.
inline std::string ClassifyPattern(int m) {
  int n = 0, deg[4] = {};
  std::vector<std::array<int, 2>> edges, intact;
  for (int k = 0; k < 6; ++k) {
    const std::array<int, 2> e = {kTetEdgeVerts[k][0], kTetEdgeVerts[k][1]};
    if (m >> k & 1) {
      ++n, ++deg[e[0]], ++deg[e[1]];
      edges.push_back(e);
    } else {
      intact.push_back(e);
    }
  }
  auto share = [](std::array<int, 2> a, std::array<int, 2> b) {
    return a[0] == b[0] || a[0] == b[1] || a[1] == b[0] || a[1] == b[1];
  };
  switch (n) {
    case 0: return "0";
    case 1: return "1";
    case 2: return share(edges[0], edges[1]) ? "2a" : "2b";
    case 3: {
      int touched = 0, max_deg = 0;
      for (int v = 0; v < 4; ++v) touched += deg[v] > 0, max_deg = std::max(max_deg, deg[v]);
      if (touched == 3) return "3a";
      return max_deg == 3 ? "3b" : "3c";
    }
    case 4: return share(intact[0], intact[1]) ? "4a" : "4b";
    case 5: return "5";
    default: return "6";
  }
}

/// Components of the intact edges, numbered by lowest vertex.
inline std::array<int, 4> PiecesOf(int m, int* count) {
  std::array<int, 4> piece = {-1, -1, -1, -1};
  int n = 0;
  for (int s = 0; s < 4; ++s) {
    if (piece[s] >= 0) continue;
    std::vector<int> stack = {s};
    piece[s] = n;
    while (!stack.empty()) {
      const int v = stack.back();
      stack.pop_back();
      for (int w = 0; w < 4; ++w)
        if (w != v && piece[w] < 0 && !(m >> TetEdge(v, w) & 1)) piece[w] = n, stack.push_back(w);
    }
    ++n;
  }
  *count = n;
  return piece;
}

/// A vertex identity (rest point, owner) as a comparable key.
inline std::array<int, 3> Id(LocalPoint p) { return {int(p.kind), p.index, p.owner}; }

/// Face triangles of tet face `face` in tet-local terms, with the corners' global ids `gid`
/// (indexed by local vertex). Converted here, not by the library.
inline std::vector<LocalTri> FaceTris(int pattern, int face, const int64_t gid[4], F3Set set) {
  const int* c = kFaceCorners[face];
  int broken = 0;
  for (int i = 0; i < 3; ++i) broken |= (pattern >> TetEdge(c[i], c[(i + 1) % 3]) & 1) << i;
  const int64_t g[3] = {gid[c[0]], gid[c[1]], gid[c[2]]};
  FaceTri ft[kMaxFaceTris];
  const int n = FaceTriangles(broken, g, set, ft);
  std::vector<LocalTri> out;
  for (int t = 0; t < n; ++t) {
    LocalTri lt{};
    lt.face = int8_t(face);
    for (int i = 0; i < 3; ++i) {
      const FacePoint p = ft[t].v[i];
      const uint8_t owner = uint8_t(c[p.owner]);
      if (p.kind == PointKind::Vertex) lt.v[i] = {PointKind::Vertex, uint8_t(c[p.index]), owner};
      else if (p.kind == PointKind::EdgeCut)
        lt.v[i] = {PointKind::EdgeCut, uint8_t(TetEdge(c[p.index], c[(p.index + 1) % 3])), owner};
      else lt.v[i] = {PointKind::FaceCut, uint8_t(face), owner};
    }
    out.push_back(lt);
  }
  return out;
}

inline std::vector<LocalTri> Interior(int pattern, F3Set set) {
  LocalTri buf[kMaxInteriorTris];
  const int n = InteriorTriangles(pattern, set, buf);
  return std::vector<LocalTri>(buf, buf + (n > 0 ? n : 0));
}

/// All four faces (as if boundary) plus the interior triangles.
inline std::vector<LocalTri> Everything(int pattern, F3Set set, const int64_t gid[4]) {
  std::vector<LocalTri> all;
  for (int f = 0; f < 4; ++f) {
    const auto ft = FaceTris(pattern, f, gid, set);
    all.insert(all.end(), ft.begin(), ft.end());
  }
  const auto in = Interior(pattern, set);
  all.insert(all.end(), in.begin(), in.end());
  return all;
}

using IdEdge = std::pair<std::array<int, 3>, std::array<int, 3>>;

/// Directed-edge counts of a triangle set on vertex identities.
inline std::map<IdEdge, int> DirectedEdges(const std::vector<LocalTri>& tris) {
  std::map<IdEdge, int> count;
  for (const LocalTri& t : tris)
    for (int i = 0; i < 3; ++i) ++count[{Id(t.v[i]), Id(t.v[(i + 1) % 3])}];
  return count;
}

/// Empty when closed: every directed edge (u, v) is matched by as many (v, u). Else the first
/// unmatched edge, named.
inline std::string ClosureDefect(const std::vector<LocalTri>& tris) {
  const auto count = DirectedEdges(tris);
  for (const auto& [e, n] : count) {
    auto it = count.find({e.second, e.first});
    const int back = it == count.end() ? 0 : it->second;
    if (back != n) {
      auto name = [](std::array<int, 3> id) {
        return "(kind " + std::to_string(id[0]) + " index " + std::to_string(id[1]) + " @" +
               std::to_string(id[2]) + ")";
      };
      return name(e.first) + "->" + name(e.second) + " x" + std::to_string(n) + " but back x" +
             std::to_string(back);
    }
  }
  return {};
}

/// Rest position of a local point with default cut-points, computed here.
inline Vec3d RestPoint(LocalPoint p, const std::array<Vec3d, 4>& X) {
  switch (p.kind) {
    case PointKind::Vertex: return X[p.index];
    case PointKind::EdgeCut:
      return 0.5 * (X[kTetEdgeVerts[p.index][0]] + X[kTetEdgeVerts[p.index][1]]);
    case PointKind::FaceCut: {
      const int* c = kFaceCorners[p.index];
      return (1.0 / 3.0) * (X[c[0]] + X[c[1]] + X[c[2]]);
    }
    case PointKind::TetInterior: {
      double b[4];
      InteriorPointBary(p.index, b);
      return b[0] * X[0] + b[1] * X[1] + b[2] * X[2] + b[3] * X[3];
    }
  }
  return {0, 0, 0};
}

/// The 24 orders of global ids: gid[v] for each local vertex v.
inline std::vector<std::array<int64_t, 4>> AllGidOrders() {
  std::vector<std::array<int64_t, 4>> out;
  std::array<int64_t, 4> g = {10, 27, 31, 1000};
  std::sort(g.begin(), g.end());
  do out.push_back(g);
  while (std::next_permutation(g.begin(), g.end()));
  return out;
}

}  // namespace shardmesh::test
