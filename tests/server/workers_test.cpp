// The server's worker pool and strands (server/Workers.h): a strand's jobs run in order and
// never overlap, and sessions take turns: a strand with jobs always queued does not keep a
// worker from the others.
#include "server/Workers.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

namespace shardmesh::server {
namespace {

TEST(Strand, JobsRunInOrderAndNeverOverlap) {
  WorkerPool pool(4);
  Strand s(&pool);
  std::mutex mu;
  std::condition_variable cv;
  std::vector<int> order;
  std::atomic<int> inside{0}, overlaps{0};
  for (int k = 0; k < 200; ++k)
    s.Post([&, k] {
      if (inside.fetch_add(1) != 0) ++overlaps;
      std::this_thread::sleep_for(std::chrono::microseconds(50));
      inside.fetch_sub(1);
      std::lock_guard<std::mutex> l(mu);
      order.push_back(k);
      cv.notify_all();
    });
  std::unique_lock<std::mutex> l(mu);
  cv.wait(l, [&] { return order.size() == 200; });
  EXPECT_EQ(overlaps.load(), 0);
  for (int k = 0; k < 200; ++k) EXPECT_EQ(order[size_t(k)], k);
}

// One worker; strand A has 50 jobs queued, strand B posts one while A's first runs: B's job runs
// second, not after all of A's.
TEST(Strand, StrandsTakeTurnsOnThePool) {
  WorkerPool pool(1);
  Strand a(&pool), b(&pool);
  std::mutex mu;
  std::condition_variable cv;
  std::vector<char> order;
  bool first_started = false;
  auto job = [&](char who) {
    std::lock_guard<std::mutex> l(mu);
    order.push_back(who);
    cv.notify_all();
  };
  a.Post([&] {
    {
      std::unique_lock<std::mutex> l(mu);
      first_started = true;
      cv.notify_all();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));  // B posts meanwhile
    job('a');
  });
  for (int k = 1; k < 50; ++k) a.Post([&] { job('a'); });
  {
    std::unique_lock<std::mutex> l(mu);
    cv.wait(l, [&] { return first_started; });
  }
  b.Post([&] { job('b'); });
  std::unique_lock<std::mutex> l(mu);
  cv.wait(l, [&] { return order.size() == 51; });
  const size_t at = size_t(std::find(order.begin(), order.end(), 'b') - order.begin());
  EXPECT_EQ(at, 1u) << "B's job waited for " << at << " of A's";
}

}  // namespace
}  // namespace shardmesh::server
