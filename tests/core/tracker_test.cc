// Tests of the biconic EKF and RTS smoother (ALIGNMENT.md "Smoothing filter").
//
// Independent facts: coordinate round trips and time derivatives along a straight line, the
// analytic prediction Jacobian against central finite differences, the semigroup property of the
// exact mean prediction, NEES against its chi-square band over Monte Carlo runs of the spec's
// default scenario (sigma_R = 50 m, sigma_u = sigma_v = 0.002, 10 Hz, 100 s, targets at 35-75 km,
// the paper's biases), and the smoother's accuracy against the raw measurements and the forward
// filter.
#include "radalign/core/tracker.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "radalign/core/frames.h"
#include "radalign/core/random.h"
#include "radalign/core/scenario.h"

namespace radalign::core {
namespace {

// A handful of states inside the default field of view: range, speed and direction vary.
std::vector<TrackState> SampleStates() {
  const std::array<std::array<double, 6>, 5> raw = {{
      {50e3, -120.0, 0.10, 2.0e-3, -0.05, -1.5e-3},
      {35e3, 180.0, -0.60, -3.0e-3, 0.30, 4.0e-3},
      {75e3, 5.0, 0.0, 0.0, 0.0, 0.0},
      {42e3, -240.0, 0.45, 5.0e-4, 0.55, -2.5e-3},
      {60e3, 90.0, -0.20, 4.0e-3, -0.70, 1.0e-3},
  }};
  std::vector<TrackState> out;
  for (const auto& r : raw) out.push_back(Eigen::Map<const TrackState>(r.data()));
  return out;
}

// Natural size of each state component at x, so that errors in different units compare.
TrackState StateScale(const TrackState& x) {
  const double speed = 250.0;  // the fastest default target, m/s
  TrackState s;
  s << x[0], speed, 1.0, speed / x[0], 1.0, speed / x[0];
  return s;
}

TrackState TruthState(const TargetSeries& series, std::size_t k) {
  const Biconic& b = series.truth[k];
  const BiconicRates& r = series.truth_rates[k];
  TrackState x;
  x << b.range_m, r.range_rate_mps, b.sin_phi_b, r.sin_phi_b_rate_per_s, b.sin_phi_h,
      r.sin_phi_h_rate_per_s;
  return x;
}

Biconic BiconicOf(const Vec3& r_a) {
  const double range = r_a.norm();
  return {range, r_a[1] / range, r_a[2] / range};
}

// --- Coordinate maps ---

TEST(TrackerFramesTest, StateAntennaRoundTrip) {
  constexpr double kRelTol = 1e-12;  // relative to each component's natural scale
  for (const TrackState& x : SampleStates()) {
    Vec3 r_a, v_a;
    StateToAntenna(x, &r_a, &v_a);
    const TrackState back = StateFromAntenna(r_a, v_a);
    const TrackState scale = StateScale(x);
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR(back[i], x[i], kRelTol * scale[i])
          << "component " << i << " of " << x.transpose();
    }
    Vec3 r_again, v_again;
    StateToAntenna(back, &r_again, &v_again);
    EXPECT_LE((r_again - r_a).norm(), kRelTol * r_a.norm());
    EXPECT_LE((v_again - v_a).norm(), kRelTol * std::max(v_a.norm(), 1.0));
  }
}

// The rates of StateFromAntenna are the time derivatives of (R, u, v) along r_a + v_a t.
TEST(TrackerFramesTest, RatesAreTimeDerivativesAlongTheLine) {
  constexpr double kStep_s = 1e-3;
  constexpr double kRelTol = 1e-7;  // central-difference truncation and rounding, relative to scale
  for (const TrackState& x : SampleStates()) {
    Vec3 r_a, v_a;
    StateToAntenna(x, &r_a, &v_a);
    const Biconic ahead = BiconicOf(r_a + v_a * kStep_s);
    const Biconic behind = BiconicOf(r_a - v_a * kStep_s);
    const TrackState scale = StateScale(x);
    EXPECT_NEAR(x[1], (ahead.range_m - behind.range_m) / (2 * kStep_s), kRelTol * scale[1]);
    EXPECT_NEAR(x[3], (ahead.sin_phi_b - behind.sin_phi_b) / (2 * kStep_s), kRelTol * scale[3]);
    EXPECT_NEAR(x[5], (ahead.sin_phi_h - behind.sin_phi_h) / (2 * kStep_s), kRelTol * scale[5]);
  }
}

// --- Prediction ---

TEST(TrackerPredictTest, JacobianMatchesCentralDifferences) {
  // Steps of 1e-5 of each component's scale: truncation ~1e-10 and rounding ~1e-11, relative.
  constexpr double kRelStep = 1e-5;
  constexpr double kRelTol = 1e-6;
  for (const double dt : {0.1, 1.0, 10.0}) {
    for (const TrackState& x : SampleStates()) {
      const TrackState scale = StateScale(x);
      const Eigen::Matrix<double, 6, 6> analytic = PredictJacobian(x, dt);
      for (int j = 0; j < 6; ++j) {
        const double h = kRelStep * scale[j];
        TrackState plus = x, minus = x;
        plus[j] += h;
        minus[j] -= h;
        const TrackState column = (PredictState(plus, dt) - PredictState(minus, dt)) / (2 * h);
        for (int i = 0; i < 6; ++i) {
          // Compare dx'_i/dx_j in scaled units: (scale_j / scale_i) * derivative.
          const double ratio = scale[j] / scale[i];
          const double fd = column[i] * ratio, an = analytic(i, j) * ratio;
          EXPECT_NEAR(an, fd, kRelTol * std::max(1.0, std::abs(fd)))
              << "dx'[" << i << "]/dx[" << j << "] at dt " << dt << ", x " << x.transpose();
        }
      }
    }
  }
}

TEST(TrackerPredictTest, ZeroStepIsIdentity) {
  constexpr double kTol = 1e-12;
  for (const TrackState& x : SampleStates()) {
    const Eigen::Matrix<double, 6, 6> f = PredictJacobian(x, 0.0);
    EXPECT_LE((f - Eigen::Matrix<double, 6, 6>::Identity()).cwiseAbs().maxCoeff(), kTol)
        << f;  // J2(x) J1(x) = I: the two coordinate Jacobians are inverse to each other
  }
}

TEST(TrackerPredictTest, ComposesAndFollowsTheStraightLine) {
  constexpr double kRelTol = 1e-10;  // relative to each component's scale
  const std::array<std::array<double, 2>, 3> steps = {{{0.1, 0.3}, {1.0, 2.5}, {20.0, 7.0}}};
  for (const TrackState& x : SampleStates()) {
    Vec3 r_a, v_a;
    StateToAntenna(x, &r_a, &v_a);
    for (const auto& [dt1, dt2] : steps) {
      const TrackState two_steps = PredictState(PredictState(x, dt1), dt2);
      const TrackState one_step = PredictState(x, dt1 + dt2);
      // Truth straight from the line, with the rates from the quotient rule in Cartesian terms.
      const double t = dt1 + dt2;
      const Vec3 r = r_a + v_a * t;
      const double range = r.norm();
      const double range_rate = r.dot(v_a) / range;
      TrackState truth;
      truth << range, range_rate, r[1] / range,
          (v_a[1] * range - r[1] * range_rate) / (range * range), r[2] / range,
          (v_a[2] * range - r[2] * range_rate) / (range * range);
      const TrackState scale = StateScale(truth);
      for (int i = 0; i < 6; ++i) {
        EXPECT_NEAR(two_steps[i], one_step[i], kRelTol * scale[i])
            << "component " << i << ", dt " << dt1 << " + " << dt2;
        EXPECT_NEAR(one_step[i], truth[i], kRelTol * scale[i]) << "component " << i << ", dt " << t;
      }
    }
  }
}

// --- Monte Carlo on the spec's default scenario ---

constexpr std::uint64_t kTargetSeed = 20240611;
constexpr std::uint64_t kNoiseSeed = 7771;

Orientation DefaultNominal() {
  Orientation o;
  o.beta_a_rad = 30.0 * kRadPerDeg;
  o.epsilon_a_rad = 15.0 * kRadPerDeg;
  return o;
}

// Run i: one target drawn from stream i of the target seed, noise from stream i of the noise seed,
// sampled from the true orientation (nominal + the paper's biases).
TargetSeries SimulateRun(std::uint64_t run) {
  Scenario scenario;
  scenario.nominal = DefaultNominal();
  scenario.true_bias = AngleBias(100.152, -50.565, -415.685) / kArcsecPerRad;
  scenario.targets =
      DrawTargets(1, scenario.nominal, scenario.duration_s, StreamSeed(kTargetSeed, run));
  Rng rng(StreamSeed(kNoiseSeed, run));
  StatusOr<std::vector<TargetSeries>> series = SimulateMeasurements(scenario, &rng);
  // Helpers throw so that a failure ends the test with the reason (GoogleTest reports it).
  if (!series.ok()) throw std::runtime_error("simulation: " + series.status().message());
  if (series->size() != 1) throw std::runtime_error("simulation: expected one series");
  return series->front();
}

FilterPass FilterRun(const TargetSeries& series, const TrackerOptions& options) {
  StatusOr<FilterPass> pass = RunFilter(series.time_s, series.measured, options);
  if (!pass.ok()) throw std::runtime_error("filter: " + pass.status().message());
  return std::move(pass).value();
}

double Nees(const TrackState& truth, const TrackState& estimate, const TrackCovariance& p) {
  const TrackState e = truth - estimate;
  return e.dot(p.ldlt().solve(e));
}

// Chi-square quantile by Wilson-Hilferty: (X/k)^(1/3) is close to N(1 - 2/(9k), 2/(9k)).
double ChiSquareQuantile(double dof, double standard_normal_quantile) {
  const double a = 2.0 / (9.0 * dof);
  const double c = 1.0 - a + standard_normal_quantile * std::sqrt(a);
  return dof * c * c * c;
}

struct NeesSummary {
  double mean = 0.0;           // over steps of the run-averaged NEES
  double band_fraction = 0.0;  // steps whose run-averaged NEES lies in the 95% band
  double band_lo = 0.0, band_hi = 0.0;
  double min = 0.0, max = 0.0;  // of the run-averaged NEES over steps
};

// Run-averaged NEES per step of the filtered (or smoothed) track, past the first `skip` steps.
NeesSummary MonteCarloNees(int runs, std::size_t skip, const TrackerOptions& options,
                           bool smoothed) {
  std::vector<double> sum;
  for (int run = 0; run < runs; ++run) {
    const TargetSeries series = SimulateRun(run);
    const FilterPass pass = FilterRun(series, options);
    const SmoothedTrack track = smoothed ? Smooth(pass) : SmoothedTrack{};
    const std::size_t steps = pass.filtered.size();
    sum.resize(steps, 0.0);
    for (std::size_t k = skip; k < steps; ++k) {
      const TrackState truth = TruthState(series, k + 1);  // pass step k is measurement k + 1
      sum[k] += smoothed ? Nees(truth, track.state[k], track.covariance[k])
                         : Nees(truth, pass.filtered[k], pass.filtered_cov[k]);
    }
  }
  constexpr double kZ975 = 1.959963984540054;
  NeesSummary out;
  out.band_lo = ChiSquareQuantile(6.0 * runs, -kZ975) / runs;
  out.band_hi = ChiSquareQuantile(6.0 * runs, kZ975) / runs;
  int inside = 0;
  out.min = sum[skip] / runs;
  out.max = out.min;
  for (std::size_t k = skip; k < sum.size(); ++k) {
    const double average = sum[k] / runs;
    out.mean += average;
    out.min = std::min(out.min, average);
    out.max = std::max(out.max, average);
    inside += average >= out.band_lo && average <= out.band_hi;
  }
  const double counted = static_cast<double>(sum.size() - skip);
  out.mean /= counted;
  out.band_fraction = inside / counted;
  return out;
}

TEST(TrackerMonteCarloTest, WilsonHilfertyMatchesExactQuantiles) {
  // Exact 2.5% and 97.5% quantiles (regularised incomplete gamma, solved by bisection).
  constexpr double kZ975 = 1.959963984540054;
  constexpr double kTol = 0.05;
  EXPECT_NEAR(ChiSquareQuantile(600.0, -kZ975), 534.019, kTol);
  EXPECT_NEAR(ChiSquareQuantile(600.0, kZ975), 669.769, kTol);
  EXPECT_NEAR(ChiSquareQuantile(60.0, -kZ975), 40.482, kTol);
  EXPECT_NEAR(ChiSquareQuantile(60.0, kZ975), 83.298, kTol);
}

constexpr int kNeesRuns = 200;
constexpr std::size_t kNeesSkip = 20;  // past the two-point start-up
constexpr double kMinBandFraction = 0.9;
constexpr double kMinMeanNees = 5.0, kMaxMeanNees = 7.0;  // 6 dof

// The scenario's targets fly exact straight lines and the mean prediction is exact for them, so the
// matched process noise is zero. (q = 1e-6 m^2/s^3 is indistinguishable from it over 100 s.)
constexpr double kMatchedProcessNoise = 0.0;

TEST(TrackerMonteCarloTest, FilterNeesIsConsistent) {
  TrackerOptions options;  // spec noise
  options.process_noise_m2_per_s3 = kMatchedProcessNoise;
  const NeesSummary nees = MonteCarloNees(kNeesRuns, kNeesSkip, options, /*smoothed=*/false);
  RecordProperty("mean_nees", std::to_string(nees.mean));
  RecordProperty("band_fraction", std::to_string(nees.band_fraction));
  EXPECT_GE(nees.band_fraction, kMinBandFraction)
      << "band [" << nees.band_lo << ", " << nees.band_hi << "], mean " << nees.mean;
  EXPECT_GE(nees.mean, kMinMeanNees);
  EXPECT_LE(nees.mean, kMaxMeanNees);
}

// With no process noise the smoothed errors at all steps are nearly one draw per run, so the band
// fraction is all or nothing; instead every step, from the very first, must have a run-averaged
// NEES within [5, 7] (about 4 standard deviations of a 200-run mean of chi2(6)).
TEST(TrackerMonteCarloTest, SmootherNeesIsConsistentFromTheFirstStep) {
  TrackerOptions options;
  options.process_noise_m2_per_s3 = kMatchedProcessNoise;
  const NeesSummary nees = MonteCarloNees(kNeesRuns, /*skip=*/0, options, /*smoothed=*/true);
  RecordProperty("mean_nees", std::to_string(nees.mean));
  RecordProperty("min_nees", std::to_string(nees.min));
  RecordProperty("max_nees", std::to_string(nees.max));
  EXPECT_GE(nees.min, kMinMeanNees) << "mean " << nees.mean;
  EXPECT_LE(nees.max, kMaxMeanNees) << "mean " << nees.mean;
}

// A q of 1e-2 m^2/s^3 (a value for manoeuvring aircraft) is far above the scenario's true (zero)
// acceleration: after the filter's memory (about (12 sigma^2 / (q dt^3))^(1/4) = 230-330 samples)
// the covariance is dominated by process noise the errors do not have, and the filter is
// pessimistic.
TEST(TrackerMonteCarloTest, LargeProcessNoiseIsPessimisticOnStraightLines) {
  TrackerOptions options;
  options.process_noise_m2_per_s3 = 1e-2;
  const NeesSummary nees = MonteCarloNees(kNeesRuns, kNeesSkip, options, /*smoothed=*/false);
  RecordProperty("mean_nees", std::to_string(nees.mean));
  EXPECT_LT(nees.mean, kMinMeanNees);
}

// Smoothed position error (R, u, v) against truth, averaged over the track and over runs.
TEST(TrackerMonteCarloTest, SmootherBeatsMeasurementsAndFilter) {
  constexpr int kRuns = 8;
  TrackerOptions options;
  Eigen::Array3d raw = Eigen::Array3d::Zero(), filtered = raw, smoothed = raw;
  std::size_t samples = 0;
  for (int run = 0; run < kRuns; ++run) {
    const TargetSeries series = SimulateRun(1000 + run);
    const FilterPass pass = FilterRun(series, options);
    const SmoothedTrack track = Smooth(pass);
    ASSERT_EQ(track.state.size(), pass.filtered.size());
    for (std::size_t k = 0; k < track.state.size(); ++k) {
      const TrackState truth = TruthState(series, k + 1);
      const Biconic& z = series.measured[k + 1];
      const Eigen::Array3d t(truth[0], truth[2], truth[4]);
      raw += (Eigen::Array3d(z.range_m, z.sin_phi_b, z.sin_phi_h) - t).square();
      filtered +=
          (Eigen::Array3d(pass.filtered[k][0], pass.filtered[k][2], pass.filtered[k][4]) - t)
              .square();
      smoothed +=
          (Eigen::Array3d(track.state[k][0], track.state[k][2], track.state[k][4]) - t).square();
    }
    samples += track.state.size();
  }
  raw = (raw / samples).sqrt();
  filtered = (filtered / samples).sqrt();
  smoothed = (smoothed / samples).sqrt();
  const std::array<const char*, 3> names = {"R", "u", "v"};
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(smoothed[i], raw[i]) << names[i] << ": smoothed RMS vs raw RMS";
    EXPECT_LT(smoothed[i], filtered[i]) << names[i] << ": smoothed RMS vs filtered RMS";
    EXPECT_LT(filtered[i], raw[i]) << names[i] << ": filtered RMS vs raw RMS";
    RecordProperty(std::string("rms_ratio_smoothed_raw_") + names[i],
                   std::to_string(smoothed[i] / raw[i]));
    RecordProperty(std::string("rms_ratio_smoothed_filtered_") + names[i],
                   std::to_string(smoothed[i] / filtered[i]));
  }
}

// Smoothing the first n steps of a pass is smoothing the filter run on the first n + 1 samples.
TEST(TrackerSmootherTest, CountSmoothsAPrefix) {
  constexpr double kRelTol = 1e-12;
  const TargetSeries series = SimulateRun(2000);
  TrackerOptions options;
  const FilterPass pass = FilterRun(series, options);
  for (const std::size_t n : {std::size_t{1}, std::size_t{2}, std::size_t{300}}) {
    const std::vector<double> t(series.time_s.begin(), series.time_s.begin() + n + 1);
    const std::vector<Biconic> z(series.measured.begin(), series.measured.begin() + n + 1);
    StatusOr<FilterPass> prefix = RunFilter(t, z, options);
    ASSERT_TRUE(prefix.ok()) << prefix.status().message();
    const SmoothedTrack expected = Smooth(*prefix);
    const SmoothedTrack actual = Smooth(pass, n);
    ASSERT_EQ(actual.state.size(), n);
    ASSERT_EQ(expected.state.size(), n);
    for (std::size_t k = 0; k < n; ++k) {
      EXPECT_EQ(actual.time_s[k], expected.time_s[k]);
      const TrackState scale = StateScale(expected.state[k]);
      for (int i = 0; i < 6; ++i) {
        EXPECT_NEAR(actual.state[k][i], expected.state[k][i], kRelTol * scale[i])
            << "n " << n << ", step " << k << ", component " << i;
      }
    }
  }
  EXPECT_EQ(Smooth(pass, 0).state.size(), pass.filtered.size());
  EXPECT_EQ(Smooth(pass, pass.filtered.size() + 5).state.size(), pass.filtered.size());
}

// --- One step of the filter, against the textbook forms ---

// The start: measurement 1 and the difference quotient, with the differencing covariance.
TEST(TrackerStepTest, TwoPointStart) {
  constexpr double kRelTol = 1e-14;
  const TargetSeries series = SimulateRun(3000);
  const TrackerOptions options;
  const FilterPass pass = FilterRun(series, options);
  const double dt = series.time_s[1] - series.time_s[0];
  const Biconic& z0 = series.measured[0];
  const Biconic& z1 = series.measured[1];
  TrackState expected;
  expected << z1.range_m, (z1.range_m - z0.range_m) / dt, z1.sin_phi_b,
      (z1.sin_phi_b - z0.sin_phi_b) / dt, z1.sin_phi_h, (z1.sin_phi_h - z0.sin_phi_h) / dt;
  EXPECT_EQ(pass.time_s.front(), series.time_s[1]);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(pass.filtered[0][i], expected[i], kRelTol * std::abs(expected[i])) << i;
  }
  const std::array<double, 3> sigma = {options.noise.sigma_range_m, options.noise.sigma_sin_phi_b,
                                       options.noise.sigma_sin_phi_h};
  TrackCovariance p = TrackCovariance::Zero();
  for (int i = 0; i < 3; ++i) {
    const double var = sigma[i] * sigma[i];
    p.block<2, 2>(2 * i, 2 * i) << var, var / dt, var / dt, 2.0 * var / (dt * dt);
  }
  EXPECT_LE((pass.filtered_cov[0] - p).cwiseAbs().maxCoeff(), kRelTol * p.cwiseAbs().maxCoeff());
}

// P_k|k-1 - F P_k-1|k-1 F^T is the white-noise-acceleration Q: q for range, q / R^2 for u and v.
TEST(TrackerStepTest, ProcessNoiseHasWhiteAccelerationForm) {
  constexpr double kRelTol = 1e-9;  // of each 2x2 block's largest entry
  const TargetSeries series = SimulateRun(3001);
  TrackerOptions options;
  options.process_noise_m2_per_s3 = 3.0;  // large enough to stand above the rounding of F P F^T
  const FilterPass pass = FilterRun(series, options);
  for (const std::size_t k : {std::size_t{1}, std::size_t{50}, std::size_t{900}}) {
    const double dt = pass.time_s[k] - pass.time_s[k - 1];
    const TrackCovariance q = pass.predicted_cov[k] - pass.transition[k] *
                                                          pass.filtered_cov[k - 1] *
                                                          pass.transition[k].transpose();
    const double range = pass.predicted[k][0];
    const double q_m = options.process_noise_m2_per_s3;
    const std::array<double, 3> intensity = {q_m, q_m / (range * range), q_m / (range * range)};
    for (int i = 0; i < 3; ++i) {
      Eigen::Matrix2d expected;
      expected << dt * dt * dt / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt;
      expected *= intensity[i];
      const Eigen::Matrix2d actual = q.block<2, 2>(2 * i, 2 * i);
      EXPECT_LE((actual - expected).cwiseAbs().maxCoeff(), kRelTol * expected.maxCoeff())
          << "step " << k << ", pair " << i << ":\n"
          << actual << "\nexpected\n"
          << expected;
      // No process noise couples the three pairs.
      for (int j = 0; j < 3; ++j) {
        if (j == i) continue;
        const double coupling = q.block<2, 2>(2 * i, 2 * j).cwiseAbs().maxCoeff();
        EXPECT_LE(coupling, kRelTol * std::sqrt(intensity[i] * intensity[j]) * dt)
            << "step " << k << ", pairs " << i << ", " << j;
      }
    }
  }
}

// The Joseph-form update agrees with the information form: P+^-1 = P-^-1 + H^T R^-1 H and
// x+ = x- + P+ H^T R^-1 (z - H x-).
TEST(TrackerStepTest, UpdateMatchesInformationForm) {
  constexpr double kRelTol = 1e-7;  // in units of each component's posterior sigma
  const TargetSeries series = SimulateRun(3002);
  const TrackerOptions options;
  const FilterPass pass = FilterRun(series, options);
  Eigen::Matrix<double, 3, 6> h = Eigen::Matrix<double, 3, 6>::Zero();
  h(0, 0) = h(1, 2) = h(2, 4) = 1.0;
  const Eigen::Vector3d r_inv(1.0 / std::pow(options.noise.sigma_range_m, 2),
                              1.0 / std::pow(options.noise.sigma_sin_phi_b, 2),
                              1.0 / std::pow(options.noise.sigma_sin_phi_h, 2));
  for (const std::size_t k : {std::size_t{1}, std::size_t{2}, std::size_t{30}, std::size_t{700}}) {
    const TrackCovariance& p_pred = pass.predicted_cov[k];
    const TrackCovariance info =
        p_pred.ldlt().solve(TrackCovariance::Identity()) + h.transpose() * r_inv.asDiagonal() * h;
    const TrackCovariance p = info.ldlt().solve(TrackCovariance::Identity());
    const Biconic& z = series.measured[k + 1];
    const Eigen::Vector3d innovation =
        Eigen::Vector3d(z.range_m, z.sin_phi_b, z.sin_phi_h) - h * pass.predicted[k];
    const TrackState x = pass.predicted[k] + p * h.transpose() * r_inv.asDiagonal() * innovation;
    // Compare in scaled coordinates where P is a correlation matrix: D^-1 P D^-1, D = sqrt(diag P).
    const TrackState d_inv = p.diagonal().cwiseSqrt().cwiseInverse();
    const TrackCovariance scaled_diff =
        d_inv.asDiagonal() * (pass.filtered_cov[k] - p) * d_inv.asDiagonal();
    EXPECT_LE(scaled_diff.cwiseAbs().maxCoeff(), kRelTol) << "step " << k;
    EXPECT_TRUE(pass.filtered_cov[k] == pass.filtered_cov[k].transpose())
        << "P not exactly symmetric at step " << k;
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR(pass.filtered[k][i], x[i], kRelTol / d_inv[i])
          << "step " << k << ", component " << i;
    }
  }
}

// --- Refusals ---

struct Track {
  std::vector<double> time_s;
  std::vector<Biconic> measured;
};

Track ValidTrack(int n) {
  Track track;
  for (int k = 0; k < n; ++k) {
    track.time_s.push_back(0.1 * k);
    track.measured.push_back({50e3 - 20.0 * k, 0.1, -0.05});
  }
  return track;
}

void ExpectInvalid(const Track& track, const std::string& fragment) {
  StatusOr<FilterPass> pass = RunFilter(track.time_s, track.measured, TrackerOptions{});
  ASSERT_FALSE(pass.ok()) << "expected a refusal naming '" << fragment << "'";
  EXPECT_EQ(pass.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(pass.status().message().find(fragment), std::string::npos)
      << "message: " << pass.status().message();
}

TEST(TrackerRefusalTest, AcceptsAValidTrack) {
  const Track track = ValidTrack(30);
  StatusOr<FilterPass> pass = RunFilter(track.time_s, track.measured, TrackerOptions{});
  ASSERT_TRUE(pass.ok()) << pass.status().message();
  EXPECT_EQ(pass->filtered.size(), 29u);
  EXPECT_EQ(pass->time_s.front(), track.time_s[1]);
}

TEST(TrackerRefusalTest, RefusesASingleSample) { ExpectInvalid(ValidTrack(1), "samples"); }

TEST(TrackerRefusalTest, RefusesNonIncreasingTime) {
  Track track = ValidTrack(30);
  track.time_s[12] = track.time_s[11];
  ExpectInvalid(track, "samples[12]");
  track = ValidTrack(30);
  track.time_s[5] = track.time_s[4] - 0.05;
  ExpectInvalid(track, "samples[5]");
}

TEST(TrackerRefusalTest, RefusesSinesOutsideTheDomain) {
  Track track = ValidTrack(30);
  track.measured[17].sin_phi_b = 1.2;
  ExpectInvalid(track, "samples[17]");
  track = ValidTrack(30);
  track.measured[3].sin_phi_b = 0.8;
  track.measured[3].sin_phi_h = 0.7;  // each below 1, their squares summing above
  ExpectInvalid(track, "samples[3]");
}

TEST(TrackerRefusalTest, RefusesOtherBadInput) {
  Track track = ValidTrack(30);
  track.measured[9].range_m = 0.0;
  ExpectInvalid(track, "samples[9]");
  track = ValidTrack(30);
  track.measured[4].sin_phi_h = std::nan("");
  ExpectInvalid(track, "samples[4]");
  track = ValidTrack(30);
  track.time_s.pop_back();
  ExpectInvalid(track, "samples");

  TrackerOptions options;
  options.noise.sigma_sin_phi_b = 0.0;
  track = ValidTrack(30);
  StatusOr<FilterPass> pass = RunFilter(track.time_s, track.measured, options);
  ASSERT_FALSE(pass.ok());
  EXPECT_EQ(pass.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(pass.status().message().find("sigma_sin_phi_b"), std::string::npos);
}

}  // namespace
}  // namespace radalign::core
