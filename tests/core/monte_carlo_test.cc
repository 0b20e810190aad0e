#include "radalign/core/monte_carlo.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "radalign/core/fit.h"

namespace radalign::core {
namespace {

Scenario PaperLikeScenario(double duration_s) {
  Scenario s;
  s.nominal = {0.0, 0.0, 30 * kRadPerDeg, 15 * kRadPerDeg};
  s.true_bias = AngleBias(100.152, -50.565, -415.685) / kArcsecPerRad;
  s.duration_s = duration_s;
  s.targets = DrawTargets(4, s.nominal, s.duration_s, 1);
  return s;
}

void ExpectIdentical(const MonteCarloResult& a, const MonteCarloResult& b) {
  ASSERT_EQ(a.rms_vs_time.size(), b.rms_vs_time.size());
  for (std::size_t r = 0; r < a.rms_vs_time.size(); ++r) {
    for (int k = 0; k < 3; ++k) {
      // Bit for bit: the same streams and the same summation order.
      EXPECT_EQ(a.rms_vs_time[r].rms_error[k], b.rms_vs_time[r].rms_error[k]);
      EXPECT_EQ(a.rms_vs_time[r].mean_error[k], b.rms_vs_time[r].mean_error[k]);
      EXPECT_EQ(a.rms_vs_time[r].mean_reported_stddev[k], b.rms_vs_time[r].mean_reported_stddev[k]);
      EXPECT_GT(a.rms_vs_time[r].mean_reported_stddev[k], 0.0);
      EXPECT_EQ(a.rms_vs_time[r].coverage_1sigma[k], b.rms_vs_time[r].coverage_1sigma[k]);
    }
  }
}

TEST(MonteCarlo, ResultDoesNotDependOnThreadCount) {
  for (TrackSource source : {TrackSource::kFiltered, TrackSource::kSmoothed, TrackSource::kRaw}) {
    const Scenario s = PaperLikeScenario(20.0);
    MonteCarloOptions o;
    o.runs = 9;
    o.seed = 77;
    o.source = source;
    o.report_times_s = {5, 10, 20};
    o.threads = 1;
    const auto one = RunMonteCarlo(s, o);
    o.threads = 2;
    const auto two = RunMonteCarlo(s, o);
    ASSERT_TRUE(one.ok() && two.ok()) << one.status().message() << two.status().message();
    EXPECT_EQ(two->threads_used, 2);
    ExpectIdentical(*one, *two);
    EXPECT_GT(one->rms_vs_time[0].rms_error.norm(), 0.0);
  }
}

TEST(MonteCarlo, AnotherSeedGivesOtherDraws) {
  const Scenario s = PaperLikeScenario(10.0);
  MonteCarloOptions o;
  o.runs = 4;
  o.source = TrackSource::kRaw;
  o.seed = 1;
  const auto a = RunMonteCarlo(s, o);
  o.seed = 2;
  const auto b = RunMonteCarlo(s, o);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_NE(a->rms_vs_time[0].rms_error[0], b->rms_vs_time[0].rms_error[0]);
}

TEST(MonteCarlo, NearlyNoiselessRunsRecoverTheBias) {
  Scenario s = PaperLikeScenario(10.0);
  s.noise = {1e-6, 1e-12, 1e-12};
  MonteCarloOptions o;
  o.runs = 3;
  for (TrackSource source : {TrackSource::kRaw, TrackSource::kFiltered}) {
    o.source = source;
    const auto r = RunMonteCarlo(s, o);
    ASSERT_TRUE(r.ok()) << r.status().message();
    EXPECT_LT(r->rms_vs_time.back().rms_error.maxCoeff() * kArcsecPerRad, 1e-3);
  }
}

TEST(MonteCarlo, ErrorShrinksWithTrackingTimeAndBeatsTheMisalignment) {
  const Scenario s = PaperLikeScenario(100.0);
  MonteCarloOptions o;
  o.runs = 60;
  o.report_times_s = {10, 100};
  const auto r = RunMonteCarlo(s, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const RmsPoint& early = r->rms_vs_time[0];
  const RmsPoint& late = r->rms_vs_time[1];
  for (int k = 0; k < 3; ++k) {
    EXPECT_LT(late.rms_error[k], early.rms_error[k]) << "angle " << k;
    EXPECT_LT(late.crlb_stddev[k], early.crlb_stddev[k]) << "angle " << k;
    EXPECT_LT(late.rms_error[k], 0.2 * std::abs(s.true_bias[2])) << "angle " << k;
    // The filtered track carries no more information than the raw plots.
    EXPECT_GT(late.rms_error[k], 0.8 * late.crlb_stddev[k]) << "angle " << k;
  }
  EXPECT_EQ(late.samples, 4 * 999);  // 1000 samples a target, the filter starts at the second
}

TEST(MonteCarlo, FirstRunIsKeptForFiguresAndFitRequests) {
  const Scenario s = PaperLikeScenario(10.0);
  MonteCarloOptions o;
  o.runs = 2;
  const auto r = RunMonteCarlo(s, o);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->first_run.series.size(), 4u);
  ASSERT_EQ(r->first_run.fit_tracks.size(), 4u);
  EXPECT_EQ(r->first_run.series[0].time_s.size(), 100u);
  EXPECT_EQ(r->first_run.fit_tracks[0].radar.size(), 99u);
  EXPECT_EQ(r->first_run.fit_tracks[3].target_id, "T4");
  // Its fit tracks reproduce its last report point when fitted directly.
  const auto fit = Fit(s.nominal, r->first_run.fit_tracks, o.fit);
  ASSERT_TRUE(fit.ok());
  EXPECT_GT(fit->rms_before_m, fit->rms_after_m);
}

TEST(MonteCarlo, CancelAndProgress) {
  const Scenario s = PaperLikeScenario(10.0);
  std::atomic<bool> cancel{false};
  MonteCarloOptions o;
  o.runs = 50;
  o.threads = 2;
  o.cancel = &cancel;
  int calls = 0, last = 0;
  o.progress = [&](int done, int total) {
    ++calls;
    last = done;
    EXPECT_EQ(total, 50);
    if (done == 5) cancel.store(true);
  };
  const auto r = RunMonteCarlo(s, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kCancelled);
  EXPECT_LT(calls, 50);
  EXPECT_EQ(last, calls);
}

// --- The extended fit ----------------------------------------------------------------------

FitOptions MaximumLikelihood(std::vector<Parameter> parameters, const MeasurementNoise& noise) {
  FitOptions fit;
  fit.parameters = std::move(parameters);
  fit.solver = Solver::kLevenbergMarquardt;
  fit.noise = noise;
  return fit;
}

TEST(MonteCarlo, ExtendedFitDoesNotDependOnThreadCount) {
  Scenario s = PaperLikeScenario(10.0);
  s.sensor_bias.range_bias_m = 30.0;
  s.outliers.fraction = 0.02;
  MonteCarloOptions o;
  o.runs = 6;
  o.seed = 5;
  o.source = TrackSource::kRaw;
  o.report_times_s = {5, 10};
  o.fit = MaximumLikelihood(
      {Parameter::kEpsilon, Parameter::kTau, Parameter::kBetaA, Parameter::kRangeBias}, s.noise);
  o.fit.loss = Loss::kHuber;
  o.threads = 1;
  const auto one = RunMonteCarlo(s, o);
  o.threads = 2;
  const auto two = RunMonteCarlo(s, o);
  ASSERT_TRUE(one.ok() && two.ok()) << one.status().message() << two.status().message();
  ExpectIdentical(*one, *two);
  for (std::size_t r = 0; r < 2; ++r) {
    ASSERT_EQ(one->rms_vs_time[r].parameters.size(), 4u);
    for (std::size_t p = 0; p < 4; ++p) {
      EXPECT_EQ(one->rms_vs_time[r].parameters[p].rms_error,
                two->rms_vs_time[r].parameters[p].rms_error);
    }
  }
  EXPECT_EQ(one->rms_vs_time[1].parameters[3].parameter, Parameter::kRangeBias);
  EXPECT_GT(one->rms_vs_time[1].parameters[3].rms_error, 0.0);
}

// The extended bound of the paper's three angles is the paper's bound, also for a sensor with a
// tilt bias and a site offset, whose geometry both must see alike.
TEST(MonteCarlo, ExtendedBoundOfTheThreeAnglesIsThePaperBound) {
  Scenario s = PaperLikeScenario(20.0);
  s.sensor_bias.epsilon_a_rad = 90.0 / kArcsecPerRad;
  s.sensor_bias.site_offset_m = Vec3(300.0, -50.0, 200.0);
  MonteCarloOptions o;
  o.runs = 2;
  o.source = TrackSource::kRaw;
  o.report_times_s = {4, 20};
  const auto paper = RunMonteCarlo(s, o);
  o.fit = MaximumLikelihood({}, s.noise);
  const auto extended = RunMonteCarlo(s, o);
  ASSERT_TRUE(paper.ok() && extended.ok())
      << paper.status().message() << extended.status().message();
  for (std::size_t r = 0; r < 2; ++r) {
    const RmsPoint& e = extended->rms_vs_time[r];
    ASSERT_EQ(e.parameters.size(), 3u);
    for (int k = 0; k < 3; ++k) {
      const double want = paper->rms_vs_time[r].crlb_stddev[k];
      EXPECT_NEAR(e.crlb_stddev[k], want, 1e-9 * want) << "angle " << k;
      EXPECT_EQ(e.parameters[k].crlb_stddev, e.crlb_stddev[k]);
      EXPECT_EQ(e.parameters[k].efficiency, e.crlb_stddev[k] / e.rms_error[k]);
    }
  }
}

TEST(MonteCarlo, ExtendedFitRecoversEveryInjectedParameterFromNearlyNoiselessRuns) {
  Scenario s = PaperLikeScenario(20.0);
  s.noise = {1e-6, 1e-12, 1e-12};
  s.sensor_bias.range_bias_m = 35.0;
  s.sensor_bias.range_gain = 250e-6;
  s.sensor_bias.time_bias_s = 0.07;
  s.sensor_bias.site_offset_m = Vec3(12.0, -4.0, 7.5);
  const std::vector<Parameter> set = {
      Parameter::kEpsilon,   Parameter::kTau,       Parameter::kBetaA,
      Parameter::kRangeBias, Parameter::kRangeGain, Parameter::kTimeBias,
      Parameter::kSiteNorth, Parameter::kSiteUp,    Parameter::kSiteEast};
  MonteCarloOptions o;
  o.runs = 2;
  o.source = TrackSource::kRaw;
  o.fit = MaximumLikelihood(set, s.noise);
  const auto r = RunMonteCarlo(s, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const FullBias truth = TrueFullBias(s);
  ASSERT_EQ(r->rms_vs_time[0].parameters.size(), set.size());
  for (const ParameterStatistics& p : r->rms_vs_time[0].parameters) {
    // < 1e-6 relative (issue 4, "noiseless recovery").
    EXPECT_LT(p.rms_error, 1e-6 * std::abs(truth[Index(p.parameter)]))
        << ParameterName(p.parameter) << ": truth " << truth[Index(p.parameter)];
  }
}

TEST(MonteCarlo, UnobservableExtendedSetIsRefusedNamingTheParameters) {
  const Scenario s = PaperLikeScenario(10.0);
  MonteCarloOptions o;
  o.source = TrackSource::kRaw;
  o.fit = MaximumLikelihood(
      {Parameter::kEpsilon, Parameter::kTau, Parameter::kBetaA, Parameter::kEpsilonA}, s.noise);
  const auto r = RunMonteCarlo(s, o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(r.status().message().find("EPSILON_A"), std::string::npos) << r.status().message();
}

TEST(MonteCarlo, RefusesBadOptions) {
  const Scenario s = PaperLikeScenario(10.0);
  MonteCarloOptions o;
  o.report_times_s = {5, 4};
  auto r = RunMonteCarlo(s, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("report_times_s[1]"), std::string::npos);
  o.report_times_s = {11};
  r = RunMonteCarlo(s, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("(0, duration_s]"), std::string::npos);
  o.report_times_s = {};
  o.runs = 0;
  EXPECT_FALSE(RunMonteCarlo(s, o).ok());
}

// The Monte Carlo's reported stddev (prefix sums for raw plots and the forward filter, with the
// filter's own gains) is the one that Fit reports for run 0's tracks (gains rebuilt from them).
TEST(MonteCarlo, ReportedStddevIsWhatFitReports) {
  for (TrackSource source : {TrackSource::kFiltered, TrackSource::kSmoothed, TrackSource::kRaw}) {
    const Scenario s = PaperLikeScenario(20.0);
    MonteCarloOptions o;
    o.runs = 1;
    o.source = source;
    const auto r = RunMonteCarlo(s, o);
    ASSERT_TRUE(r.ok()) << r.status().message();
    FitOptions fit;
    if (source != TrackSource::kRaw) {
      fit.samples = source == TrackSource::kSmoothed ? SampleOrigin::kRtsSmoother
                                                     : SampleOrigin::kForwardFilter;
      fit.smoother_noise = s.noise;
    }
    const auto want = Fit(s.nominal, r->first_run.fit_tracks, fit);
    ASSERT_TRUE(want.ok()) << want.status().message();
    // Raw plots: the same sums in another order; the filter: its gains against rebuilt ones.
    const double tolerance = source == TrackSource::kRaw ? 1e-9 : 0.01;
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(r->rms_vs_time.back().mean_reported_stddev[k], want->stddev[k],
                  tolerance * want->stddev[k])
          << static_cast<int>(source) << " " << k;
    }
  }
}

}  // namespace
}  // namespace radalign::core
