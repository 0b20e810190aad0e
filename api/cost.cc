// The constants were measured on the Release build (x86-64, the project's 2-core machine shared
// with other work, `radalign-server --workers 1` with every cap and budget 0), each request
// timed by its client over HTTP JSON and VmHWM read from /proc/PID/status; each figure is the
// measured time or size divided by the work items that drive it, rounded up:
//   Fit, fit_noisy_raw.json's tracks repeated: 10^5 samples 0.12 s, 10^6 1.65 s (the JSON's
//     decoding is most of it), 2.77 s with the residuals, 1.55 s with LM and four parameters in
//     position space; 10^5 samples with a Huber loss by Nelder-Mead 3.8 s, by LM with a noise
//     model 0.14 s. 10^6 samples held 320 MB beside their 126 MB body at the peak: the message
//     (56 MB), and the JSON parser's own buffers for a body over 16 MiB, about twice the body
//     (the HTTP adapter adds those, as they follow from the bytes: service/handlers.cc).
//   The reported uncertainty (fit.h "Uncertainty") was measured later, as ratios on
//     `radalign simulate --local --threads 1` and bench_core's BM_FitUncertainty against the
//     same build without it, and scaled onto the figures here: a paper Simulate run 5.2 -> 7.8 ms
//     (forward filter), 41 -> 77 ms (RTS), 1.7 -> 2.0 ms (raw); a Fit 8-17 ns a sample, with the
//     sandwich 25-33 ns, the forward filter's propagation 1.2 us, the RTS smoother's 2.6-5.3 us.
//   Simulate: the paper scenario (4 targets x 1,000 samples, 20 report times): 16 ms a run with
//     the forward filter, 123 ms with the RTS smoother; LM on raw plots with a noise model and 10
//     report times 42 ms; {"randomTargets":2,"rateHz":2000} (400,000 samples a run) 4.2 s, 48 MB
//     of answer and 730 MB held at the peak, 5.0 s and 124 MB with includeTracks.
#include "api/cost.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "api/convert.h"
#include "api/validation.h"

namespace radalign::api {
namespace {

using internal::Num;
using internal::Settings;
using internal::SimulateSettings;

// The extended model walks the samples at every evaluation; core decides which options take it.
bool WantsExtendedFit(const v1::FitOptions& options) {
  return internal::ToCore(options).ReportsExtended();
}

// Fit: decoding the request, which is most of a paper fit's time.
constexpr double kDecodePerSample_s = 1.5e-6;
// Core's one pass of the samples into the paper's moments or the extended model's 16x16 ones;
// the solver's steps are then O(1).
constexpr double kPassPerSample_s = 0.1e-6;
// A robust loss or a noise model walks every sample in each evaluation; LM's evaluations
// (residuals and the analytic Jacobian) and Nelder-Mead's (the cost alone) cost about this much.
constexpr double kWalkPerSample_s = 90e-9;
// The second pass and the printing of the residuals, per sample.
constexpr double kResidualsPerSample_s = 1.1e-6;
constexpr double kLmWalks = 25;  // LM: typical walks of the samples to convergence
constexpr double kNelderMeadWalksPerParameter = 150;  // Nelder-Mead: evaluations per parameter
constexpr int kPaperParameters = 3;
// The reported uncertainty, per sample: the sandwich's pass (raw plots), and the propagation
// through a declared forward filter or RTS smoother (the filter rebuilt on the track).
constexpr double kSandwichPerSample_s = 0.2e-6;
constexpr double kForwardPropagationPerSample_s = 4e-6;
constexpr double kRtsPropagationPerSample_s = 15e-6;
// The RTS propagation holds the rebuilt pass, its gains and two coefficients per sample of the
// track it is on; the forward filter's holds O(1).
constexpr double kRtsPropagationBytesPerSample = 4000;

// Simulate: drawing a sample's measurement, the EKF step on it and the running moments, per
// sample of a run.
constexpr double kTrackPerSample_s = 3.9e-6;
// The RTS smoother's backward pass over [0, T] at each report time, per sample smoothed.
constexpr double kSmoothPerSample_s = 2.5e-6;
// Per run, whatever its size: scenario set-up, the fits' O(1) steps.
constexpr double kPerRun_s = 20e-6;
// The Monte Carlo's reported stddev: prefix sums per sample of a run (raw plots, forward filter),
// and for the RTS smoother its linearisation per sample of a run and its sweeps per sample of
// each report time's fit.
constexpr double kRawUncertaintyPerSample_s = 0.5e-6;
constexpr double kFilteredUncertaintyPerSample_s = 2.4e-6;
constexpr double kSmoothedUncertaintyPerSample_s = 4e-6;
constexpr double kSmootherLinearisationBytesPerSample = 1300;
// Run 0, returned in full: its tracks kept and turned into the answer's messages, per sample.
constexpr double kRun0PerSample_s = 5.5e-6;
// Printing one number of the answer.
constexpr double kPrintPerNumber_s = 0.17e-6;

// Memory. Core keeps, per sample of run 0 (which is returned in full), the target's series, the
// filter's states and covariances and the pass kept for the smoother; the response message holds
// its numbers as doubles, and its JSON is built in a string that grows by doubling.
constexpr double kCoreBytesPerSample = 1500;
constexpr double kMessageBytesPerNumber = 8;
constexpr double kJsonBytesPerNumber = 18;  // "-12345.678901234567," as protobuf prints doubles
constexpr double kJsonGrowth = 2;
constexpr int kFitTrackNumbers = 7;         // time, R, sin phi_b, sin phi_h, north, up, east
constexpr int kSimulatedTrackNumbers = 11;  // time, true R u v, measured R u v, smoothed t R u v
constexpr int kResidualNumbers = 3;         // north, up, east
constexpr double kExtendedCopyBytesPerSample = 200;  // core's own copy for the extended model
constexpr double kFixedResponseBytes = 4096;

// The samples' walks of one fit with these options: 1 for the one-pass forms.
double WalksPerFit(const v1::FitOptions& options, bool* walks_samples) {
  *walks_samples = options.loss() != v1::SQUARED || options.has_noise();
  if (!*walks_samples) return 1.0;
  if (options.solver() == v1::LEVENBERG_MARQUARDT) return kLmWalks;
  const int parameters =
      options.parameters_size() > 0 ? options.parameters_size() : kPaperParameters;
  double walks = kNelderMeadWalksPerParameter * parameters;
  if (options.max_evaluations() > 0)
    walks = std::min(walks, static_cast<double>(options.max_evaluations()));
  return walks;
}

// Core's seconds per sample of one fit with these options, once the samples are decoded.
double FitPerSample_s(const v1::FitOptions& options) {
  if (!WantsExtendedFit(options)) return kPassPerSample_s;
  bool walks_samples = false;
  const double walks = WalksPerFit(options, &walks_samples);
  return walks_samples ? walks * kWalkPerSample_s : kPassPerSample_s;
}

std::int64_t Bytes(double value) { return static_cast<std::int64_t>(std::min(value, 9e18)); }

std::string Mib(std::int64_t bytes) {
  return Num(std::round(bytes / 1048576.0 * 10) / 10) + " MiB";
}

}  // namespace

RequestCost EstimateCost(const v1::FitRequest& request) {
  double samples = 0, largest = 0;
  for (const v1::Track& track : request.tracks()) {
    samples += track.time_s_size();
    largest = std::max(largest, static_cast<double>(track.time_s_size()));
  }
  return EstimateFitCost(samples, request.options(), request.include_residuals(), largest);
}

RequestCost EstimateFitCost(double samples, const v1::FitOptions& options, bool include_residuals,
                            std::optional<double> largest_track) {
  RequestCost cost;
  cost.work_items = static_cast<std::int64_t>(std::min(samples, 9e18));
  const core::FitOptions fit = internal::ToCore(options);
  const bool extended = fit.ReportsExtended();
  // The uncertainty's own pass (fit.cc WithUncertainty).
  double uncertainty_s = 0.0, uncertainty_bytes = 0.0;
  if (!fit.noise && (fit.samples == core::SampleOrigin::kRaw || fit.PropagatesSmootherNoise())) {
    uncertainty_s = fit.samples == core::SampleOrigin::kRaw ? kSandwichPerSample_s
                    : fit.samples == core::SampleOrigin::kRtsSmoother
                        ? kRtsPropagationPerSample_s
                        : kForwardPropagationPerSample_s;
    // The paper's route makes the sandwich in place; a declared smoother walks core's rows.
    if (!extended && fit.samples != core::SampleOrigin::kRaw) {
      uncertainty_bytes = samples * kExtendedCopyBytesPerSample;
    }
    if (fit.samples == core::SampleOrigin::kRtsSmoother) {
      uncertainty_bytes += largest_track.value_or(samples) * kRtsPropagationBytesPerSample;
    }
  }
  cost.cpu_s = samples * (kDecodePerSample_s + FitPerSample_s(options) + uncertainty_s +
                          (include_residuals ? kResidualsPerSample_s : 0.0));
  const double residual_numbers = include_residuals ? samples * kResidualNumbers : 0.0;
  cost.response_bytes = Bytes(kFixedResponseBytes + residual_numbers * kJsonBytesPerNumber);
  cost.working_bytes =
      Bytes(samples * kFitTrackNumbers * kMessageBytesPerNumber +
            (extended ? samples * kExtendedCopyBytesPerSample : 0.0) + uncertainty_bytes +
            residual_numbers * kMessageBytesPerNumber + kJsonGrowth * cost.response_bytes);
  return cost;
}

RequestCost EstimateCost(const v1::SimulateRequest& request) {
  const SimulateSettings settings = Settings(request);
  const double per_target = std::round(settings.duration_s * settings.rate_hz);
  const double per_run = per_target * settings.target_count;
  const double runs = settings.runs;

  // A report time T fits the samples taken at t <= T: sum the fraction of the run each fits.
  double fitted_fraction = 0.0;
  for (double t : request.report_times_s()) {
    fitted_fraction += std::clamp(t / settings.duration_s, 0.0, 1.0);
  }
  const int report_times = std::max(1, request.report_times_s_size());
  if (request.report_times_s_size() == 0) fitted_fraction = 1.0;

  // The paper's fit of a filtered or raw track adds each sample to running moments once, and
  // solves in O(1) at each report time; a smoothed track or the extended model refits the prefix.
  const bool smoothed = request.smoother() == v1::RTS_SMOOTHER && request.fit().input() != v1::RAW;
  const bool refits = smoothed || WantsExtendedFit(request.fit());
  double per_sample_s = kTrackPerSample_s;
  if (refits) per_sample_s += fitted_fraction * FitPerSample_s(request.fit());
  if (smoothed) per_sample_s += fitted_fraction * kSmoothPerSample_s;
  // The reported stddev (core's DeclaredFit: none for maximum likelihood on smoothed tracks).
  // With a noise model it is the Fisher information, at no cost.
  const bool raw = request.fit().input() == v1::RAW;
  const bool reports = !request.fit().has_noise();
  if (reports && WantsExtendedFit(request.fit())) {
    // Each report time's Fit propagates through a rebuilt filter (the sandwich: a pass).
    per_sample_s += fitted_fraction * (raw        ? kSandwichPerSample_s
                                       : smoothed ? kRtsPropagationPerSample_s
                                                  : kForwardPropagationPerSample_s);
  } else if (reports) {
    per_sample_s += raw        ? kRawUncertaintyPerSample_s
                    : smoothed ? fitted_fraction * kSmoothedUncertaintyPerSample_s
                               : kFilteredUncertaintyPerSample_s;
  }
  const double numbers =
      per_run * (kFitTrackNumbers + (request.include_tracks() ? kSimulatedTrackNumbers : 0));
  RequestCost cost;
  cost.cpu_s = runs * (per_run * per_sample_s + kPerRun_s) + per_run * kRun0PerSample_s +
               numbers * kPrintPerNumber_s;
  cost.work_items = static_cast<std::int64_t>(std::min(runs * per_run * report_times, 9e18));

  cost.response_bytes = Bytes(kFixedResponseBytes + numbers * kJsonBytesPerNumber +
                              report_times * 40.0 * kJsonBytesPerNumber);
  const double smoother_bytes = smoothed && reports ? kSmootherLinearisationBytesPerSample : 0.0;
  cost.working_bytes = Bytes(per_run * (kCoreBytesPerSample + smoother_bytes) +
                             numbers * kMessageBytesPerNumber + kJsonGrowth * cost.response_bytes);
  return cost;
}

std::optional<Error> CheckRequestCost(const RequestCost& cost, const Limits& limits) {
  if (limits.max_request_cpu_s > 0 && cost.cpu_s > limits.max_request_cpu_s) {
    return ResourceExhausted("request cost: an estimated " + Num(std::round(cost.cpu_s * 10) / 10) +
                             " s of CPU (" + std::to_string(cost.work_items) +
                             " samples x runs x report times) is over the cap of " +
                             Num(limits.max_request_cpu_s) + " s (--max-request-cpu-s)");
  }
  if (limits.max_response_bytes > 0 && cost.response_bytes > limits.max_response_bytes) {
    return ResourceExhausted("response size: an estimated " + Mib(cost.response_bytes) +
                             " is over the cap of " + Mib(limits.max_response_bytes) +
                             " (--max-response-bytes); ask for fewer samples, or without "
                             "include_tracks / include_residuals");
  }
  if (limits.max_request_working_bytes > 0 &&
      cost.working_bytes > limits.max_request_working_bytes) {
    return ResourceExhausted("request memory: an estimated " + Mib(cost.working_bytes) +
                             " is over the cap of " + Mib(limits.max_request_working_bytes) +
                             " (--max-request-memory-bytes)");
  }
  return std::nullopt;
}

}  // namespace radalign::api
