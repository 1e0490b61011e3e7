// shardmesh: CPU time of the whole process (every thread), for benchmarks that run on a
// loaded machine, where wall clock also counts the time other processes held the cores; and
// the heap policy under which a benchmark process times its steps.
#pragma once

#include <malloc.h>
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
/// which on some virtual machines cost microseconds each (docs/results.md).
inline int64_t ProcessMinorFaults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return int64_t(u.ru_minflt);
}

/// Keeps the memory this process frees mapped, for reuse (glibc: the heap is never trimmed,
/// and blocks below 32 MiB come from the heap, not from an mmap of their own that free()
/// unmaps). A process that times several libraries in turn, with metrics between them (the
/// `eval` runs, core/metrics/Evaluate.h), would otherwise time each step right after the
/// kernel unmapped what the step before freed; on some virtual machines that makes the next
/// few milliseconds of memory accesses markedly slower, which a short frame pays in full and a
/// long one hardly (docs/results.md). The process's footprint stays at its high-water mark.
inline void KeepFreedMemoryMapped() {
#ifdef __GLIBC__
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, -1);
#endif
}

}  // namespace shardmesh
