// Monte Carlo of the whole chain: simulate -> track -> fit, repeated over seeded runs (paper Fig.
// 4).
//
// The targets are the same in every run; only the measurement noise (and the outliers) is
// redrawn. Run i draws its noise from the stream StreamSeed(seed, i) and its outliers from
// StreamSeed(StreamSeed(seed, i), 1), and the statistics are summed in run order, so the result
// does not depend on the thread count. At each report time T the fit uses the samples stamped t <=
// T. For the paper's fit the reductions are prefix sums, so every report time costs one
// O(1)-per-evaluation fit, except for the RTS smoother, which is re-run over [0, T] for each T.
//
// When fit.ReportsExtended() (fit_options.h), every run fits through core::Fit (fit.h) instead,
// which walks the samples of [0, T] at each report time, and the result carries every estimated
// parameter's RMS and mean error against the scenario's truth (TrueFullBias), its Cramer-Rao bound
// from the extended Fisher information (crlb.h) of the clean, noiseless samples, and the
// efficiency.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "radalign/core/bias_model.h"
#include "radalign/core/fit.h"
#include "radalign/core/scenario.h"
#include "radalign/core/status.h"
#include "radalign/core/tracker.h"

namespace radalign::core {

// What the fit is given as the radar's estimate of each sample.
enum class TrackSource {
  kFiltered,  // forward EKF estimates (the paper's)
  kSmoothed,  // RTS fixed-interval smoother over [0, T]
  kRaw,       // the raw measurements
};

struct MonteCarloOptions {
  int runs = 1;
  std::uint64_t seed = 1;
  std::vector<double> report_times_s;  // empty: the scenario's duration only
  TrackSource source = TrackSource::kFiltered;
  TrackerOptions tracker;  // its noise is overwritten by the scenario's
  // The fit of every run: the paper's on prefix sums unless fit.ReportsExtended(), else the
  // extended model's (any parameter set, solver, loss, noise model) through core::Fit. Its
  // samples, smoother_noise and smoother q are set from `source` and `tracker`: the runs declare
  // how their tracks were made, so every fit reports the stddev that Fit would (a smoothed input
  // fitted with a noise model is maximum likelihood on smoothed tracks: kUnknownSmoother).
  FitOptions fit;
  int threads = 0;                                    // 0: every core
  const std::atomic<bool>* cancel = nullptr;          // set to stop early (returns kCancelled)
  std::function<void(int done, int total)> progress;  // called from worker threads, serialised
};

// One estimated parameter over the runs, in the units of bias_model.h.
struct ParameterStatistics {
  Parameter parameter = Parameter::kEpsilon;
  double rms_error = 0.0;    // sqrt(mean((estimate - true)^2))
  double mean_error = 0.0;   // mean(estimate - true)
  double crlb_stddev = 0.0;  // extended raw-measurement bound of the estimated set
  double efficiency = 0.0;   // crlb_stddev / rms_error
  // The stddev that each run's fit reported (fit.h "Uncertainty"): its mean, and the fraction of
  // runs whose error lies within 1 and 2 of it; all zero when the fits report none.
  double mean_reported_stddev = 0.0;
  double coverage_1sigma = 0.0;
  double coverage_2sigma = 0.0;
};

struct RmsPoint {
  double time_s = 0.0;
  // The angles eps, tau, beta_a; with the extended fit, zero for an angle that is not estimated.
  AngleBias rms_error = AngleBias::Zero();    // sqrt(mean((estimate - true)^2)) over runs
  AngleBias mean_error = AngleBias::Zero();   // mean(estimate - true)
  AngleBias crlb_stddev = AngleBias::Zero();  // raw-measurement bound for the samples up to time_s
  std::int64_t samples = 0;                   // samples per run in the fit
  // As ParameterStatistics' of the same names, for the angles.
  AngleBias mean_reported_stddev = AngleBias::Zero();
  AngleBias coverage_1sigma = AngleBias::Zero();
  AngleBias coverage_2sigma = AngleBias::Zero();
  // the extended fit only: every estimated parameter, in Parameter order.
  std::vector<ParameterStatistics> parameters;
};

// Run 0 in full, for Fig. 3 and for a ready-made Fit request.
struct FirstRun {
  std::vector<TargetSeries> series;      // truth and measurements
  std::vector<SmoothedTrack> estimates;  // the estimate that the fit used (raw: the measurements)
  std::vector<FitTrack> fit_tracks;      // over the whole duration
};

struct MonteCarloResult {
  std::vector<RmsPoint> rms_vs_time;
  FirstRun first_run;
  int threads_used = 0;
};

StatusOr<MonteCarloResult> RunMonteCarlo(const Scenario& scenario,
                                         const MonteCarloOptions& options);

}  // namespace radalign::core
