// Google Benchmark programs for radalign::core: the alignment fit end to end, its one-pass
// reduction and O(1) solve apart, the tracker's forward pass and RTS smoother, and the paper's
// Monte Carlo (ALIGNMENT.md "Alignment fit", "Smoothing filter", "Figures to reproduce").
//
// Synthetic data are the spec's defaults: nominal beta_a = 30 deg, eps_a = 15 deg, the paper's
// biases, 4 targets from DrawTargets(seed 1), sigma_R = 50 m, sigma_u = sigma_v = 0.002. Results
// and the commands that made them are in BENCHMARKS.md.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "radalign/core/fit.h"
#include "radalign/core/frames.h"
#include "radalign/core/monte_carlo.h"
#include "radalign/core/random.h"
#include "radalign/core/scenario.h"
#include "radalign/core/tracker.h"

namespace {

namespace core = radalign::core;

constexpr double kArcsec = 1.0 / core::kArcsecPerRad;
constexpr int kTargets = 4;
constexpr double kDuration_s = 100.0;
constexpr std::uint64_t kTargetSeed = 1;
constexpr std::uint64_t kNoiseSeed = 2;

core::Scenario PaperScenario(double duration_s, double rate_hz) {
  core::Scenario s;
  s.nominal.beta_a_rad = 30.0 * core::kRadPerDeg;
  s.nominal.epsilon_a_rad = 15.0 * core::kRadPerDeg;
  s.true_bias = core::AngleBias(100.152, -50.565, -415.685) * kArcsec;
  s.duration_s = duration_s;
  s.rate_hz = rate_hz;
  s.targets = core::DrawTargets(kTargets, s.nominal, duration_s, kTargetSeed);
  return s;
}

// Fit inputs with `samples` samples in all. The sample count grows through the rate, not the
// duration: over much more than 100 s the targets leave the field of view and DrawTargets cannot
// place four of them. The geometry is then the same for every N.
struct FitData {
  core::Orientation nominal;
  std::vector<core::FitTrack> tracks;
  std::vector<core::Vec3> antenna_m;    // a_k = R p(u, v), for the reduction alone
  std::vector<core::Vec3> reference_m;  // b_k
};

const FitData& Data(std::int64_t samples) {
  static std::map<std::int64_t, FitData> cache;  // built once per N, outside any timed loop
  auto it = cache.find(samples);
  if (it != cache.end()) return it->second;
  const double rate_hz = static_cast<double>(samples) / (kTargets * kDuration_s);
  const core::Scenario scenario = PaperScenario(kDuration_s, rate_hz);
  core::Rng rng(kNoiseSeed);
  const auto series = core::SimulateMeasurements(scenario, &rng);
  FitData data;
  data.nominal = scenario.nominal;
  if (!series.ok() || scenario.targets.size() != kTargets) return cache[samples] = data;
  for (const core::TargetSeries& s : *series) {
    core::FitTrack t;
    t.target_id = "T";  // "T" + std::to_string(...) trips GCC 12's -Wrestrict false positive
    t.target_id += std::to_string(data.tracks.size() + 1);
    t.time_s = s.time_s;
    t.radar = s.measured;
    t.reference_m = s.truth_site_m;
    for (std::size_t k = 0; k < s.measured.size(); ++k) {
      data.antenna_m.push_back(core::BiconicToAntenna(s.measured[k]));
      data.reference_m.push_back(s.truth_site_m[k]);
    }
    data.tracks.push_back(std::move(t));
  }
  return cache[samples] = std::move(data);
}

bool CheckData(benchmark::State& state, const FitData& data) {
  if (static_cast<std::int64_t>(data.antenna_m.size()) == state.range(0)) return true;
  state.SkipWithError("could not simulate the requested samples");
  return false;
}

core::AlignmentReduction Reduce(const FitData& data) {
  const core::Mat3 w_nominal = core::SiteToAntenna(data.nominal).transpose();
  core::AlignmentReduction r;
  for (std::size_t k = 0; k < data.antenna_m.size(); ++k) {
    r.Add(data.antenna_m[k], data.reference_m[k], w_nominal);
  }
  return r;
}

// Seconds per sample: the iteration-invariant rate N * iterations / time, inverted.
benchmark::Counter PerSample(std::int64_t samples) {
  return benchmark::Counter(
      static_cast<double>(samples),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// core::Fit end to end: validation, the reduction pass, the solve and the residual pass.
void BM_Fit(benchmark::State& state, core::Solver solver) {
  const FitData& data = Data(state.range(0));
  if (!CheckData(state, data)) return;
  core::FitOptions options;
  options.solver = solver;
  int evaluations = 0;
  for (auto _ : state) {
    auto fit = core::Fit(data.nominal, data.tracks, options);
    if (!fit.ok()) {
      state.SkipWithError(fit.status().message().c_str());
      return;
    }
    evaluations = fit->evaluations;
    benchmark::DoNotOptimize(fit->bias());
  }
  state.counters["evaluations"] = evaluations;
  state.counters["samples"] = static_cast<double>(state.range(0));
  state.counters["time_per_sample"] = PerSample(state.range(0));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK_CAPTURE(BM_Fit, NelderMead, core::Solver::kNelderMead)
    ->ArgName("samples")
    ->RangeMultiplier(10)
    ->Range(1000, 1000000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Fit, ClosedForm, core::Solver::kClosedForm)
    ->ArgName("samples")
    ->RangeMultiplier(10)
    ->Range(1000, 1000000)
    ->Unit(benchmark::kMicrosecond);

// The reported uncertainty's cost (fit.h "Uncertainty"): the same Nelder-Mead fit with each origin
// declared. kUnknownSmoother computes none (the API's default request); kRaw adds the sandwich's
// pass over the samples; the declared smoothers rebuild the filter on every track and sweep it
// twice. The samples are raw plots: the propagation's cost does not depend on their values.
void BM_FitUncertainty(benchmark::State& state, core::SampleOrigin origin) {
  const FitData& data = Data(state.range(0));
  if (!CheckData(state, data)) return;
  core::FitOptions options;
  options.samples = origin;
  if (origin == core::SampleOrigin::kForwardFilter || origin == core::SampleOrigin::kRtsSmoother) {
    options.smoother_noise = core::MeasurementNoise{};
  }
  for (auto _ : state) {
    auto fit = core::Fit(data.nominal, data.tracks, options);
    if (!fit.ok()) {
      state.SkipWithError(fit.status().message().c_str());
      return;
    }
    benchmark::DoNotOptimize(fit->stddev);
  }
  state.counters["time_per_sample"] = PerSample(state.range(0));
}
BENCHMARK_CAPTURE(BM_FitUncertainty, UnknownSmoother, core::SampleOrigin::kUnknownSmoother)
    ->ArgName("samples")
    ->Arg(4000)
    ->Arg(100000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_FitUncertainty, RawSandwich, core::SampleOrigin::kRaw)
    ->ArgName("samples")
    ->Arg(4000)
    ->Arg(100000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_FitUncertainty, ForwardFilter, core::SampleOrigin::kForwardFilter)
    ->ArgName("samples")
    ->Arg(4000)
    ->Arg(100000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_FitUncertainty, RtsSmoother, core::SampleOrigin::kRtsSmoother)
    ->ArgName("samples")
    ->Arg(4000)
    ->Arg(100000)
    ->Unit(benchmark::kMicrosecond);

// The one-pass reduction alone, from antenna-frame vectors computed beforehand.
void BM_Reduction(benchmark::State& state) {
  const FitData& data = Data(state.range(0));
  if (!CheckData(state, data)) return;
  for (auto _ : state) {
    core::AlignmentReduction r = Reduce(data);
    benchmark::DoNotOptimize(r);
  }
  state.counters["time_per_sample"] = PerSample(state.range(0));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_Reduction)
    ->ArgName("samples")
    ->RangeMultiplier(10)
    ->Range(1000, 1000000)
    ->Unit(benchmark::kMicrosecond);

// The solve from a prebuilt reduction: its cost must not depend on N.
void BM_SolveReduced(benchmark::State& state, core::Solver solver) {
  const FitData& data = Data(state.range(0));
  if (!CheckData(state, data)) return;
  const core::AlignmentReduction reduction = Reduce(data);
  core::FitOptions options;
  options.solver = solver;
  int evaluations = 0;
  for (auto _ : state) {
    auto solved = core::SolveReduced(data.nominal, reduction, options);
    if (!solved.ok()) {
      state.SkipWithError(solved.status().message().c_str());
      return;
    }
    evaluations = solved->evaluations;
    benchmark::DoNotOptimize(solved->bias);
  }
  state.counters["evaluations"] = evaluations;
  state.counters["samples"] = static_cast<double>(state.range(0));
}
BENCHMARK_CAPTURE(BM_SolveReduced, NelderMead, core::Solver::kNelderMead)
    ->ArgName("samples")
    ->Arg(1000)
    ->Arg(1000000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_SolveReduced, ClosedForm, core::Solver::kClosedForm)
    ->ArgName("samples")
    ->Arg(1000)
    ->Arg(1000000)
    ->Unit(benchmark::kMicrosecond);

// One evaluation of the reduced objective, set up as SolveReduced does (about the closed form):
// what each Nelder-Mead step costs without NLopt's own bookkeeping.
void BM_ReducedObjective(benchmark::State& state) {
  const FitData& data = Data(1000);
  if (data.antenna_m.size() != 1000) {
    state.SkipWithError("could not simulate the samples");
    return;
  }
  const core::AlignmentReduction reduction = Reduce(data);
  const core::AngleBias closed_form = core::ClosedFormBias(data.nominal, reduction);
  const core::Mat3 w_nominal = core::SiteToAntenna(data.nominal).transpose();
  const core::Mat3 w0 = core::SiteToAntenna(core::WithBias(data.nominal, closed_form)).transpose();
  const core::ReducedObjective objective(data.nominal, reduction.About(w_nominal, w0), w0);
  core::AngleBias theta = closed_form;
  for (auto _ : state) {
    benchmark::DoNotOptimize(theta);  // a fresh theta each time, as in the simplex
    benchmark::DoNotOptimize(objective(theta));
  }
}
BENCHMARK(BM_ReducedObjective);

// One target of the paper's scenario: 100 s at 10 Hz, 1000 measurements.
struct TrackData {
  core::TargetSeries series;
  core::TrackerOptions options;
};

const TrackData& Track() {
  static const TrackData data = [] {
    const core::Scenario scenario = PaperScenario(kDuration_s, 10.0);
    core::Rng rng(kNoiseSeed);
    auto series = core::SimulateMeasurements(scenario, &rng);
    TrackData d;
    d.options.noise = scenario.noise;
    if (series.ok() && !series->empty()) d.series = series->front();
    return d;
  }();
  return data;
}

void BM_TrackerStep(benchmark::State& state) {
  const TrackData& track = Track();
  std::size_t steps = 0;
  for (auto _ : state) {
    auto pass = core::RunFilter(track.series.time_s, track.series.measured, track.options);
    if (!pass.ok()) {
      state.SkipWithError(pass.status().message().c_str());
      return;
    }
    steps = pass->filtered.size();  // one entry per measurement after the first
    benchmark::DoNotOptimize(pass->filtered.back());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(steps));
}
BENCHMARK(BM_TrackerStep)->Unit(benchmark::kMicrosecond);

void BM_Smooth(benchmark::State& state) {
  const TrackData& track = Track();
  auto pass = core::RunFilter(track.series.time_s, track.series.measured, track.options);
  if (!pass.ok()) {
    state.SkipWithError(pass.status().message().c_str());
    return;
  }
  for (auto _ : state) {
    core::SmoothedTrack smoothed = core::Smooth(*pass);
    benchmark::DoNotOptimize(smoothed.state.front());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(pass->filtered.size()));
}
BENCHMARK(BM_Smooth)->Unit(benchmark::kMicrosecond);

// Paper Fig. 4: 500 runs of simulate -> EKF -> fit at 20 report times. Wall time is the figure,
// so real time is measured, and the CPU column counts every thread of the process.
void BM_PaperMonteCarlo(benchmark::State& state) {
  const core::Scenario scenario = PaperScenario(kDuration_s, 10.0);
  core::MonteCarloOptions options;
  options.runs = 500;
  options.seed = 1;
  for (int t = 5; t <= 100; t += 5) options.report_times_s.push_back(t);
  options.source = core::TrackSource::kFiltered;
  options.threads = static_cast<int>(state.range(0));
  int threads_used = 0;
  for (auto _ : state) {
    auto result = core::RunMonteCarlo(scenario, options);
    if (!result.ok()) {
      state.SkipWithError(result.status().message().c_str());
      return;
    }
    threads_used = result->threads_used;
    benchmark::DoNotOptimize(result->rms_vs_time.back().rms_error);
  }
  state.counters["threads_used"] = threads_used;
  state.counters["runs_per_s"] =
      benchmark::Counter(options.runs, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_PaperMonteCarlo)
    ->ArgName("threads")
    ->Arg(1)
    ->Arg(2)
    ->Iterations(1)
    ->UseRealTime()
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
