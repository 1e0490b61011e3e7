#include "server/Workers.h"

namespace shardmesh::server {

WorkerPool::WorkerPool(int threads) {
  if (threads < 1) threads = 1;
  for (int i = 0; i < threads; ++i)
    threads_.emplace_back([this] {
      for (;;) {
        std::function<void()> fn;
        {
          std::unique_lock<std::mutex> l(mu_);
          cv_.wait(l, [&] { return stop_ || !q_.empty(); });
          if (q_.empty()) return;
          fn = std::move(q_.front());
          q_.pop_front();
        }
        fn();
      }
    });
}

WorkerPool::~WorkerPool() {
  {
    std::lock_guard<std::mutex> l(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
}

void WorkerPool::Post(std::function<void()> fn) {
  {
    std::lock_guard<std::mutex> l(mu_);
    q_.push_back(std::move(fn));
  }
  cv_.notify_one();
}

void Strand::Post(std::function<void()> fn) {
  bool start = false;
  {
    std::lock_guard<std::mutex> l(mu_);
    q_.push_back(std::move(fn));
    if (!running_) running_ = start = true;
  }
  if (start) pool_->Post([this] { Drain(); });
}

void Strand::Drain() {
  // One job, then the strand goes to the back of the pool's queue again while it has more: a
  // session with frames always queued must not keep a worker from the other sessions. The
  // queued jobs hold references to the strand's owner, so it lives until the next Drain; the
  // finished job (which may hold the last one) is destroyed only after the strand's own state
  // was last touched.
  std::function<void()> fn;
  {
    std::lock_guard<std::mutex> l(mu_);
    fn = std::move(q_.front());
    q_.pop_front();
  }
  fn();
  std::function<void()> done = std::move(fn);
  bool more = false;
  {
    std::lock_guard<std::mutex> l(mu_);
    more = !q_.empty();
    if (!more) running_ = false;
  }
  if (more) pool_->Post([this] { Drain(); });
}

}  // namespace shardmesh::server
