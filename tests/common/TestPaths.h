// shardmesh tests: where the source tree and the sample meshes are. Each is the environment
// variable if set (SHARDMESH_SOURCE_DIR, SHARDMESH_ASSETS; CTest sets the second), else the
// build's path (shardmesh_test's compile definitions, cmake/ShardmeshHelpers.cmake), so a test
// program run by hand from anywhere finds them too.
#pragma once

#include <cstdlib>
#include <string>

namespace shardmesh::testing {

inline std::string TestSourceDir() {
  const char* s = std::getenv("SHARDMESH_SOURCE_DIR");
  return s ? s : SHARDMESH_TEST_SOURCE_DIR;
}

/// Path of a sample mesh extracted at configure time, e.g. TestAsset("armadillo.off").
inline std::string TestAsset(const std::string& name) {
  const char* dir = std::getenv("SHARDMESH_ASSETS");
  return std::string(dir ? dir : SHARDMESH_TEST_ASSETS_DIR) + "/" + name;
}

}  // namespace shardmesh::testing
