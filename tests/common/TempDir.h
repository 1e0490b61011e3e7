// shardmesh tests: a scratch folder under the system temp directory, made empty on creation
// and removed with everything in it on destruction. `dir / "name"` is a path inside it.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace shardmesh::testing {

struct TempDir {
  std::filesystem::path dir;
  /// name: a prefix; the process id is appended, so parallel test processes do not collide.
  explicit TempDir(const std::string& name) {
    dir = std::filesystem::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
  }
  ~TempDir() { std::filesystem::remove_all(dir); }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string operator/(const std::string& f) const { return (dir / f).string(); }
};

}  // namespace shardmesh::testing
