// Monte Carlo of the whole chain: simulate -> track -> fit, repeated over seeded runs (paper Fig.
// 4).
//
// The targets are the same in every run; only the measurement noise is redrawn. Run i draws from
// the stream StreamSeed(seed, i), and the statistics are summed in run order, so the result does
// not depend on the thread count. At each report time T the fit uses the samples taken at t <= T.
// The reductions are prefix sums, so every report time costs one O(1)-per-evaluation fit, except
// for the RTS smoother, which is re-run over [0, T] for each T.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <vector>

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
  FitOptions fit;
  int threads = 0;                                    // 0: every core
  const std::atomic<bool>* cancel = nullptr;          // set to stop early (returns kCancelled)
  std::function<void(int done, int total)> progress;  // called from worker threads, serialised
};

struct RmsPoint {
  double time_s = 0.0;
  AngleBias rms_error = AngleBias::Zero();    // sqrt(mean((estimate - true)^2)) over runs
  AngleBias mean_error = AngleBias::Zero();   // mean(estimate - true)
  AngleBias crlb_stddev = AngleBias::Zero();  // raw-measurement bound for the samples up to time_s
  std::int64_t samples = 0;                   // samples per run in the fit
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
