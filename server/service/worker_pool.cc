#include "service/worker_pool.h"

#include <sched.h>

#include <algorithm>
#include <utility>

namespace radalign::service {

int UsableCores() {
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof set, &set) == 0) return std::max(1, CPU_COUNT(&set));
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

WorkerPool::WorkerPool(int threads, std::size_t max_queued, int fit_reserved)
    : max_queued_(max_queued) {
  if (threads <= 0) threads = UsableCores();
  if (fit_reserved < 0) fit_reserved = threads >= 2 ? std::max(1, threads / 4) : 0;
  threads_count_ = threads;
  fit_reserved_ = std::min(fit_reserved, threads - 1);
  threads_.reserve(static_cast<std::size_t>(threads));
  for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Loop(); });
}

WorkerPool::~WorkerPool() { Shutdown(); }

bool WorkerPool::TrySubmit(std::function<void()> task, Lane lane,
                           const std::atomic<bool>* cancelled) {
  {
    std::lock_guard lock(mutex_);
    if (stopping_) return false;
    std::size_t waiting = 0, waiting_studies = 0;
    for (const Task& t : queue_) {
      if (t.gone()) continue;
      ++waiting;
      if (t.lane == Lane::kStudy) ++waiting_studies;
    }
    if (waiting >= max_queued_) return false;
    if (lane == Lane::kStudy && waiting_studies >= max_queued_studies()) return false;
    queue_.push_back({std::move(task), lane, cancelled});
  }
  wake_.notify_all();
  return true;
}

void WorkerPool::Shutdown() { Shutdown(std::chrono::steady_clock::time_point::max()); }

bool WorkerPool::Shutdown(std::chrono::steady_clock::time_point until) {
  {
    std::unique_lock lock(mutex_);
    if (stopping_ && threads_.empty()) return true;
    stopping_ = true;
    wake_.notify_all();
    const bool idle =
        idle_.wait_until(lock, until, [this] { return queue_.empty() && running_ == 0; });
    if (!idle) return false;  // the threads stay joinable: Shutdown() or the process's exit
  }
  for (auto& thread : threads_) {
    if (thread.joinable()) thread.join();
  }
  std::lock_guard lock(mutex_);
  threads_.clear();
  return true;
}

std::size_t WorkerPool::max_queued_studies() const {
  const auto share = max_queued_ * static_cast<std::size_t>(study_threads()) /
                     static_cast<std::size_t>(threads_count_);
  return std::max<std::size_t>(1, share);
}

std::size_t WorkerPool::queued() const {
  std::lock_guard lock(mutex_);
  return queue_.size();
}

std::deque<WorkerPool::Task>::iterator WorkerPool::Next() {
  const auto gone =
      std::find_if(queue_.begin(), queue_.end(), [](const Task& t) { return t.gone(); });
  if (gone != queue_.end()) return gone;
  const bool study_free = running_studies_ < study_threads();
  return std::find_if(queue_.begin(), queue_.end(),
                      [&](const Task& t) { return t.lane == Lane::kFit || study_free; });
}

void WorkerPool::Loop() {
  std::unique_lock lock(mutex_);
  for (;;) {
    auto next = queue_.end();
    wake_.wait(lock, [&] {
      next = Next();
      return next != queue_.end() || (stopping_ && queue_.empty());
    });
    if (next == queue_.end()) return;  // stopping and drained
    Task task = std::move(*next);
    queue_.erase(next);
    const bool study = task.lane == Lane::kStudy;
    ++running_;
    if (study) ++running_studies_;
    lock.unlock();
    task.run();
    task.run = nullptr;  // what the task holds goes before the pool counts it done
    lock.lock();
    --running_;
    if (study) --running_studies_;
    wake_.notify_all();  // a study lane may be free again
    if (queue_.empty() && running_ == 0) idle_.notify_all();
  }
}

}  // namespace radalign::service
