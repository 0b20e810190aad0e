#include "radalign/core/monte_carlo.h"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <string>
#include <thread>

#include "radalign/core/crlb.h"
#include "radalign/core/fit.h"
#include "radalign/core/random.h"
#include "uncertainty.h"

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

// Track i of the fit: the estimate's first `count` entries against their references.
FitTrack MakeFitTrack(std::size_t i, const SmoothedTrack& track, std::size_t first_measurement,
                      const TargetSeries& series, std::size_t count) {
  FitTrack out;
  out.target_id = std::to_string(i + 1);
  out.target_id.insert(0, 1, 'T');  // not "T" + ...: GCC 12 -Wrestrict false positive
  out.time_s.assign(track.time_s.begin(), track.time_s.begin() + count);
  out.radar.reserve(count);
  out.reference_m.reserve(count);
  for (std::size_t j = 0; j < count; ++j) {
    out.radar.push_back(PositionOf(track.state[j]));
    out.reference_m.push_back(series.reference_m[j + first_measurement]);
  }
  return out;
}

// Per report time: estimate - true of every estimated parameter and the stddev its fit reported,
// zero for the others (and for a fit that reports none).
struct FitErrors {
  std::vector<FullBias> error;
  std::vector<FullBias> stddev;
};

struct RunOutcome {
  FitErrors fits;
  Status status;
};

// Which entries of a FullBias are estimated: 1 for those, 0 for the held ones.
FullBias EstimatedMask(const std::vector<Parameter>& parameters) {
  FullBias mask = FullBias::Zero();
  for (Parameter p : parameters) mask[Index(p)] = 1.0;
  return mask;
}

Status AtReportTime(double report_time_s, const Status& status) {
  return Status(status.code(),
                "report time " + std::to_string(report_time_s) + " s: " + status.message());
}

// The uncertainty of the paper's fit at report time T (fit.h "Uncertainty"): raw plots and the
// forward filter from prefix sums (PaperUncertaintySums), the RTS smoother's through the
// linearisation of each target's own pass, made once for every T. Both use the filter's own
// gains, where Fit rebuilds them from the tracks (ReportedStddevIsWhatFitReports).
class PaperUncertainty {
 public:
  PaperUncertainty(const MonteCarloOptions& options, const std::vector<TargetEstimate>& estimates)
      : options_(options), sums_(estimates.size()) {
    if (options.source != TrackSource::kSmoothed) return;
    for (const TargetEstimate& e : estimates) {
      smoothers_.emplace_back(e.pass, *options.fit.smoother_noise);
    }
  }

  // Samples [begin, end) of target i (raw plots and the forward filter).
  void Add(std::size_t i, const TargetEstimate& e, const TargetSeries& series, std::size_t begin,
           std::size_t end) {
    for (std::size_t j = begin; j < end; ++j) {
      if (options_.source == TrackSource::kRaw) {
        sums_.AddRaw(series.measured[j], series.reference_m[j]);
      } else {
        sums_.AddFiltered(i, e.pass, j, *options_.fit.smoother_noise);
      }
    }
  }

  // `smoothed`: the RTS tracks over [0, T] of the targets `targets`.
  FullBias Stddev(const Orientation& nominal, const AngleBias& bias, const Mat3& normal,
                  std::span<const FitTrack> smoothed,
                  const std::vector<std::size_t>& targets) const {
    FitSummary summary;
    summary.parameters = internal::PaperParameters();
    internal::Uncertainty u;
    if (options_.source == TrackSource::kSmoothed) {
      FullBias theta = FullBias::Zero();
      theta.head<3>() = bias;
      std::vector<const internal::RtsPropagation*> propagation;
      for (const std::size_t i : targets) propagation.push_back(&smoothers_[i]);
      u = internal::RtsUncertainty(nominal, smoothed, propagation,
                                   internal::Columns(internal::PaperParameters()), theta, {});
    } else if (options_.source == TrackSource::kRaw) {
      u = {UncertaintyMethod::kSandwich, sums_.SandwichCovariance(nominal, bias, normal)};
    } else {
      u = {UncertaintyMethod::kSmootherPropagation,
           sums_.PropagatedCovariance(nominal, bias, normal)};
    }
    internal::ApplyUncertainty(u, &summary);
    return summary.stddev;
  }

 private:
  const MonteCarloOptions& options_;
  internal::PaperUncertaintySums sums_;
  std::vector<internal::RtsPropagation> smoothers_;
};

// The paper's fit at each report time, from prefix sums (or, for the smoother, one reduction of
// [0, T] each); only the three angles are estimated.
StatusOr<FitErrors> PaperFitErrors(const Scenario& scenario, const MonteCarloOptions& options,
                                   const std::vector<TargetSeries>& series,
                                   const std::vector<TargetEstimate>& estimates) {
  FitErrors out;
  const Mat3 w_nominal = SiteToAntenna(scenario.nominal).transpose();
  AlignmentReduction prefix;  // filtered and raw: grows with T
  PaperUncertainty uncertainty(options, estimates);
  std::vector<std::size_t> added(estimates.size(), 0);
  for (double report_time : options.report_times_s) {
    AlignmentReduction reduction;
    std::vector<FitTrack> smoothed_tracks;  // the smoother's uncertainty walks them
    std::vector<std::size_t> smoothed_targets;
    for (std::size_t i = 0; i < estimates.size(); ++i) {
      const TargetEstimate& e = estimates[i];
      const std::size_t count = CountUpTo(e.track.time_s, report_time);
      if (options.source == TrackSource::kSmoothed) {
        if (count == 0) continue;
        const SmoothedTrack smoothed = Smooth(e.pass, count);
        AddToReduction(smoothed, e.first_measurement, series[i], 0, count, w_nominal, &reduction);
        smoothed_tracks.push_back(MakeFitTrack(i, smoothed, e.first_measurement, series[i], count));
        smoothed_targets.push_back(i);
      } else {
        AddToReduction(e.track, e.first_measurement, series[i], added[i], count, w_nominal,
                       &prefix);
        uncertainty.Add(i, e, series[i], added[i], count);
        added[i] = count;
      }
    }
    if (options.source != TrackSource::kSmoothed) reduction = prefix;
    StatusOr<FitSolution> fit = SolveReduced(scenario.nominal, reduction, options.fit);
    if (!fit.ok()) return AtReportTime(report_time, fit.status());
    FullBias error = FullBias::Zero();
    error.head<3>() = fit->bias - scenario.true_bias;
    out.error.push_back(error);
    const Mat3 normal = NormalMatrix(scenario.nominal, fit->bias, reduction.scatter);
    out.stddev.push_back(
        uncertainty.Stddev(scenario.nominal, fit->bias, normal, smoothed_tracks, smoothed_targets));
  }
  return out;
}

// The extended fit at each report time. It has no prefix sums, so every report time walks its
// samples.
StatusOr<FitErrors> ExtendedFitErrors(const Scenario& scenario, const MonteCarloOptions& options,
                                      const std::vector<TargetSeries>& series,
                                      const std::vector<TargetEstimate>& estimates) {
  FitErrors out;
  const FullBias truth = TrueFullBias(scenario);
  for (double report_time : options.report_times_s) {
    std::vector<FitTrack> tracks;
    for (std::size_t i = 0; i < estimates.size(); ++i) {
      const TargetEstimate& e = estimates[i];
      const std::size_t count = CountUpTo(e.track.time_s, report_time);
      if (count == 0) continue;
      SmoothedTrack smoothed;
      if (options.source == TrackSource::kSmoothed) smoothed = Smooth(e.pass, count);
      const SmoothedTrack& track = options.source == TrackSource::kSmoothed ? smoothed : e.track;
      tracks.push_back(MakeFitTrack(i, track, e.first_measurement, series[i], count));
    }
    StatusOr<FitSummary> fit = Fit(scenario.nominal, tracks, options.fit);
    if (!fit.ok()) return AtReportTime(report_time, fit.status());
    out.error.push_back((fit->value - truth).cwiseProduct(EstimatedMask(fit->parameters)));
    out.stddev.push_back(fit->stddev);
  }
  return out;
}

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

  StatusOr<FitErrors> fits = options.fit.ReportsExtended()
                                 ? ExtendedFitErrors(scenario, options, *series, estimates)
                                 : PaperFitErrors(scenario, options, *series, estimates);
  if (!fits.ok()) {
    out.status = fits.status();
    return out;
  }
  out.fits = std::move(fits).value();

  if (first != nullptr) {
    for (std::size_t i = 0; i < estimates.size(); ++i) {
      const TargetSeries& s = (*series)[i];
      SmoothedTrack track =
          options.source == TrackSource::kSmoothed ? Smooth(estimates[i].pass) : estimates[i].track;
      first->fit_tracks.push_back(
          MakeFitTrack(i, track, estimates[i].first_measurement, s, track.state.size()));
      first->estimates.push_back(std::move(track));
    }
    first->series = std::move(series).value();
  }
  return out;
}

// The paper's bound of the three angles, from the truth's samples up to each report time.
void AddAngleBound(const Scenario& scenario, const std::vector<TargetSeries>& truth,
                   MonteCarloResult* result) {
  Orientation true_orientation = WithBias(scenario.nominal, scenario.true_bias);
  true_orientation.epsilon_a_rad += scenario.sensor_bias.epsilon_a_rad;
  AngleFisherInformation fisher(true_orientation, scenario.noise);
  std::vector<std::size_t> added(truth.size(), 0);
  for (RmsPoint& point : result->rms_vs_time) {
    for (std::size_t i = 0; i < truth.size(); ++i) {
      const TargetSeries& s = truth[i];
      const std::size_t count = CountUpTo(s.time_s, point.time_s);
      for (std::size_t k = added[i]; k < count; ++k) {
        fisher.Add(s.truth_site_m[k] - scenario.sensor_bias.site_offset_m);
      }
      added[i] = count;
    }
    StatusOr<AngleBias> bound = fisher.Stddev();
    point.crlb_stddev = bound.ok() ? bound.value() : AngleBias::Constant(INFINITY);
  }
}

// The extended bound of the estimated set; the angle fields get the angles among them. An
// unobservable set has an infinite bound (the fit refuses it in every run anyway).
void AddExtendedBound(const Scenario& scenario, const std::vector<TargetSeries>& truth,
                      const std::vector<Parameter>& parameters, MonteCarloResult* result) {
  FisherInformation fisher(scenario.nominal, TrueFullBias(scenario), parameters, scenario.noise);
  std::vector<std::size_t> added(truth.size(), 0);
  for (RmsPoint& point : result->rms_vs_time) {
    for (std::size_t i = 0; i < truth.size(); ++i) {
      const TargetSeries& s = truth[i];
      const std::size_t count = CountUpTo(s.time_s, point.time_s);
      // The clean reference at the stamp, b(t_k) = truth(t_k - dt) + dt v, and its velocity
      // (straight lines); reference_m would carry the injected outliers into the bound.
      const Vec3& velocity = scenario.targets[i].velocity_mps;
      for (std::size_t k = added[i]; k < count; ++k) {
        fisher.Add(s.truth_site_m[k] + scenario.sensor_bias.time_bias_s * velocity, velocity);
      }
      added[i] = count;
    }
    StatusOr<ParameterUncertainty> bound = fisher.Bound();
    const FullBias stddev = bound.ok() ? bound->stddev : FullBias::Constant(INFINITY);
    point.crlb_stddev = AngleBias::Zero();
    for (Parameter p : parameters) {
      point.parameters.push_back({.parameter = p, .crlb_stddev = stddev[Index(p)]});
      if (Index(p) < 3) point.crlb_stddev[Index(p)] = stddev[Index(p)];
    }
  }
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

// Every run, on options.threads threads (0: one per core); run 0 keeps its tracks in
// result_out->first_run. A failed run or a cancel stops the runs not yet started.
std::vector<RunOutcome> RunAll(const Scenario& scenario, const MonteCarloOptions& options,
                               const TrackerOptions& tracker, MonteCarloResult* result_out) {
  MonteCarloResult& result = *result_out;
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
  return outcomes;
}

// 1 where |error| <= k stddev (a reported stddev only), else 0.
FullBias Within(const FullBias& error, const FullBias& stddev, double k) {
  return (stddev.array() > 0.0 && error.array().abs() <= k * stddev.array())
      .cast<double>()
      .matrix();
}

// The mean and RMS error of each parameter at each report time, and the reported stddev's mean
// and coverage, summed in run order: the same result whatever the thread count.
void AddStatistics(const std::vector<RunOutcome>& outcomes, MonteCarloResult* result) {
  const double runs = static_cast<double>(outcomes.size());
  for (std::size_t r = 0; r < result->rms_vs_time.size(); ++r) {
    FullBias sum = FullBias::Zero(), sum_squares = FullBias::Zero(), sum_stddev = FullBias::Zero();
    FullBias within_1 = FullBias::Zero(), within_2 = FullBias::Zero();
    for (const RunOutcome& o : outcomes) {
      const FullBias& error = o.fits.error[r];
      const FullBias& stddev = o.fits.stddev[r];
      sum += error;
      sum_squares += error.cwiseProduct(error);
      sum_stddev += stddev;
      within_1 += Within(error, stddev, 1.0);
      within_2 += Within(error, stddev, 2.0);
    }
    const FullBias mean = sum / runs;
    const FullBias rms = (sum_squares / runs).cwiseSqrt();
    const FullBias mean_stddev = sum_stddev / runs;
    RmsPoint& point = result->rms_vs_time[r];
    point.mean_error = mean.head<3>();
    point.rms_error = rms.head<3>();
    point.mean_reported_stddev = mean_stddev.head<3>();
    point.coverage_1sigma = within_1.head<3>() / runs;
    point.coverage_2sigma = within_2.head<3>() / runs;
    for (ParameterStatistics& p : point.parameters) {
      const int i = Index(p.parameter);
      p.mean_error = mean[i];
      p.rms_error = rms[i];
      p.efficiency = p.crlb_stddev / p.rms_error;
      p.mean_reported_stddev = mean_stddev[i];
      p.coverage_1sigma = within_1[i] / runs;
      p.coverage_2sigma = within_2[i] / runs;
    }
  }
}

// The runs declare how their tracks were made (MonteCarloOptions::fit).
FitOptions DeclaredFit(const MonteCarloOptions& options, const TrackerOptions& tracker) {
  FitOptions fit = options.fit;
  fit.smoother_noise.reset();
  if (options.source == TrackSource::kRaw) {
    fit.samples = SampleOrigin::kRaw;
  } else if (fit.noise) {
    fit.samples = SampleOrigin::kUnknownSmoother;
  } else {
    fit.samples = options.source == TrackSource::kSmoothed ? SampleOrigin::kRtsSmoother
                                                           : SampleOrigin::kForwardFilter;
    fit.smoother_noise = tracker.noise;
    fit.smoother_process_noise_m2_per_s3 = tracker.process_noise_m2_per_s3;
  }
  return fit;
}

}  // namespace

StatusOr<MonteCarloResult> RunMonteCarlo(const Scenario& scenario,
                                         const MonteCarloOptions& options_in) {
  MonteCarloOptions options = options_in;
  if (options.report_times_s.empty()) options.report_times_s = {scenario.duration_s};
  if (const Status s = CheckOptions(scenario, options); !s.ok()) return s;
  TrackerOptions tracker = options.tracker;
  tracker.noise = scenario.noise;
  options.fit = DeclaredFit(options, tracker);

  // The bound and the sample counts come from the noiseless truth, the same in every run.
  // The bound is of the clean data: outliers are left out of the truth.
  Scenario clean = scenario;
  clean.outliers.fraction = 0.0;
  StatusOr<std::vector<TargetSeries>> truth = SimulateMeasurements(clean, nullptr);
  if (!truth.ok()) return truth.status();
  MonteCarloResult result;
  for (double report_time : options.report_times_s) {
    RmsPoint point;
    point.time_s = report_time;
    for (const TargetSeries& s : *truth) {
      const std::size_t count = CountUpTo(s.time_s, report_time);
      // The filter's track starts at the second measurement.
      const std::size_t skipped = options.source == TrackSource::kRaw ? 0 : 1;
      point.samples += static_cast<std::int64_t>(count > skipped ? count - skipped : 0);
    }
    result.rms_vs_time.push_back(point);
  }
  if (options.fit.ReportsExtended()) {
    StatusOr<std::vector<Parameter>> parameters = CanonicalParameters(options.fit.parameters);
    if (!parameters.ok()) return parameters.status();
    AddExtendedBound(scenario, *truth, *parameters, &result);
  } else {
    AddAngleBound(scenario, *truth, &result);
  }

  const std::vector<RunOutcome> outcomes = RunAll(scenario, options, tracker, &result);
  for (int run = 0; run < options.runs; ++run) {
    if (!outcomes[run].status.ok()) {
      return Status(outcomes[run].status.code(),
                    "run " + std::to_string(run) + ": " + outcomes[run].status.message());
    }
  }
  if (options.cancel != nullptr && options.cancel->load()) {
    return Status::Cancelled("Monte Carlo cancelled");
  }
  AddStatistics(outcomes, &result);
  return result;
}

}  // namespace radalign::core
