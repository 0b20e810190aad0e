// What every fuzz harness holds the API to, whatever the bytes: a request that decodes is either
// answered or refused with a caller's error (never INTERNAL, always a message), an answer's biases
// are finite, and a decoded message prints as JSON that parses back. A breach aborts, so that
// libFuzzer and the replay test both report it.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string_view>

#include "api/alignment_api.h"
#include "api/error.h"
#include "api/json/json.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::fuzz {

[[noreturn]] inline void Breach(std::string_view what, std::string_view detail) {
  std::fprintf(stderr, "fuzz oracle: %.*s: %.*s\n", static_cast<int>(what.size()), what.data(),
               static_cast<int>(detail.size()), detail.data());
  std::abort();
}

// Small enough that one input runs in milliseconds: the harness looks for wrong answers and
// crashes, not for the cost caps (those are tested on their own).
inline api::Limits SmallLimits() {
  api::Limits l;
  l.max_fit_samples = 600;
  l.max_fit_evaluations = 3000;
  l.max_simulate_runs = 2;
  l.max_simulate_targets = 3;
  l.max_samples_per_target = 200;
  l.max_samples_per_run = 400;
  l.max_report_times = 6;
  return l;
}

template <class T>
void CheckRefusal(const api::Result<T>& result, std::string_view call) {
  if (result.ok()) return;
  if (result.error().code == api::ErrorCode::kInternal) Breach(call, result.error().message);
  if (result.error().message.empty()) Breach(call, "an error without a message");
}

inline void CheckJsonRoundTrip(const google::protobuf::Message& message) {
  const auto printed = api::PrintJson(message, api::JsonStyle::kCompact);
  if (!printed.ok()) Breach("PrintJson", printed.error().message);
  std::unique_ptr<google::protobuf::Message> again(message.New());
  if (auto error = api::ParseJson(*printed, again.get()))
    Breach("ParseJson(PrintJson)", error->message);
}

inline void CheckFit(const v1::FitRequest& request) {
  CheckJsonRoundTrip(request);
  const auto fit = api::Fit(request, SmallLimits());
  CheckRefusal(fit, "Fit");
  if (fit.ok()) {
    const v1::Bias& b = fit->bias();
    if (!std::isfinite(b.epsilon_rad()) || !std::isfinite(b.tau_rad()) ||
        !std::isfinite(b.beta_a_rad())) {
      Breach("Fit", "a non-finite bias answered as a result");
    }
  }
}

inline void CheckSimulate(const v1::SimulateRequest& request) {
  CheckJsonRoundTrip(request);
  api::SimulateControl control;
  control.threads = 1;
  CheckRefusal(api::Simulate(request, control, SmallLimits()), "Simulate");
}

}  // namespace radalign::fuzz
