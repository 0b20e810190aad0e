// Acceptance tests of the reported uncertainty (issue 12; fit.h "Uncertainty"): for every input
// kind the mean stddev that the fits report lies within 0.85-1.15 x the Monte Carlo RMS error, and
// the 1 and 2 sigma intervals cover the truth 68% and 95% of the time, within sampling error.
//
// The paper's scenario (ALIGNMENT.md defaults, targets drawn with seed 1), 400 runs an input kind.
// With N = 400 the RMS has a relative standard error of 1/sqrt(2N) = 3.5%, so the +-15% window is
// four of them; a coverage p has a standard error of sqrt(p (1 - p) / N): 2.3% at 68%, 1.1% at
// 95%, and the tests allow three. Each test prints its table (the record for README.md).
// Labelled "acceptance" in ctest.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "common/paper_scenario.h"
#include "radalign/core/fit.h"
#include "radalign/core/monte_carlo.h"
#include "radalign/core/scenario.h"

namespace radalign::core {
namespace {

constexpr int kRuns = 400;
constexpr std::uint64_t kRunSeed = 20261217;
constexpr double kMinRatio = 0.85;  // mean reported stddev / RMS error
constexpr double kMaxRatio = 1.15;
constexpr double kCoverageStandardErrors = 3.0;

using testing::PaperScenario;

void ExpectCoverage(double got, double p, const std::string& what) {
  const double standard_error = std::sqrt(p * (1.0 - p) / kRuns);
  EXPECT_NEAR(got, p, kCoverageStandardErrors * standard_error) << what;
}

// Runs the Monte Carlo and checks the last report time's three angles.
void ExpectCalibrated(const char* name, MonteCarloOptions o) {
  o.runs = kRuns;
  o.seed = kRunSeed;
  const StatusOr<MonteCarloResult> r = RunMonteCarlo(PaperScenario(), o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const RmsPoint& point = r->rms_vs_time.back();
  const char* angles[] = {"epsilon", "tau", "beta_a"};
  std::printf("%-28s %-7s %10s %10s %8s %8s %8s\n", name, "angle", "RMS [\"]", "stddev [\"]",
              "ratio", "1 sigma", "2 sigma");
  for (int k = 0; k < 3; ++k) {
    const double rms = point.rms_error[k] * kArcsecPerRad;
    const double stddev = point.mean_reported_stddev[k] * kArcsecPerRad;
    std::printf("%-28s %-7s %10.3f %10.3f %8.3f %8.3f %8.3f\n", name, angles[k], rms, stddev,
                stddev / rms, point.coverage_1sigma[k], point.coverage_2sigma[k]);
    const std::string what = std::string(name) + " " + angles[k];
    EXPECT_GE(stddev / rms, kMinRatio) << what;
    EXPECT_LE(stddev / rms, kMaxRatio) << what;
    ExpectCoverage(point.coverage_1sigma[k], 0.6827, what + " 1 sigma");
    ExpectCoverage(point.coverage_2sigma[k], 0.9545, what + " 2 sigma");
  }
}

TEST(Uncertainty, ForwardFilterTracksAreCalibrated) {
  MonteCarloOptions o;
  o.source = TrackSource::kFiltered;
  ExpectCalibrated("smoothed, forward filter", o);
}

TEST(Uncertainty, RtsSmoothedTracksAreCalibrated) {
  MonteCarloOptions o;
  o.source = TrackSource::kSmoothed;
  ExpectCalibrated("smoothed, RTS", o);
}

TEST(Uncertainty, RawPlotsWithoutANoiseModelAreCalibrated) {
  MonteCarloOptions o;
  o.source = TrackSource::kRaw;
  ExpectCalibrated("raw, no noise model", o);
}

TEST(Uncertainty, RawPlotsWithANoiseModelAreCalibrated) {
  MonteCarloOptions o;
  o.source = TrackSource::kRaw;
  o.fit.noise = MeasurementNoise{};
  o.fit.solver = Solver::kLevenbergMarquardt;
  ExpectCalibrated("raw, noise model (ML)", o);
}

}  // namespace
}  // namespace radalign::core
