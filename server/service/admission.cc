#include "service/admission.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "api/validation.h"

namespace radalign::service {
namespace {

using api::internal::Num;

std::string Mib(double bytes) { return Num(std::round(bytes / 1048576.0)) + " MiB"; }

// The charge drains at about `workers` CPU-seconds a second; ask to come back when the excess has.
int RetryAfterMs(double excess_cpu_s, int workers) {
  const double seconds = excess_cpu_s / std::max(1, workers);
  return static_cast<int>(std::clamp(std::ceil(seconds), 1.0, 60.0) * 1000);
}

}  // namespace

std::unique_ptr<Admission::Ticket> Admission::TryAdmit(const api::RequestCost& cost, bool study,
                                                       Refusal* refusal) {
  std::lock_guard lock(mutex_);
  const double share = study ? budget_.study_share : 1.0;
  const double cpu_budget = budget_.cpu_s * share;
  const double bytes_budget = static_cast<double>(budget_.memory_bytes) * share;
  // Studies count for a fit at most up to their share, so that one large study admitted alone
  // cannot lock fits out of theirs.
  const double study_cpu = std::min(study_cpu_s_, budget_.cpu_s * budget_.study_share);
  const double study_bytes =
      std::min(static_cast<double>(study_bytes_),
               static_cast<double>(budget_.memory_bytes) * budget_.study_share);
  const double cpu_held = study ? study_cpu_s_ : cpu_s_ - study_cpu_s_ + study_cpu;
  const double bytes_held = study ? static_cast<double>(study_bytes_)
                                  : static_cast<double>(bytes_ - study_bytes_) + study_bytes;
  // Alone in its class, a request larger than its budget still runs: the caps bound it.
  const bool alone = study ? studies_ == 0 : count_ == studies_;
  const char* who = study ? "studies' share of the budget" : "budget";
  if (!alone && budget_.cpu_s > 0 && cpu_held + cost.cpu_s > cpu_budget) {
    refusal->error = api::ResourceExhausted(
        "server busy: an estimated " + Num(std::round(cpu_held * 10) / 10) +
        " s of CPU in flight and this request's " + Num(std::round(cost.cpu_s * 10) / 10) +
        " s are over the " + who + " of " + Num(cpu_budget) + " s (--budget-cpu-s); retry later");
    refusal->retry_after_ms = RetryAfterMs(cpu_held + cost.cpu_s - cpu_budget, budget_.workers);
    return nullptr;
  }
  if (!alone && budget_.memory_bytes > 0 &&
      bytes_held + static_cast<double>(cost.working_bytes) > bytes_budget) {
    refusal->error = api::ResourceExhausted(
        "server busy: an estimated " + Mib(bytes_held) + " in flight and this request's " +
        Mib(static_cast<double>(cost.working_bytes)) + " are over the " + who + " of " +
        Mib(bytes_budget) + " (--budget-memory-bytes); retry later");
    refusal->retry_after_ms = RetryAfterMs(cpu_held, budget_.workers);
    return nullptr;
  }
  cpu_s_ += cost.cpu_s;
  bytes_ += cost.working_bytes;
  if (study) study_cpu_s_ += cost.cpu_s, study_bytes_ += cost.working_bytes, ++studies_;
  ++count_;
  return std::make_unique<Ticket>(this, cost, study);
}

void Admission::Release(const api::RequestCost& cost, bool study) {
  std::lock_guard lock(mutex_);
  cpu_s_ -= cost.cpu_s;
  bytes_ -= cost.working_bytes;
  if (study) study_cpu_s_ -= cost.cpu_s, study_bytes_ -= cost.working_bytes, --studies_;
  if (studies_ == 0) study_cpu_s_ = 0.0;  // no rounding drift left behind
  if (--count_ == 0) cpu_s_ = 0.0;
}

AdmissionDecision Admit(Admission& admission, const api::Limits& limits,
                        const api::RequestCost& cost, bool study) {
  AdmissionDecision decision;
  if (auto error = api::CheckRequestCost(cost, limits)) {
    decision.error = std::move(error);
    return decision;
  }
  Admission::Refusal refusal;
  decision.ticket = admission.TryAdmit(cost, study, &refusal);
  if (decision.ticket == nullptr) {
    decision.error = std::move(refusal.error);
    decision.retry_after_ms = refusal.retry_after_ms;
  }
  return decision;
}

double Admission::cpu_s_in_flight() const {
  std::lock_guard lock(mutex_);
  return cpu_s_;
}

std::int64_t Admission::memory_bytes_in_flight() const {
  std::lock_guard lock(mutex_);
  return bytes_;
}

}  // namespace radalign::service
