// shardmesh: the server's own worker threads. Extraction never runs on gRPC's threads: a
// reactor hands each frame to its session's Strand, which runs the session's jobs one at a
// time, in order, on the shared WorkerPool (sessions run in parallel with each other). A
// strand gives its worker back after each job, so the sessions take turns.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace shardmesh::server {

class WorkerPool {
 public:
  explicit WorkerPool(int threads);
  ~WorkerPool();  ///< runs what is queued, then joins
  void Post(std::function<void()> fn);
  int threads() const { return int(threads_.size()); }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> q_;
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

/// Serial execution on a pool: jobs posted to one strand never overlap and run in order.
class Strand {
 public:
  explicit Strand(WorkerPool* pool) : pool_(pool) {}
  void Post(std::function<void()> fn);

 private:
  void Drain();
  WorkerPool* pool_;
  std::mutex mu_;
  std::deque<std::function<void()>> q_;
  bool running_ = false;
};

}  // namespace shardmesh::server
