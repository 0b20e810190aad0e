// A fixed set of threads for the service's CPU-bound work (decode, compute, encode), shared by the
// gRPC and HTTP adapters so that neither transport's I/O threads ever run a fit. The queue is
// bounded: when it is full, TrySubmit refuses and the adapter answers RESOURCE_EXHAUSTED at once
// instead of letting latency grow without bound. Studies (Simulate) run on at most
// threads - fit_reserved workers at once, and wait in at most that share of the queue, so that long
// studies can lock fits out of neither; a task whose caller has gone is not counted in the queue
// and runs first (it ends at once).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace radalign::service {

enum class Lane { kFit, kStudy };

// The cores in this process's affinity mask (taskset, a container's cpuset), which
// hardware_concurrency does not see; at least one.
int UsableCores();

class WorkerPool {
 public:
  // threads <= 0: one per core this process may run on (UsableCores). fit_reserved < 0: a quarter
  // of the threads, at least one when there are two or more; it is held below the thread count.
  WorkerPool(int threads, std::size_t max_queued, int fit_reserved = 0);
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  ~WorkerPool();  // Shutdown()

  // False when max_queued tasks whose callers wait are already queued (for a study: when
  // max_queued_studies studies are), or after Shutdown. `cancelled`, when given, is the caller's
  // flag; it must outlive the task.
  bool TrySubmit(std::function<void()> task, Lane lane = Lane::kFit,
                 const std::atomic<bool>* cancelled = nullptr);

  // A caller has gone: a free worker takes its task now (it ends at once and frees what the call
  // holds, its admission charge among them), even when that task waits for a study lane.
  void Wake() { wake_.notify_all(); }

  // Runs what is queued, then joins the threads. Idempotent.
  void Shutdown();
  // The same, but gives up at `until` when a task is still running (a study's run that outlives
  // its cancel), and returns false: the threads still run, to be joined by Shutdown() (or the
  // destructor), or left to the process's exit.
  bool Shutdown(std::chrono::steady_clock::time_point until);

  int threads() const { return threads_count_; }
  int study_threads() const { return threads_count_ - fit_reserved_; }
  std::size_t max_queued() const { return max_queued_; }
  // The study lanes' share of max_queued, at least one.
  std::size_t max_queued_studies() const;
  std::size_t queued() const;

 private:
  struct Task {
    std::function<void()> run;
    Lane lane;
    const std::atomic<bool>* cancelled;
    bool gone() const { return cancelled != nullptr && cancelled->load(); }
  };
  void Loop();
  // The next task a free worker may take, or queue_.end(); under the mutex.
  std::deque<Task>::iterator Next();

  const std::size_t max_queued_;
  int threads_count_ = 0;
  int fit_reserved_ = 0;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable idle_;
  std::deque<Task> queue_;
  int running_ = 0;
  int running_studies_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace radalign::service
