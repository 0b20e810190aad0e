// Admission by the work in flight (issue 11, "Admission"): every request admitted is charged its
// estimated cost (api::RequestCost: seconds of CPU and bytes of memory) until it has answered,
// and a request that would take the charge past the budget is refused at once, with a hint of
// when to retry. Studies (Simulate) may take only part of the budget, so that the rest is always
// there for fits; the worker pool keeps workers for them the same way (WorkerPool's study lanes).
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "api/cost.h"
#include "api/error.h"

namespace radalign::service {

struct AdmissionBudget {
  double cpu_s = 0.0;             // estimated seconds of one core in flight at once; 0: none
  std::int64_t memory_bytes = 0;  // estimated working memory in flight at once; 0: none
  double study_share = 1.0;       // the part of either that Simulate calls may hold, in (0, 1]
  int workers = 1;                // how fast the charge drains, for the retry hint
};

class Admission {
 public:
  explicit Admission(const AdmissionBudget& budget) : budget_(budget) {}
  Admission(const Admission&) = delete;
  Admission& operator=(const Admission&) = delete;

  // Holds a charge until destroyed.
  class Ticket {
   public:
    Ticket(Admission* admission, api::RequestCost cost, bool study)
        : admission_(admission), cost_(cost), study_(study) {}
    Ticket(const Ticket&) = delete;
    Ticket& operator=(const Ticket&) = delete;
    ~Ticket() { admission_->Release(cost_, study_); }

   private:
    Admission* admission_;
    api::RequestCost cost_;
    bool study_;
  };

  struct Refusal {
    api::Error error;  // RESOURCE_EXHAUSTED naming the budget and the figures
    int retry_after_ms = 1000;
  };

  // The ticket, or the refusal when the charge would pass the budget. A request larger than its
  // budget is admitted when no other of its class (study or fit) is in flight, so that every
  // request under the per-request caps can run; studies count for fits at most up to their share.
  std::unique_ptr<Ticket> TryAdmit(const api::RequestCost& cost, bool study, Refusal* refusal);

  double cpu_s_in_flight() const;
  std::int64_t memory_bytes_in_flight() const;

 private:
  void Release(const api::RequestCost& cost, bool study);

  const AdmissionBudget budget_;
  mutable std::mutex mutex_;
  double cpu_s_ = 0.0, study_cpu_s_ = 0.0;
  std::int64_t bytes_ = 0, study_bytes_ = 0;
  int count_ = 0, studies_ = 0;
};

// What an adapter decides on its own thread before it queues a call: a request over a cap of
// `limits` is refused for good (no retry hint), one past the budget for now (retry_after_ms).
struct AdmissionDecision {
  std::shared_ptr<Admission::Ticket> ticket;  // set when admitted; held until the call answers
  std::optional<api::Error> error;
  int retry_after_ms = 0;  // > 0: send Retry-After / grpc-retry-pushback-ms
};
AdmissionDecision Admit(Admission& admission, const api::Limits& limits,
                        const api::RequestCost& cost, bool study);

}  // namespace radalign::service
