// shardmesh fuzz targets: a small rest mesh, a cube of 3 x 3 x 3 particles (spacing 0.1) cut
// into 8 cubes of 6 tets around their diagonals: 27 particles, 48 tets.
#pragma once

#include "core/mesh/RestMesh.h"

#include <cstdio>
#include <cstdlib>

namespace shardmesh::fuzz {

inline void CubeArrays(std::vector<Vec3d>* X, std::vector<Tet>* tets) {
  auto id = [](int x, int y, int z) { return int32_t(x + 3 * y + 9 * z); };
  X->clear();
  tets->clear();
  for (int z = 0; z < 3; ++z)
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 3; ++x) X->push_back({0.1 * x, 0.1 * y, 0.1 * z});
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 2; ++x) {
        const int32_t c[8] = {id(x, y, z),     id(x + 1, y, z),     id(x, y + 1, z),     id(x + 1, y + 1, z),
                              id(x, y, z + 1), id(x + 1, y, z + 1), id(x, y + 1, z + 1), id(x + 1, y + 1, z + 1)};
        // The six paths from corner 0 to corner 7 along the cube's edges.
        const int path[6][2] = {{1, 3}, {3, 2}, {2, 6}, {6, 4}, {4, 5}, {5, 1}};
        for (const auto& p : path) tets->push_back({c[0], c[p[0]], c[p[1]], c[7]});
      }
}

inline RestMesh Cube() {
  std::vector<Vec3d> X;
  std::vector<Tet> tets;
  CubeArrays(&X, &tets);
  auto m = FinalizeRestMesh(std::move(X), std::move(tets));
  if (!m.ok()) {
    std::fprintf(stderr, "fuzz::Cube: %s\n", std::string(m.status().message()).c_str());
    std::abort();
  }
  return std::move(*m);
}

}  // namespace shardmesh::fuzz
