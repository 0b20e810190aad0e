#include "radalign/core/scenario.h"

#include <gtest/gtest.h>

namespace radalign::core {
namespace {

const Orientation kPaperNominal{0.0, 0.0, 30 * kRadPerDeg, 15 * kRadPerDeg};

TEST(Scenario, SampleTimesAreMultiplesOfThePeriod) {
  EXPECT_EQ(SampleCount(100.0, 10.0), 1000);
  EXPECT_EQ(SampleCount(30.0, 10.0), 300);
  Scenario s;
  s.nominal = kPaperNominal;
  s.duration_s = 2.0;
  s.rate_hz = 5.0;
  s.targets = DrawTargets(1, s.nominal, s.duration_s, 3);
  const auto series = SimulateMeasurements(s, nullptr);
  ASSERT_TRUE(series.ok());
  ASSERT_EQ((*series)[0].time_s.size(), 10u);
  EXPECT_DOUBLE_EQ((*series)[0].time_s[9], 1.8);
}

TEST(Scenario, DrawnTargetsFollowTheSpecDefaults) {
  const RandomTargetOptions o;
  const auto targets = DrawTargets(200, kPaperNominal, 100.0, 5);
  ASSERT_EQ(targets.size(), 200u);
  for (const TargetMotion& t : targets) {
    const Vec3& r = t.position_m;
    const double range = r.norm();
    EXPECT_GE(range, o.min_range_m);
    EXPECT_LE(range, o.max_range_m);
    const double elevation = std::asin(r[1] / range);
    EXPECT_GE(elevation, o.min_elevation_rad - 1e-12);
    EXPECT_LE(elevation, o.max_elevation_rad + 1e-12);
    const double azimuth = std::atan2(r[2], r[0]);  // from north towards east
    EXPECT_LE(std::abs(azimuth - kPaperNominal.beta_a_rad), o.azimuth_half_width_rad + 1e-12);
    EXPECT_EQ(t.velocity_mps[1], 0.0);  // level flight
    EXPECT_GE(t.velocity_mps.norm(), o.min_speed_mps - 1e-9);
    EXPECT_LE(t.velocity_mps.norm(), o.max_speed_mps + 1e-9);
  }
}

TEST(Scenario, SameSeedSameDrawsOtherSeedOtherDraws) {
  const auto a = DrawTargets(4, kPaperNominal, 100.0, 1);
  const auto b = DrawTargets(4, kPaperNominal, 100.0, 1);
  const auto c = DrawTargets(4, kPaperNominal, 100.0, 2);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(a[i].position_m, b[i].position_m);
    EXPECT_NE(a[i].position_m, c[i].position_m);
  }
}

TEST(Scenario, ImpossibleFieldOfViewGivesFewerTargets) {
  RandomTargetOptions o;
  o.min_elevation_rad = o.max_elevation_rad = 89.0 * kRadPerDeg;  // overhead: outside the view
  EXPECT_TRUE(DrawTargets(2, Orientation{}, 10.0, 1, o).empty());
}

TEST(Scenario, MeasurementNoiseHasTheConfiguredStatistics) {
  Scenario s;
  s.nominal = kPaperNominal;
  s.true_bias = AngleBias(1e-3, -1e-3, 2e-3);
  s.targets = DrawTargets(4, s.nominal, s.duration_s, 8);
  Rng rng(42);
  const auto series = SimulateMeasurements(s, &rng);
  ASSERT_TRUE(series.ok());
  double sum[3] = {}, sum_sq[3] = {};
  int n = 0;
  const Mat3 a_true = SiteToAntenna(WithBias(s.nominal, s.true_bias));
  for (const TargetSeries& t : *series) {
    for (std::size_t k = 0; k < t.measured.size(); ++k) {
      // Truth is seen from the true orientation.
      const Biconic truth = SiteToBiconic(a_true, t.truth_site_m[k]);
      EXPECT_NEAR(truth.sin_phi_b, t.truth[k].sin_phi_b, 1e-15);
      const double e[3] = {t.measured[k].range_m - truth.range_m,
                           t.measured[k].sin_phi_b - truth.sin_phi_b,
                           t.measured[k].sin_phi_h - truth.sin_phi_h};
      for (int i = 0; i < 3; ++i) {
        sum[i] += e[i];
        sum_sq[i] += e[i] * e[i];
      }
      ++n;
    }
  }
  const double sigma[3] = {s.noise.sigma_range_m, s.noise.sigma_sin_phi_b, s.noise.sigma_sin_phi_h};
  for (int i = 0; i < 3; ++i) {
    // 4000 draws: the mean within 4 standard errors, the standard deviation within 5%.
    EXPECT_LT(std::abs(sum[i] / n), 4.0 * sigma[i] / std::sqrt(n)) << "component " << i;
    EXPECT_NEAR(std::sqrt(sum_sq[i] / n), sigma[i], 0.05 * sigma[i]) << "component " << i;
  }
}

TEST(Scenario, TargetBehindTheAntennaIsRefused) {
  Scenario s;
  s.nominal = kPaperNominal;
  s.targets = {{Vec3(-40e3, 1e3, -20e3), Vec3(0, 0, 0)}};  // opposite the boresight
  const auto series = SimulateMeasurements(s, nullptr);
  ASSERT_FALSE(series.ok());
  EXPECT_NE(series.status().message().find("targets[0]: behind the antenna"), std::string::npos)
      << series.status().message();
}

TEST(Scenario, BadDurationOrRateIsRefused) {
  Scenario s;
  s.targets = DrawTargets(1, s.nominal, 10.0, 1);
  s.duration_s = 0.0;
  EXPECT_NE(SimulateMeasurements(s, nullptr).status().message().find("duration_s"),
            std::string::npos);
  s.duration_s = 10.0;
  s.rate_hz = NAN;
  EXPECT_NE(SimulateMeasurements(s, nullptr).status().message().find("rate_hz"), std::string::npos);
}

}  // namespace
}  // namespace radalign::core
