// shardmesh benchmarks: what every bench program does the same way.
#pragma once

#include "core/common/Status.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace shardmesh::bench {

/// The value, or a line "PROGRAM: MESSAGE" on stderr and exit status 1.
template <class T>
T OrDie(StatusOr<T> v, const char* program) {
  if (!v.ok()) {
    fmt::print(stderr, "{}: {}\n", program, std::string(v.status().message()));
    std::exit(1);
  }
  return std::move(v).value();
}

/// SHARDMESH_BENCH_THREADS (default 1, at least 1): the threads a bench gives OpenMP (and TBB).
inline int BenchThreads() {
  const char* th = std::getenv("SHARDMESH_BENCH_THREADS");
  return th ? std::max(1, std::atoi(th)) : 1;
}

}  // namespace shardmesh::bench
