// shardmesh: storage for the large arrays that grow with a session's surface.
//
// A surface grows by tens of thousands of vertices a frame while a fragment breaks up, and
// every new 4 KiB page of its arrays costs a page fault on first touch (about 13 us each on
// the 2-core VM of docs/results.md: a growing frame spent half its time there). Blocks of
// kHugeMinBytes or more are therefore mapped on 2 MiB boundaries and advised for transparent
// huge pages (Linux madvise MADV_HUGEPAGE; honoured where
// /sys/kernel/mm/transparent_hugepage/enabled is "madvise" or "always"), so they fault once
// per 2 MiB. A block is rounded up to whole 2 MiB pages, so only large arrays use this.
// Smaller blocks, and every block off Linux, come from operator new.
//
//   HugeVector<float> v;  // a std::vector whose large blocks are huge-page backed
#pragma once

#include <cstddef>
#include <cstdint>
#include <new>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace shardmesh {

constexpr size_t kHugePageBytes = size_t(2) << 20;
constexpr size_t kHugeMinBytes = size_t(256) << 10;

/// `bytes` of storage: huge-page backed from kHugeMinBytes on (Linux), else operator new.
inline void* AllocateHuge(size_t bytes) {
#if defined(__linux__)
  if (bytes >= kHugeMinBytes) {
    const size_t size = (bytes + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
    // Over-map by one page and trim, so the block starts on a 2 MiB boundary.
    void* map = mmap(nullptr, size + kHugePageBytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (map == MAP_FAILED) throw std::bad_alloc();
    const uintptr_t base = reinterpret_cast<uintptr_t>(map);
    const uintptr_t start = (base + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
    if (start > base) munmap(map, start - base);
    if (base + kHugePageBytes > start) munmap(reinterpret_cast<void*>(start + size), base + kHugePageBytes - start);
    void* p = reinterpret_cast<void*>(start);
    madvise(p, size, MADV_HUGEPAGE);  // advice only: where it is refused the block keeps 4 KiB pages
    return p;
  }
#endif
  return ::operator new(bytes);
}

/// Frees AllocateHuge(bytes)'s block (the same `bytes`).
inline void FreeHuge(void* p, size_t bytes) noexcept {
#if defined(__linux__)
  if (bytes >= kHugeMinBytes) {
    munmap(p, (bytes + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes);
    return;
  }
#endif
  ::operator delete(p);
}

/// A std allocator over AllocateHuge/FreeHuge (stateless: all instances are equal).
template <class T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() noexcept = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) noexcept {}
  T* allocate(size_t n) {
    if (n > size_t(-1) / sizeof(T)) throw std::bad_alloc();
    return static_cast<T*>(AllocateHuge(n * sizeof(T)));
  }
  void deallocate(T* p, size_t n) noexcept { FreeHuge(p, n * sizeof(T)); }
  template <class U>
  bool operator==(const HugePageAllocator<U>&) const noexcept { return true; }
  template <class U>
  bool operator!=(const HugePageAllocator<U>&) const noexcept { return false; }
};

template <class T>
using HugeVector = std::vector<T, HugePageAllocator<T>>;

}  // namespace shardmesh
