// shardmesh fuzz targets: what they share (docs/testing.md, "Fuzzing").
//
// Readers that open a path get the fuzz input written to a file in a folder of the process's
// own under $TMPDIR (removed at exit); a NUL byte, which no text format here holds, splits an
// input into the several files some readers take (a TetGen .node and .ele, dump files).
#pragma once

#include "core/common/Status.h"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <string_view>
#include <unistd.h>
#include <vector>

namespace shardmesh::fuzz {

inline const std::string& TempDir() {
  // On the heap, never destroyed: the exit handler that removes the folder runs after the
  // destructors of function-local statics made before it was registered.
  static const std::string* dir = [] {
    const char* t = std::getenv("TMPDIR");
    std::string tmpl = std::string(t && *t ? t : "/tmp") + "/shardmesh-fuzz-XXXXXX";
    if (!mkdtemp(tmpl.data())) {
      std::perror("mkdtemp");
      std::abort();
    }
    auto* d = new std::string(tmpl);
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(*dir, ec);
    });
    return d;
  }();
  return *dir;
}

/// Writes `bytes` to TempDir()/name (replacing it) and returns the path.
inline std::string WriteTemp(const std::string& name, std::string_view bytes) {
  const std::string path = TempDir() + "/" + name;
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) {
    std::perror(path.c_str());
    std::abort();
  }
  if (!bytes.empty() && std::fwrite(bytes.data(), 1, bytes.size(), f) != bytes.size()) std::abort();
  std::fclose(f);
  return path;
}

/// The input split at NUL bytes into at most `max_parts` parts (the last one keeps the rest).
inline std::vector<std::string_view> SplitNul(const uint8_t* data, size_t size, size_t max_parts) {
  std::string_view s(reinterpret_cast<const char*>(data), size);
  std::vector<std::string_view> parts;
  while (parts.size() + 1 < max_parts) {
    const size_t z = s.find('\0');
    if (z == std::string_view::npos) break;
    parts.push_back(s.substr(0, z));
    s.remove_prefix(z + 1);
  }
  parts.push_back(s);
  return parts;
}

/// With SHARDMESH_FUZZ_VERBOSE set, prints what a decoder said (to see why an input is
/// refused when replaying it: SHARDMESH_FUZZ_VERBOSE=1 build-fuzz/fuzz/X_fuzz FILE).
inline void Say(const char* what, const Status& s) {
  static const bool verbose = std::getenv("SHARDMESH_FUZZ_VERBOSE") != nullptr;
  if (verbose) std::fprintf(stderr, "%s: %s\n", what, s.ok() ? "OK" : s.ToString().c_str());
}

inline std::string_view AsText(const uint8_t* data, size_t size) {
  return std::string_view(reinterpret_cast<const char*>(data), size);
}

}  // namespace shardmesh::fuzz
