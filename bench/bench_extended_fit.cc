// Google Benchmark of the extended fit (core::Fit, fit.h): time per fit for each
// solver and representative parameter sets at 10^3 .. 10^6 samples, with the paper's fit
// (core::Fit, Nelder-Mead) as the baseline of the same run.
//
// Data: the spec's defaults (nominal beta_a = 30 deg, eps_a = 15 deg, the paper's biases, 4
// targets from DrawTargets(seed 1), 100 s, sigma_R = 50 m, sigma_u = sigma_v = 0.002) plus the
// extended truth (dR = 25 m, k = 3e-4, dt = 0.04 s, site (12, -5, 8) m), raw measurements. The
// sample count grows through the rate, so the geometry is the same for every N.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "radalign/core/fit.h"
#include "radalign/core/random.h"
#include "radalign/core/scenario.h"

namespace {

namespace core = radalign::core;
using P = core::Parameter;

constexpr double kArcsec = 1.0 / core::kArcsecPerRad;
constexpr int kTargets = 4;
constexpr double kDuration_s = 100.0;

struct Data {
  core::Orientation nominal;
  std::vector<core::FitTrack> tracks;
};

// Built once per N, outside any timed loop. `extended` injects the extended truth as well.
const Data& MakeData(std::int64_t samples, bool extended) {
  static std::map<std::pair<std::int64_t, bool>, Data> cache;
  const auto key = std::make_pair(samples, extended);
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  core::Scenario s;
  s.nominal.beta_a_rad = 30.0 * core::kRadPerDeg;
  s.nominal.epsilon_a_rad = 15.0 * core::kRadPerDeg;
  s.true_bias = core::AngleBias(100.152, -50.565, -415.685) * kArcsec;
  if (extended) {
    s.sensor_bias.range_bias_m = 25.0;
    s.sensor_bias.range_gain = 3e-4;
    s.sensor_bias.time_bias_s = 0.04;
    s.sensor_bias.site_offset_m = core::Vec3(12.0, -5.0, 8.0);
  }
  s.duration_s = kDuration_s;
  s.rate_hz = static_cast<double>(samples) / (kTargets * kDuration_s);
  s.targets = core::DrawTargets(kTargets, s.nominal, kDuration_s, 1);
  core::Rng rng(2);
  const auto series = core::SimulateMeasurements(s, &rng);
  Data d;
  d.nominal = s.nominal;
  if (series.ok()) {
    for (const core::TargetSeries& t : *series) {
      core::FitTrack f;
      f.target_id = "T";
      f.target_id += std::to_string(d.tracks.size() + 1);
      f.time_s = t.time_s;
      f.radar = t.measured;
      f.reference_m = t.reference_m;
      d.tracks.push_back(std::move(f));
    }
  }
  return cache[key] = std::move(d);
}

const std::vector<P> kPaper = {P::kEpsilon, P::kTau, P::kBetaA};
const std::vector<P> kSite = {P::kEpsilon,   P::kTau,    P::kBetaA,
                              P::kSiteNorth, P::kSiteUp, P::kSiteEast};
const std::vector<P> kNine = {P::kEpsilon,  P::kTau,       P::kBetaA,  P::kRangeBias, P::kRangeGain,
                              P::kTimeBias, P::kSiteNorth, P::kSiteUp, P::kSiteEast};

struct Case {
  std::string name;
  std::vector<P> parameters;
  core::Solver solver;
  core::Loss loss = core::Loss::kSquared;
  bool ml = false;
  std::int64_t max_samples = 1000000;  // the per-sample solvers stop earlier
};

void BM_PaperFitAlignment(benchmark::State& state) {
  const Data& d = MakeData(state.range(0), false);
  const core::FitOptions options;  // Nelder-Mead
  for (auto _ : state) {
    auto fit = core::Fit(d.nominal, d.tracks, options);
    if (!fit.ok()) state.SkipWithError(fit.status().message().c_str());
    benchmark::DoNotOptimize(fit);
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}

void RunCase(benchmark::State& state, const Case& c) {
  const Data& d = MakeData(state.range(0), c.parameters.size() > 3);
  core::FitOptions o;
  o.parameters = c.parameters;
  o.solver = c.solver;
  o.loss = c.loss;
  if (c.ml) o.noise = core::MeasurementNoise{};
  int evaluations = 0;
  std::string termination;
  for (auto _ : state) {
    auto fit = core::Fit(d.nominal, d.tracks, o);
    if (!fit.ok()) {
      state.SkipWithError(fit.status().message().c_str());
      break;
    }
    evaluations = fit->evaluations;
    termination = std::string(core::TerminationName(fit->termination));
    benchmark::DoNotOptimize(fit);
  }
  state.counters["evaluations"] = evaluations;
  state.SetLabel(termination);
  state.SetItemsProcessed(state.iterations() * state.range(0));
}

const int kRegistered = [] {
  for (std::int64_t n : {1000, 10000, 100000, 1000000}) {
    benchmark::RegisterBenchmark("PaperFitAlignment/NelderMead", BM_PaperFitAlignment)
        ->Arg(n)
        ->Unit(benchmark::kMillisecond);
  }
  const std::vector<Case> cases = {
      {"paper3/NelderMead", kPaper, core::Solver::kNelderMead},
      {"paper3/ClosedForm", kPaper, core::Solver::kClosedForm},
      {"paper3/LM", kPaper, core::Solver::kLevenbergMarquardt},
      {"paper3/LM_ML", kPaper, core::Solver::kLevenbergMarquardt, core::Loss::kSquared, true},
      {"paper3/NelderMead_ML", kPaper, core::Solver::kNelderMead, core::Loss::kSquared, true,
       10000},
      {"site6/Kabsch", kSite, core::Solver::kClosedForm},
      {"site6/LM", kSite, core::Solver::kLevenbergMarquardt},
      {"site6/NelderMead", kSite, core::Solver::kNelderMead},
      {"nine/LM", kNine, core::Solver::kLevenbergMarquardt},
      {"nine/NelderMead", kNine, core::Solver::kNelderMead},
      {"nine/LM_ML", kNine, core::Solver::kLevenbergMarquardt, core::Loss::kSquared, true},
      {"nine/LM_ML_Cauchy", kNine, core::Solver::kLevenbergMarquardt, core::Loss::kCauchy, true},
      {"nine/LM_Huber", kNine, core::Solver::kLevenbergMarquardt, core::Loss::kHuber, false},
      {"nine/NelderMead_ML", kNine, core::Solver::kNelderMead, core::Loss::kSquared, true, 1000},
  };
  for (const Case& c : cases) {
    for (std::int64_t n : {1000, 10000, 100000, 1000000}) {
      if (n > c.max_samples) continue;
      benchmark::RegisterBenchmark(("FitExtended/" + c.name).c_str(),
                                   [c](benchmark::State& s) { RunCase(s, c); })
          ->Arg(n)
          ->Unit(benchmark::kMillisecond);
    }
  }
  return 0;
}();

}  // namespace
