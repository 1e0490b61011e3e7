// Shared helpers of the surface-writer tests: a hand-built Surface, a temporary folder, file
// reading and little-endian decoding.
#pragma once

#include "core/extract/Surface.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <unistd.h>

namespace shardmesh::testing_writers {

// Four vertices, two triangles: triangle 0 (0, 1, 2) is a boundary one, triangle 1 (1, 3, 2) an
// interior one. Values are distinct everywhere so that a swapped field shows.
inline Surface TwoTriangles() {
  Surface s;
  s.frame = 42;
  s.topology_version = 7;
  s.positions = {0.0f, 0.0f, 0.0f, 1.0f, 0.0f, 0.0f, 0.0f, 1.0f, 0.0f, 1.5f, 1.25f, -2.0f};
  s.normals = {0.0f, 0.0f, 1.0f, 0.0f, 0.0f, 1.0f, 0.6f, 0.0f, 0.8f, 0.0f, -1.0f, 0.0f};
  s.rest = {0.1f, 0.2f, 0.3f, 1.1f, 0.2f, 0.3f, 0.1f, 1.2f, 0.3f, 1.6f, 1.45f, -1.7f};
  s.owner = {5, 9, 11, 3};
  s.piece = {0, 2, 2, 1};
  s.indices = {0, 1, 2, 1, 3, 2};
  s.interior = {0, 1};
  return s;
}

// A fresh empty folder under the system temp dir, removed with the object.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = (std::filesystem::temp_directory_path() /
             ("shardmesh_writers_" + std::to_string(::getpid()) + "_" + info->test_suite_name() + "_" + info->name()))
                .string();
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }
  std::string operator/(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

inline std::string ReadFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Reads a T at byte `at` of `bytes` (little-endian host, as the writers assume).
template <class T>
T ReadAt(const std::string& bytes, size_t at) {
  T v;
  EXPECT_LE(at + sizeof(T), bytes.size());
  if (at + sizeof(T) > bytes.size()) return T();
  std::memcpy(&v, bytes.data() + at, sizeof(T));
  return v;
}

}  // namespace shardmesh::testing_writers
