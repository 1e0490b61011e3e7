// shardmesh: CPU time of the whole process (every thread), for benchmarks that run on a
// loaded machine, where wall clock also counts the time other processes held the cores.
#pragma once

#include <sys/resource.h>

#include <cstdint>
#include <ctime>

namespace shardmesh {

/// CPU time used so far by all threads of this process, milliseconds (CLOCK_PROCESS_CPUTIME_ID).
inline double ProcessCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) * 1e3 + double(t.tv_nsec) * 1e-6;
}

/// Minor page faults taken so far by this process (getrusage): first touches of fresh pages,
/// which on some virtual machines cost microseconds each (docs/performance.md).
inline int64_t ProcessMinorFaults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return int64_t(u.ru_minflt);
}

}  // namespace shardmesh
