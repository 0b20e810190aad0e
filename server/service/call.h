// What one request carries through the service, whichever transport brought it: a cancellation
// token with the caller's deadline, the registry of calls in flight that a graceful shutdown drains
// and then cancels, and the transport-neutral compute step over the API layer (api::Fit,
// api::Simulate) that both adapters run on the worker pool.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <unordered_set>

#include "api/alignment_api.h"
#include "api/cost.h"
#include "api/error.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::service {

using Clock = std::chrono::steady_clock;

// Set when the caller cancels, the deadline passes or the server gives up draining; read by the
// Monte Carlo between runs (api::SimulateControl.cancel) and by a Fit between blocks of samples
// (api::FitControl.stop_requested).
class CallToken {
 public:
  explicit CallToken(Clock::time_point deadline = Clock::time_point::max()) : deadline_(deadline) {}

  void Cancel() { cancelled_.store(true); }
  // The server gives up on the call at the end of its drain: it answers UNAVAILABLE.
  void CancelForShutdown() {
    shut_down_.store(true);
    Cancel();
  }
  bool cancelled() const { return cancelled_.load(); }
  bool shut_down() const { return shut_down_.load(); }
  bool expired() const { return Clock::now() >= deadline_; }
  // Cancels once the deadline has passed; true when the call should stop.
  bool CheckDeadline() {
    if (!cancelled() && expired()) Cancel();
    return cancelled();
  }
  const std::atomic<bool>* flag() const { return &cancelled_; }
  Clock::time_point deadline() const { return deadline_; }

  // A call is answered once: by its worker with the result, or by the drain when it gives up on
  // work that has not stopped when cancelled (a Monte Carlo run still running), with UNAVAILABLE.
  // Whoever claims it answers.
  bool ClaimAnswer() { return !answered_.exchange(true); }
  // The transport's UNAVAILABLE answer, set before the call is queued.
  void SetAbandon(std::function<void()> answer) {
    std::lock_guard lock(abandon_mutex_);
    abandon_ = std::move(answer);
  }
  // From the worker: the request's bytes are no longer read, so the call may be answered (and
  // its buffers freed) while the work goes on.
  void MarkDecoded() { decoded_.store(true); }
  // The UNAVAILABLE answer to send when the call is decoded and not answered yet; claims it.
  std::function<void()> TakeAbandon() {
    std::lock_guard lock(abandon_mutex_);
    if (!abandon_ || !decoded_.load() || !ClaimAnswer()) return nullptr;
    return std::move(abandon_);
  }

 private:
  std::atomic<bool> cancelled_{false};
  std::atomic<bool> shut_down_{false};
  std::atomic<bool> answered_{false};
  std::atomic<bool> decoded_{false};
  const Clock::time_point deadline_;
  std::mutex abandon_mutex_;
  std::function<void()> abandon_;
};

// The calls in flight. A token unregisters itself when its last owner lets go of it, so a call is
// in flight from Begin until the transport has finished with it (response handed over).
class InFlight {
 public:
  InFlight() = default;
  InFlight(const InFlight&) = delete;
  InFlight& operator=(const InFlight&) = delete;

  std::shared_ptr<CallToken> Begin(Clock::time_point deadline = Clock::time_point::max());
  // True when none is left by `until`.
  bool WaitIdle(Clock::time_point until);
  void CancelAll();  // CancelForShutdown on every call
  // Answers UNAVAILABLE every call whose work still runs after its cancel (TakeAbandon);
  // how many.
  int AbandonRunning();
  std::size_t count() const;

 private:
  void End(CallToken* token);

  mutable std::mutex mutex_;
  std::condition_variable idle_;
  std::unordered_set<CallToken*> calls_;
};

// What a call did, for the request log and the metrics.
struct CallReport {
  int stages = 0;  // how many of decode, compute, encode ran (in that order)
  double decode_s = 0.0;
  double compute_s = 0.0;
  double encode_s = 0.0;
  std::int64_t samples = 0;      // Fit: samples fitted
  std::int64_t evaluations = 0;  // Fit: objective evaluations
  std::int64_t runs = 0;         // Simulate: Monte Carlo runs asked for
  std::size_t request_bytes = 0;
  std::size_t response_bytes = 0;
  api::RequestCost cost;  // the estimate the caps were checked against
};

struct ComputeOptions {
  api::Limits limits;
  int simulate_threads = 1;  // per Simulate call; the pool is what bounds the concurrency
};

// The error for a call stopped by its token: DEADLINE_EXCEEDED once the deadline has passed,
// UNAVAILABLE when the drain gave up on it, CANCELLED otherwise.
api::Error Stopped(const CallToken& token);

// RESOURCE_EXHAUSTED: the worker pool's queue is full (429 over HTTP).
api::Error ServerBusy(int workers, std::size_t queued);
// How long a caller refused by a full queue is asked to wait (Retry-After,
// grpc-retry-pushback-ms).
inline constexpr int kQueueFullRetryAfterMs = 1000;
// UNAVAILABLE: the server takes no new calls (starting up or draining; 503 over HTTP).
api::Error ShuttingDown();

// api::Fit / api::Simulate under the token: refused if it is already set or the request's
// estimated cost is over options.limits' caps, stopped when it is set meanwhile, and
// DEADLINE_EXCEEDED if the deadline passed before the work finished. A result finished while the
// drain cancelled the call is still delivered.
api::Result<v1::FitResponse> ComputeFit(const v1::FitRequest& request, CallToken& token,
                                        const ComputeOptions& options, CallReport* report);
api::Result<v1::SimulateResponse> ComputeSimulate(const v1::SimulateRequest& request,
                                                  CallToken& token, const ComputeOptions& options,
                                                  CallReport* report);

// Seconds since `start`.
inline double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

}  // namespace radalign::service
