// Writing small LAMMPS `dump custom` files for tests: rows shuffled, columns in a given
// order, values printed with 17 significant digits (they parse back to the same doubles).
#pragma once

#include "core/common/Vec.h"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <numeric>
#include <random>
#include <string>
#include <vector>

namespace shardmesh::testing {

struct DumpFrame {
  int64_t timestep = 0;
  std::vector<Vec3d> x;  ///< in particle order (ids[i] is particle i's id)
};

/// Appends the frames to `out` as LAMMPS text. Columns among id, type, x, y, z, vx (others
/// get 0); every frame's rows are shuffled with `seed`.
inline std::string DumpText(const std::vector<DumpFrame>& frames, const std::vector<int64_t>& ids,
                            const std::vector<std::string>& columns, uint32_t seed) {
  std::mt19937 rng(seed);
  std::string s;
  char buf[128];
  for (const DumpFrame& f : frames) {
    s += "ITEM: TIMESTEP\n" + std::to_string(f.timestep) + "\nITEM: NUMBER OF ATOMS\n" +
         std::to_string(f.x.size()) + "\nITEM: BOX BOUNDS pp pp pp\n-10 10\n-10 10\n-10 10\nITEM: ATOMS";
    for (const auto& c : columns) s += " " + c;
    s += "\n";
    std::vector<size_t> order(f.x.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::shuffle(order.begin(), order.end(), rng);
    for (size_t i : order) {
      for (size_t c = 0; c < columns.size(); ++c) {
        const std::string& n = columns[c];
        if (n == "id") std::snprintf(buf, sizeof buf, "%lld", (long long)ids[i]);
        else if (n == "x" || n == "xu") std::snprintf(buf, sizeof buf, "%.17g", f.x[i].x);
        else if (n == "y" || n == "yu") std::snprintf(buf, sizeof buf, "%.17g", f.x[i].y);
        else if (n == "z" || n == "zu") std::snprintf(buf, sizeof buf, "%.17g", f.x[i].z);
        else if (n == "type") std::snprintf(buf, sizeof buf, "1");
        else std::snprintf(buf, sizeof buf, "0.25");
        s += (c ? " " : "") + std::string(buf);
      }
      s += "\n";
    }
  }
  return s;
}

inline void WriteText(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

}  // namespace shardmesh::testing
