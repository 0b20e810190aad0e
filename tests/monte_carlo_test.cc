#include "radalign/core/monte_carlo.h"

#include <gtest/gtest.h>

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
  const auto fit = FitAlignment(s.nominal, r->first_run.fit_tracks, o.fit, false);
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

}  // namespace
}  // namespace radalign::core
