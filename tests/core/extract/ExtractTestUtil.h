// Helpers shared by the extraction tests.
#pragma once

#include "core/extract/Extractor.h"
#include "core/scenes/Synthetic.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>

namespace shardmesh::testing {

inline std::unique_ptr<Extractor> MakeExtractor(std::shared_ptr<const RestMesh> m, TransformMethod method,
                                                F3Set set = F3Set::Six) {
  ExtractOptions o;
  o.method = method;
  o.f3 = set;
  o.backend = BackendChoice::Cpu;
  auto ex = Extractor::Create(std::move(m), o);
  EXPECT_TRUE(ex.ok()) << ex.status();
  return std::move(ex).value();
}

inline std::vector<float> RestPositions(const RestMesh& m) {
  std::vector<float> x(3 * m.X.size());
  for (size_t i = 0; i < m.X.size(); ++i)
    for (int k = 0; k < 3; ++k) x[3 * i + k] = float(m.X[i][k]);
  return x;
}

/// Random subset of bonds (each with probability p).
inline std::vector<int32_t> RandomBonds(const RestMesh& m, double p, uint32_t seed) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution b(p);
  std::vector<int32_t> out;
  for (int32_t i = 0; i < m.num_bonds(); ++i)
    if (b(rng)) out.push_back(i);
  return out;
}

/// Particles that keep >= 2 non-collinear intact bonds (their rotation is determined).
inline std::vector<uint8_t> WellDetermined(const RestMesh& m, const std::vector<uint8_t>& bond_broken) {
  std::vector<uint8_t> det(m.X.size(), 0);
  for (int32_t i = 0; i < m.num_particles(); ++i) {
    std::vector<Vec3d> d;
    for (int32_t k = m.bond_adj_offsets[i]; k < m.bond_adj_offsets[i + 1]; ++k)
      if (!bond_broken[m.bond_adj_id[k]]) d.push_back(m.X[m.bond_adj[k]] - m.X[i]);
    for (size_t a = 0; a < d.size() && !det[i]; ++a)
      for (size_t b = a + 1; b < d.size(); ++b)
        if (Norm(Cross(d[a], d[b])) > 1e-3 * Norm(d[a]) * Norm(d[b])) det[i] = 1;
  }
  return det;
}

inline double Dist(const float* a, const Vec3d& b) {
  const double dx = a[0] - b.x, dy = a[1] - b.y, dz = a[2] - b.z;
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

}  // namespace shardmesh::testing
