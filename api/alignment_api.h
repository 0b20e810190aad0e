// The transport-neutral API of radalign (API.md "Fit", "Simulate"): validate -> convert -> core ->
// convert. The gRPC and HTTP adapters and the CLI's --local transport are thin layers over these
// pure functions, so everything here is testable without a server.
//
// Every field is validated before core sees it, but for the sample values of the paper's fit (the
// default options): core checks those in its one pass over the columns, and when core refuses, the
// API re-runs its value check only to name the field. An error names the field in proto field names
// with its index ("tracks[1].range_m: length 299, expected 300 (time_s)"). Malformed input gives
// kInvalidArgument, a request over a Limits bound kResourceExhausted. Core's own errors map
// kInvalidArgument, kFailedPrecondition, kCancelled and kInternal to the same codes.
// Units are those of the schema: radians, metres, seconds.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>

#include "api/error.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api {

// Bounds on the work and memory that one request may ask for.
struct Limits {
  std::int64_t max_fit_samples = 2'000'000;        // samples over all tracks of a Fit
  std::uint32_t max_fit_evaluations = 10'000'000;  // FitOptions.max_evaluations
  std::uint32_t max_simulate_runs = 100'000;
  std::uint32_t max_simulate_targets = 100;         // explicit or random
  std::int64_t max_samples_per_target = 1'000'000;  // round(duration_s * rate_hz)
  // Samples over all targets of one run; run 0 is kept in full and returned as a Fit request, so
  // the Fit bound applies to it as well.
  std::int64_t max_samples_per_run = 2'000'000;
  std::int64_t max_report_times = 10'000;  // entries of report_times_s
  // Caps on a request's estimated cost (cost.h, CheckRequestCost; 0: none). The service checks
  // them before it runs a request, from its flags; api::Fit and api::Simulate do not.
  double max_request_cpu_s = 30.0;                       // seconds of one core
  std::int64_t max_request_working_bytes = 512LL << 20;  // memory while it runs
  std::int64_t max_response_bytes = 64LL << 20;          // the answer, in proto3 JSON
};

// How a Simulate call runs; not part of the request.
struct SimulateControl {
  int threads = 0;                            // 0: every core
  const std::atomic<bool>* cancel = nullptr;  // set to stop early: kCancelled
  // (runs done, runs in total); from worker threads, one call at a time.
  std::function<void(int done, int total)> progress;
};

// How a Fit call runs; not part of the request.
struct FitControl {
  // Polled between blocks of samples (core FitOptions::stop_requested): once it returns true the
  // fit stops with kCancelled. Empty: runs to its end.
  std::function<bool()> stop_requested;
};

// std::nullopt when the request is valid.
std::optional<Error> ValidateFitRequest(const v1::FitRequest& request, const Limits& limits = {});
std::optional<Error> ValidateSimulateRequest(const v1::SimulateRequest& request,
                                             const Limits& limits = {});

// The alignment fit of eq. 8 over the request's tracks. Options of the extended model
// (parameters, LEVENBERG_MARQUARDT, a robust loss, a noise model) take core::Fit's extended model
// and fill estimates (in Parameter order), correlation, warnings, outliers and flagged tracks; the
// default request gives exactly the paper's response, without those fields.
Result<v1::FitResponse> Fit(const v1::FitRequest& request, const Limits& limits = {},
                            const FitControl& control = {});

// Simulate -> track -> fit over Monte Carlo runs (paper Fig. 4), with run 0 in full (Fig. 3) and as
// a ready-made FitRequest. The injected truth (true_range_bias_m, ..., outlier_fraction) reaches
// the scenario; with an extended fit every RmsPoint lists each estimated parameter's RMS, mean
// error, CRLB and efficiency.
Result<v1::SimulateResponse> Simulate(const v1::SimulateRequest& request,
                                      const SimulateControl& control = {},
                                      const Limits& limits = {});

// The paper's scenario (ALIGNMENT.md "Biases", "Motion and measurement models", "Figures"): nominal
// eps = tau = 0, beta_a = 30 deg, eps_a = 15 deg; true bias 100.152", -50.565", -415.685"; 4 random
// targets, 100 s at 10 Hz, noise 50 m, 0.002, 0.002; seed 1; report times 5, 10, ..., 100 s;
// Nelder-Mead on the forward filter's track; run 0's tracks included.
v1::SimulateRequest PaperScenario(std::uint32_t runs);

}  // namespace radalign::api
