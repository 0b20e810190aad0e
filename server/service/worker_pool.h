// A fixed set of threads for the service's CPU-bound work (decode, compute, encode), shared by the
// gRPC and HTTP adapters so that neither transport's I/O threads ever run a fit. The queue is
// bounded: when it is full, TrySubmit refuses and the adapter answers RESOURCE_EXHAUSTED at once
// instead of letting latency grow without bound.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace radalign::service {

class WorkerPool {
 public:
  // threads <= 0: one per core.
  WorkerPool(int threads, std::size_t max_queued);
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  ~WorkerPool();  // Shutdown()

  // False when max_queued tasks are already waiting, or after Shutdown.
  bool TrySubmit(std::function<void()> task);

  // Runs what is queued, then joins the threads. Idempotent.
  void Shutdown();

  int threads() const { return static_cast<int>(threads_.size()); }
  std::size_t max_queued() const { return max_queued_; }
  std::size_t queued() const;

 private:
  void Loop();

  const std::size_t max_queued_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> queue_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace radalign::service
