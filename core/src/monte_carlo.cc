#include "radalign/core/monte_carlo.h"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <string>
#include <thread>

#include "radalign/core/crlb.h"
#include "radalign/core/random.h"

namespace radalign::core {
namespace {

// A sample belongs to report time T when it was taken at t <= T (times are multiples of 1/rate).
constexpr double kTimeSlack_s = 1e-9;
// Run i's outliers come from StreamSeed(StreamSeed(seed, i), kOutlierStream), apart from its noise.
constexpr std::uint64_t kOutlierStream = 1;

std::size_t CountUpTo(const std::vector<double>& time_s, double report_time_s) {
  return static_cast<std::size_t>(
      std::upper_bound(time_s.begin(), time_s.end(), report_time_s + kTimeSlack_s) -
      time_s.begin());
}

Biconic PositionOf(const TrackState& x) { return {x[0], x[2], x[4]}; }

// The radar's estimate of one target and the index of the measurement each entry belongs to.
struct TargetEstimate {
  SmoothedTrack track;
  std::size_t first_measurement = 0;  // estimate j is of measurement j + first_measurement
  FilterPass pass;                    // kept for the smoother
};

StatusOr<TargetEstimate> Estimate(const TargetSeries& series, TrackSource source,
                                  const TrackerOptions& tracker) {
  TargetEstimate out;
  if (source == TrackSource::kRaw) {
    out.track.time_s = series.time_s;
    TrackCovariance cov = TrackCovariance::Zero();
    cov(0, 0) = tracker.noise.sigma_range_m * tracker.noise.sigma_range_m;
    cov(2, 2) = tracker.noise.sigma_sin_phi_b * tracker.noise.sigma_sin_phi_b;
    cov(4, 4) = tracker.noise.sigma_sin_phi_h * tracker.noise.sigma_sin_phi_h;
    for (const Biconic& z : series.measured) {
      TrackState x = TrackState::Zero();
      x << z.range_m, 0.0, z.sin_phi_b, 0.0, z.sin_phi_h, 0.0;
      out.track.state.push_back(x);
      out.track.covariance.push_back(cov);
    }
    return out;
  }
  StatusOr<FilterPass> pass = RunFilter(series.time_s, series.measured, tracker);
  if (!pass.ok()) return pass.status();
  out.first_measurement = series.time_s.size() - pass->time_s.size();
  out.pass = std::move(pass).value();
  out.track.time_s = out.pass.time_s;
  out.track.state = out.pass.filtered;
  out.track.covariance = out.pass.filtered_cov;
  return out;
}

void AddToReduction(const SmoothedTrack& track, std::size_t first_measurement,
                    const TargetSeries& series, std::size_t begin, std::size_t end,
                    const Mat3& w_nominal, AlignmentReduction* reduction) {
  for (std::size_t j = begin; j < end; ++j) {
    reduction->Add(BiconicToAntenna(PositionOf(track.state[j])),
                   series.reference_m[j + first_measurement], w_nominal);
  }
}

struct RunOutcome {
  std::vector<AngleBias> error;  // per report time: estimate - true
  Status status;
};

RunOutcome RunOnce(const Scenario& scenario, const MonteCarloOptions& options,
                   const TrackerOptions& tracker, std::uint64_t run, FirstRun* first) {
  RunOutcome out;
  const std::uint64_t run_seed = StreamSeed(options.seed, run);
  Rng rng(run_seed);
  Rng outlier_rng(StreamSeed(run_seed, kOutlierStream));
  StatusOr<std::vector<TargetSeries>> series = SimulateMeasurements(scenario, &rng, &outlier_rng);
  if (!series.ok()) {
    out.status = series.status();
    return out;
  }
  std::vector<TargetEstimate> estimates;
  estimates.reserve(series->size());
  for (std::size_t i = 0; i < series->size(); ++i) {
    StatusOr<TargetEstimate> e = Estimate((*series)[i], options.source, tracker);
    if (!e.ok()) {
      out.status =
          Status(e.status().code(), "targets[" + std::to_string(i) + "]: " + e.status().message());
      return out;
    }
    estimates.push_back(std::move(e).value());
  }

  const Mat3 w_nominal = SiteToAntenna(scenario.nominal).transpose();
  AlignmentReduction prefix;  // filtered and raw: grows with T
  std::vector<std::size_t> added(estimates.size(), 0);
  for (double report_time : options.report_times_s) {
    AlignmentReduction reduction;
    for (std::size_t i = 0; i < estimates.size(); ++i) {
      const TargetEstimate& e = estimates[i];
      const std::size_t count = CountUpTo(e.track.time_s, report_time);
      if (options.source == TrackSource::kSmoothed) {
        if (count == 0) continue;
        const SmoothedTrack smoothed = Smooth(e.pass, count);
        AddToReduction(smoothed, e.first_measurement, (*series)[i], 0, count, w_nominal,
                       &reduction);
      } else {
        AddToReduction(e.track, e.first_measurement, (*series)[i], added[i], count, w_nominal,
                       &prefix);
        added[i] = count;
      }
    }
    if (options.source != TrackSource::kSmoothed) reduction = prefix;
    StatusOr<FitSolution> fit = SolveReduced(scenario.nominal, reduction, options.fit);
    if (!fit.ok()) {
      out.status = Status(fit.status().code(), "report time " + std::to_string(report_time) +
                                                   " s: " + fit.status().message());
      return out;
    }
    out.error.push_back(fit->bias - scenario.true_bias);
  }

  if (first != nullptr) {
    for (std::size_t i = 0; i < estimates.size(); ++i) {
      const TargetSeries& s = (*series)[i];
      SmoothedTrack track =
          options.source == TrackSource::kSmoothed ? Smooth(estimates[i].pass) : estimates[i].track;
      FitTrack fit_track;
      fit_track.target_id = std::to_string(i + 1);
      fit_track.target_id.insert(0, 1, 'T');  // not "T" + ...: GCC 12 -Wrestrict false positive
      for (std::size_t j = 0; j < track.state.size(); ++j) {
        fit_track.time_s.push_back(track.time_s[j]);
        fit_track.radar.push_back(PositionOf(track.state[j]));
        fit_track.reference_m.push_back(s.reference_m[j + estimates[i].first_measurement]);
      }
      first->estimates.push_back(std::move(track));
      first->fit_tracks.push_back(std::move(fit_track));
    }
    first->series = std::move(series).value();
  }
  return out;
}

Status CheckOptions(const Scenario& scenario, const MonteCarloOptions& options) {
  if (options.runs < 1) return Status::InvalidArgument("monte_carlo_runs: must be >= 1");
  if (scenario.targets.empty()) return Status::InvalidArgument("targets: none");
  for (std::size_t r = 0; r < options.report_times_s.size(); ++r) {
    const double t = options.report_times_s[r];
    const std::string path = "report_times_s[" + std::to_string(r) + "]";
    if (!std::isfinite(t) || t <= 0.0 || t > scenario.duration_s + kTimeSlack_s) {
      return Status::InvalidArgument(path + ": must lie in (0, duration_s]");
    }
    if (r > 0 && t <= options.report_times_s[r - 1]) {
      return Status::InvalidArgument(path + ": report times must increase");
    }
  }
  return Status::Ok();
}

}  // namespace

StatusOr<MonteCarloResult> RunMonteCarlo(const Scenario& scenario,
                                         const MonteCarloOptions& options_in) {
  MonteCarloOptions options = options_in;
  if (options.report_times_s.empty()) options.report_times_s = {scenario.duration_s};
  if (const Status s = CheckOptions(scenario, options); !s.ok()) return s;
  TrackerOptions tracker = options.tracker;
  tracker.noise = scenario.noise;

  // The bound and the sample counts come from the noiseless truth, the same in every run.
  // The bound is of the clean data: outliers are left out of the truth.
  Scenario clean = scenario;
  clean.outliers.fraction = 0.0;
  StatusOr<std::vector<TargetSeries>> truth = SimulateMeasurements(clean, nullptr);
  if (!truth.ok()) return truth.status();
  MonteCarloResult result;
  {
    Orientation true_orientation = WithBias(scenario.nominal, scenario.true_bias);
    true_orientation.epsilon_a_rad += scenario.sensor_bias.epsilon_a_rad;
    AngleFisherInformation fisher(true_orientation, scenario.noise);
    std::vector<std::size_t> added(truth->size(), 0);
    for (double report_time : options.report_times_s) {
      RmsPoint point;
      point.time_s = report_time;
      for (std::size_t i = 0; i < truth->size(); ++i) {
        const TargetSeries& s = (*truth)[i];
        const std::size_t count = CountUpTo(s.time_s, report_time);
        for (std::size_t k = added[i]; k < count; ++k)
          fisher.Add(s.truth_site_m[k] - scenario.sensor_bias.site_offset_m);
        added[i] = count;
        // The filter's track starts at the second measurement.
        const std::size_t skipped = options.source == TrackSource::kRaw ? 0 : 1;
        point.samples += static_cast<std::int64_t>(count > skipped ? count - skipped : 0);
      }
      StatusOr<AngleBias> bound = fisher.Stddev();
      point.crlb_stddev = bound.ok() ? bound.value() : AngleBias::Constant(INFINITY);
      result.rms_vs_time.push_back(point);
    }
  }

  const int hardware = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int threads = std::clamp(options.threads > 0 ? options.threads : hardware, 1, options.runs);
  result.threads_used = threads;

  std::vector<RunOutcome> outcomes(options.runs);
  std::atomic<int> next{0};
  std::atomic<bool> failed{false};
  std::mutex progress_mutex;
  int done = 0;
  auto worker = [&] {
    for (int run; (run = next.fetch_add(1)) < options.runs;) {
      if (failed.load() || (options.cancel != nullptr && options.cancel->load())) return;
      outcomes[run] = RunOnce(scenario, options, tracker, static_cast<std::uint64_t>(run),
                              run == 0 ? &result.first_run : nullptr);
      if (!outcomes[run].status.ok()) failed.store(true);
      if (options.progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        options.progress(++done, options.runs);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();

  for (int run = 0; run < options.runs; ++run) {
    if (!outcomes[run].status.ok()) {
      return Status(outcomes[run].status.code(),
                    "run " + std::to_string(run) + ": " + outcomes[run].status.message());
    }
  }
  if (options.cancel != nullptr && options.cancel->load()) {
    return Status::Cancelled("Monte Carlo cancelled");
  }
  // Sums in run order: the same result whatever the thread count.
  for (std::size_t r = 0; r < result.rms_vs_time.size(); ++r) {
    AngleBias sum = AngleBias::Zero(), sum_squares = AngleBias::Zero();
    for (const RunOutcome& o : outcomes) {
      sum += o.error[r];
      sum_squares += o.error[r].cwiseProduct(o.error[r]);
    }
    result.rms_vs_time[r].mean_error = sum / options.runs;
    result.rms_vs_time[r].rms_error = (sum_squares / options.runs).cwiseSqrt();
  }
  return result;
}

}  // namespace radalign::core
