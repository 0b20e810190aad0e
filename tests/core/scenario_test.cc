#include "radalign/core/scenario.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <utility>

#include "radalign/core/fit.h"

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

// Every parameter of the extended model away from zero, of realistic size.
Scenario ExtendedScenario() {
  Scenario s;
  s.nominal = kPaperNominal;
  s.true_bias = AngleBias(100.152, -50.565, -415.685) / kArcsecPerRad;
  s.sensor_bias.epsilon_a_rad = 60.0 / kArcsecPerRad;
  s.sensor_bias.range_bias_m = 35.0;
  s.sensor_bias.range_gain = 250e-6;
  s.sensor_bias.time_bias_s = 0.07;
  s.sensor_bias.site_offset_m = Vec3(12.0, -4.0, 7.5);
  s.duration_s = 20.0;
  s.targets = DrawTargets(4, s.nominal, s.duration_s, 11);
  return s;
}

Vec3 ReferenceAt(const TargetMotion& t, double time_s) {
  return t.position_m + t.velocity_mps * time_s;
}

// ALIGNMENT.md "The extended bias model", both forms, written out here from the spec's equations.
TEST(Scenario, NoiselessInjectedTruthSatisfiesTheModelEquations) {
  const Scenario s = ExtendedScenario();
  const SensorBias& b = s.sensor_bias;
  const auto series = SimulateMeasurements(s, nullptr);
  ASSERT_TRUE(series.ok()) << series.status().message();
  Orientation true_orientation = s.nominal;
  true_orientation.epsilon_rad += s.true_bias[0];
  true_orientation.tau_rad += s.true_bias[1];
  true_orientation.beta_a_rad += s.true_bias[2];
  true_orientation.epsilon_a_rad += b.epsilon_a_rad;
  const Mat3 a = EpsilonMatrix(true_orientation.epsilon_a_rad) *
                 BetaMatrix(true_orientation.beta_a_rad) * TauMatrix(true_orientation.tau_rad) *
                 EpsilonMatrix(true_orientation.epsilon_rad);
  constexpr double kPositionTol_m = 1e-6;  // 1e-11 of the 35-75 km ranges
  constexpr double kSineTol = 1e-12;
  for (std::size_t i = 0; i < series->size(); ++i) {
    const TargetSeries& t = (*series)[i];
    ASSERT_EQ(t.time_s.size(), 200u);
    EXPECT_TRUE(t.outlier_samples.empty());
    for (std::size_t k = 0; k < t.time_s.size(); ++k) {
      SCOPED_TRACE("target " + std::to_string(i) + " sample " + std::to_string(k));
      const Biconic& z = t.measured[k];
      EXPECT_EQ(z.range_m, t.truth[k].range_m);  // no noise stream: measured == truth
      // The reference reports b(t) for the stamp t; the radar measured b(t - dt).
      const Vec3 b_stamp = ReferenceAt(s.targets[i], t.time_s[k]);
      const Vec3 b_taken = ReferenceAt(s.targets[i], t.time_s[k] - b.time_bias_s);
      EXPECT_LT((t.reference_m[k] - b_stamp).norm(), 1e-9);
      EXPECT_LT((t.truth_site_m[k] - b_taken).norm(), 1e-9);
      // Site-space form: A^T ((R - dR) / (1 + k)) p(u, v) + s = b(t - dt).
      const double corrected_range_m = (z.range_m - b.range_bias_m) / (1.0 + b.range_gain);
      const Vec3 site_m =
          a.transpose() * (corrected_range_m * DirectionCosines(z.sin_phi_b, z.sin_phi_h)) +
          b.site_offset_m;
      EXPECT_LT((site_m - b_taken).norm(), kPositionTol_m) << (site_m - b_taken).transpose();
      // Measurement-space form: (R, u, v) of A (b(t - dt) - s), then R -> (1 + k) R + dR.
      const Vec3 r_a = a * (b_taken - b.site_offset_m);
      EXPECT_NEAR(z.range_m, (1.0 + b.range_gain) * r_a.norm() + b.range_bias_m, kPositionTol_m);
      EXPECT_NEAR(z.sin_phi_b, r_a[1] / r_a.norm(), kSineTol);
      EXPECT_NEAR(z.sin_phi_h, r_a[2] / r_a.norm(), kSineTol);
    }
    // The rates are those of the reading with respect to the stamps: central differences.
    const double dt = 1.0 / s.rate_hz;
    for (std::size_t k = 1; k + 1 < t.time_s.size(); k += 37) {
      const BiconicRates& r = t.truth_rates[k];
      EXPECT_NEAR(r.range_rate_mps, (t.truth[k + 1].range_m - t.truth[k - 1].range_m) / (2 * dt),
                  1e-3);
      EXPECT_NEAR(r.sin_phi_b_rate_per_s,
                  (t.truth[k + 1].sin_phi_b - t.truth[k - 1].sin_phi_b) / (2 * dt), 1e-9);
      EXPECT_NEAR(r.sin_phi_h_rate_per_s,
                  (t.truth[k + 1].sin_phi_h - t.truth[k - 1].sin_phi_h) / (2 * dt), 1e-9);
    }
  }
}

// The simulation and the extended fit share one convention: core's MeasureWithBias.
TEST(Scenario, InjectedTruthIsTheExtendedFitsMeasurementModel) {
  const Scenario s = ExtendedScenario();
  const auto series = SimulateMeasurements(s, nullptr);
  ASSERT_TRUE(series.ok()) << series.status().message();
  const FullBias truth = TrueFullBias(s);
  for (const TargetSeries& t : *series) {
    for (std::size_t k = 0; k < t.time_s.size(); k += 13) {
      const Biconic model = MeasureWithBias(s.nominal, truth, t.truth_site_m[k]);
      EXPECT_NEAR(t.truth[k].range_m, model.range_m, 1e-7);
      EXPECT_NEAR(t.truth[k].sin_phi_b, model.sin_phi_b, 1e-14);
      EXPECT_NEAR(t.truth[k].sin_phi_h, model.sin_phi_h, 1e-14);
    }
  }
}

TEST(Scenario, TrueFullBiasListsEveryInjectedParameter) {
  const Scenario s = ExtendedScenario();
  const FullBias truth = TrueFullBias(s);
  EXPECT_EQ(truth[Index(Parameter::kEpsilon)], s.true_bias[0]);
  EXPECT_EQ(truth[Index(Parameter::kTau)], s.true_bias[1]);
  EXPECT_EQ(truth[Index(Parameter::kBetaA)], s.true_bias[2]);
  EXPECT_EQ(truth[Index(Parameter::kEpsilonA)], s.sensor_bias.epsilon_a_rad);
  EXPECT_EQ(truth[Index(Parameter::kRangeBias)], 35.0);
  EXPECT_EQ(truth[Index(Parameter::kRangeGain)], 250e-6);
  EXPECT_EQ(truth[Index(Parameter::kTimeBias)], 0.07);
  EXPECT_EQ(truth[Index(Parameter::kSiteNorth)], 12.0);
  EXPECT_EQ(truth[Index(Parameter::kSiteUp)], -4.0);
  EXPECT_EQ(truth[Index(Parameter::kSiteEast)], 7.5);
}

TEST(Scenario, ThePaperSensorHasItsReferenceAtItsTruth) {
  Scenario s = ExtendedScenario();
  s.sensor_bias = SensorBias{};
  Rng rng(3);
  const auto series = SimulateMeasurements(s, &rng);
  ASSERT_TRUE(series.ok());
  const Mat3 a_true = SiteToAntenna(WithBias(s.nominal, s.true_bias));
  for (const TargetSeries& t : *series) {
    EXPECT_TRUE(t.outlier_samples.empty());
    for (std::size_t k = 0; k < t.time_s.size(); ++k) {
      EXPECT_EQ(t.reference_m[k], t.truth_site_m[k]);
      const Biconic truth = SiteToBiconic(a_true, t.truth_site_m[k]);
      EXPECT_EQ(t.truth[k].range_m, truth.range_m);
      EXPECT_EQ(t.truth[k].sin_phi_b, truth.sin_phi_b);
      EXPECT_EQ(t.truth[k].sin_phi_h, truth.sin_phi_h);
    }
  }
}

TEST(Scenario, OutliersHaveTheirFractionAndScaleAndLeaveTheNoiseAlone) {
  Scenario s = ExtendedScenario();
  s.duration_s = 100.0;
  s.targets = DrawTargets(4, s.nominal, s.duration_s, 12);
  Rng clean_noise(21);
  const auto clean = SimulateMeasurements(s, &clean_noise);
  ASSERT_TRUE(clean.ok()) << clean.status().message();

  s.outliers = {.fraction = 0.05, .scale_m = 3000.0};
  Rng noise(21), outlier_rng(22);
  const auto dirty = SimulateMeasurements(s, &noise, &outlier_rng);
  ASSERT_TRUE(dirty.ok()) << dirty.status().message();
  int n = 0, outliers = 0;
  Vec3 direction_sum = Vec3::Zero();
  for (std::size_t i = 0; i < dirty->size(); ++i) {
    const TargetSeries& t = (*dirty)[i];
    const TargetSeries& c = (*clean)[i];
    std::size_t next = 0;
    for (std::size_t k = 0; k < t.time_s.size(); ++k, ++n) {
      // The noise stream is the same: the measurements do not change.
      EXPECT_EQ(t.measured[k].range_m, c.measured[k].range_m);
      EXPECT_EQ(t.measured[k].sin_phi_h, c.measured[k].sin_phi_h);
      const Vec3 offset = t.reference_m[k] - c.reference_m[k];
      const bool listed =
          next < t.outlier_samples.size() && t.outlier_samples[next] == static_cast<int>(k);
      if (listed) {
        ++next;
        ++outliers;
        EXPECT_NEAR(offset.norm(), 3000.0, 1e-6) << "sample " << k;
        direction_sum += offset / offset.norm();
      } else {
        EXPECT_EQ(offset.norm(), 0.0) << "sample " << k;
      }
    }
    EXPECT_EQ(next, t.outlier_samples.size()) << "indices increase and are in range";
  }
  ASSERT_EQ(n, 4000);
  // Binomial(4000, 0.05): mean 200, standard deviation 13.8; within 4 of them.
  EXPECT_NEAR(outliers, 200.0, 4.0 * std::sqrt(4000 * 0.05 * 0.95));
  // Uniform directions: each component of the mean unit vector has variance 1 / (3 n).
  for (int c = 0; c < 3; ++c) {
    EXPECT_LT(std::abs(direction_sum[c] / outliers), 4.0 / std::sqrt(3.0 * outliers))
        << "component " << c;
  }

  // Deterministic from the outlier stream's seed; another seed gives other samples.
  Rng noise2(21), same(22), other(23);
  const auto again = SimulateMeasurements(s, &noise2, &same);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ((*again)[2].outlier_samples, (*dirty)[2].outlier_samples);
  EXPECT_EQ((*again)[2].reference_m, (*dirty)[2].reference_m);
  Rng noise3(21);
  const auto moved = SimulateMeasurements(s, &noise3, &other);
  ASSERT_TRUE(moved.ok());
  EXPECT_NE((*moved)[2].outlier_samples, (*dirty)[2].outlier_samples);
}

TEST(Scenario, BadExtendedTruthIsRefused) {
  const std::pair<std::function<void(Scenario&)>, std::string> cases[] = {
      {[](Scenario& s) { s.sensor_bias.range_gain = -1.0; }, "range_gain: must be > -1"},
      {[](Scenario& s) { s.sensor_bias.range_bias_m = NAN; }, "range_bias_m: not finite"},
      {[](Scenario& s) { s.sensor_bias.time_bias_s = INFINITY; }, "time_bias_s: not finite"},
      {[](Scenario& s) { s.sensor_bias.site_offset_m[1] = NAN; }, "site_offset_m: not finite"},
      {[](Scenario& s) { s.sensor_bias.epsilon_a_rad = NAN; }, "true bias: non-finite angle"},
      {[](Scenario& s) { s.outliers.fraction = 1.0; }, "outliers.fraction: must lie in [0, 1)"},
      {[](Scenario& s) { s.outliers.fraction = -0.1; }, "outliers.fraction: must lie in [0, 1)"},
      {[](Scenario& s) { s.outliers.scale_m = -1.0; }, "outliers.scale_m: must be >= 0"},
      {[](Scenario& s) { s.outliers.fraction = 0.1; }, "outliers.fraction: > 0 needs an outlier"},
      // A range bias that makes a reading negative leaves the biconic domain.
      {[](Scenario& s) { s.sensor_bias.range_bias_m = -1e6; }, "targets[0]: sample at t = 0"},
  };
  for (const auto& [mutate, expected] : cases) {
    Scenario s = ExtendedScenario();
    mutate(s);
    const auto series = SimulateMeasurements(s, nullptr);
    ASSERT_FALSE(series.ok()) << expected;
    EXPECT_EQ(series.status().message().rfind(expected, 0), 0u)
        << "got \"" << series.status().message() << "\", expected \"" << expected << "\"";
  }
}

}  // namespace
}  // namespace radalign::core
