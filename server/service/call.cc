#include "service/call.h"

#include <string>
#include <utility>
#include <vector>

namespace radalign::service {

std::shared_ptr<CallToken> InFlight::Begin(Clock::time_point deadline) {
  auto* token = new CallToken(deadline);
  {
    std::lock_guard lock(mutex_);
    calls_.insert(token);
  }
  return std::shared_ptr<CallToken>(token, [this](CallToken* t) { End(t); });
}

void InFlight::End(CallToken* token) {
  {
    std::lock_guard lock(mutex_);
    calls_.erase(token);
  }
  delete token;
  idle_.notify_all();
}

bool InFlight::WaitIdle(Clock::time_point until) {
  std::unique_lock lock(mutex_);
  return idle_.wait_until(lock, until, [this] { return calls_.empty(); });
}

void InFlight::CancelAll() {
  std::lock_guard lock(mutex_);
  for (CallToken* token : calls_) token->CancelForShutdown();
}

int InFlight::AbandonRunning() {
  std::vector<std::function<void()>> answers;
  {
    std::lock_guard lock(mutex_);
    for (CallToken* token : calls_) {
      if (auto answer = token->TakeAbandon()) answers.push_back(std::move(answer));
    }
  }
  // Outside the lock: an answer may release the transport's share of its token.
  for (auto& answer : answers) answer();
  return static_cast<int>(answers.size());
}

std::size_t InFlight::count() const {
  std::lock_guard lock(mutex_);
  return calls_.size();
}

api::Error Stopped(const CallToken& token) {
  if (token.expired()) return {api::ErrorCode::kDeadlineExceeded, "deadline exceeded"};
  if (token.shut_down()) {
    return {api::ErrorCode::kUnavailable,
            "server is shutting down: the request was stopped at the end of the drain; retry on "
            "another replica"};
  }
  return {api::ErrorCode::kCancelled, "request cancelled"};
}

api::Error ServerBusy(int workers, std::size_t queued) {
  return api::ResourceExhausted("server busy: " + std::to_string(workers) + " workers and " +
                                std::to_string(queued) + " queued requests; retry later");
}

api::Error ShuttingDown() {
  return {api::ErrorCode::kUnavailable, "server is shutting down; retry on another replica"};
}

namespace {

// Whether a finished result still goes to the caller: not past its deadline (a gRPC client has
// given up by then), not to one that has gone, but yes when only the drain cancelled the call.
bool Deliverable(CallToken& token) {
  token.CheckDeadline();
  return !token.cancelled() || (token.shut_down() && !token.expired());
}

// The cost caps' refusal; a request that is also malformed or over a field's own limit gets that
// error instead, which names the field (checked only then: a Fit's check walks every sample).
std::optional<api::Error> CheckCost(const v1::FitRequest& request, const api::RequestCost& cost,
                                    const api::Limits& limits) {
  auto error = api::CheckRequestCost(cost, limits);
  if (!error) return std::nullopt;
  if (auto invalid = api::ValidateFitRequest(request, limits)) return invalid;
  return error;
}

std::optional<api::Error> CheckCost(const v1::SimulateRequest& request,
                                    const api::RequestCost& cost, const api::Limits& limits) {
  auto error = api::CheckRequestCost(cost, limits);
  if (!error) return std::nullopt;
  if (auto invalid = api::ValidateSimulateRequest(request, limits)) return invalid;
  return error;
}

}  // namespace

api::Result<v1::FitResponse> ComputeFit(const v1::FitRequest& request, CallToken& token,
                                        const ComputeOptions& options, CallReport* report) {
  if (token.CheckDeadline()) return Stopped(token);
  report->cost = api::EstimateCost(request);
  if (auto error = CheckCost(request, report->cost, options.limits)) return *std::move(error);
  api::FitControl control;
  // Between blocks of samples: a caller gone, its deadline passed or the drain's end stop the fit.
  control.stop_requested = [&token] { return token.CheckDeadline(); };
  const auto start = Clock::now();
  auto response = api::Fit(request, options.limits, control);
  report->compute_s = SecondsSince(start);
  if (!response.ok()) {
    if (response.error().code == api::ErrorCode::kCancelled && token.cancelled()) {
      return Stopped(token);
    }
    return response;
  }
  report->samples = response->samples();
  report->evaluations = response->evaluations();
  if (!Deliverable(token)) return Stopped(token);
  return response;
}

api::Result<v1::SimulateResponse> ComputeSimulate(const v1::SimulateRequest& request,
                                                  CallToken& token, const ComputeOptions& options,
                                                  CallReport* report) {
  report->runs = request.monte_carlo_runs();
  if (token.CheckDeadline()) return Stopped(token);
  report->cost = api::EstimateCost(request);
  if (auto error = CheckCost(request, report->cost, options.limits)) return *std::move(error);
  api::SimulateControl control;
  control.threads = options.simulate_threads;
  control.cancel = token.flag();
  // Called after every run: the deadline is checked as often as the cancel flag is read.
  control.progress = [&token](int /*done*/, int /*total*/) { token.CheckDeadline(); };
  const auto start = Clock::now();
  auto response = api::Simulate(request, control, options.limits);
  report->compute_s = SecondsSince(start);
  if (!response.ok()) {
    if (response.error().code == api::ErrorCode::kCancelled && token.cancelled()) {
      return Stopped(token);
    }
    return response;
  }
  if (!Deliverable(token)) return Stopped(token);
  report->runs = response->monte_carlo_runs();
  return response;
}

}  // namespace radalign::service
