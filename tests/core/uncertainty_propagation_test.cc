// The smoother propagation (fit.h "Uncertainty", core/src/uncertainty.cc) against finite
// differences of the whole chain: raw plots -> the tracker's filter (and RTS smoother) -> the
// closed-form fit. The covariance that Fit reports must equal D Sigma D^T, D = d(estimate) /
// d(raw plots) by central differences and Sigma the plots' noise: an independent check of the
// adjoint sweeps, the rebuilt gains and the virtual first plot, which the Monte Carlo acceptance
// test (uncertainty_test.cc) checks only statistically.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "radalign/core/fit.h"
#include "radalign/core/random.h"
#include "radalign/core/scenario.h"
#include "radalign/core/tracker.h"

namespace radalign::core {
namespace {

struct Plots {
  std::vector<TargetSeries> series;
  MeasurementNoise noise;
};

Scenario ShortScenario(const MeasurementNoise& noise) {
  Scenario s;
  s.nominal = {0.0, 0.0, 30 * kRadPerDeg, 15 * kRadPerDeg};
  s.true_bias = AngleBias(100.152, -50.565, -415.685) / kArcsecPerRad;
  s.duration_s = 4.0;
  s.rate_hz = 10.0;
  s.noise = noise;
  s.targets = DrawTargets(3, s.nominal, s.duration_s, 1);
  return s;
}

// The fit's tracks from the plots: filtered, or RTS-smoothed over each whole track.
std::vector<FitTrack> Tracks(const std::vector<TargetSeries>& series, const TrackerOptions& tracker,
                             bool rts) {
  std::vector<FitTrack> out;
  for (const TargetSeries& s : series) {
    const StatusOr<FilterPass> pass = RunFilter(s.time_s, s.measured, tracker);
    EXPECT_TRUE(pass.ok()) << pass.status().message();
    const SmoothedTrack track =
        rts ? Smooth(*pass)
            : SmoothedTrack{.time_s = pass->time_s, .state = pass->filtered, .covariance = {}};
    FitTrack t;
    t.target_id = "T";
    t.time_s = track.time_s;
    for (std::size_t j = 0; j < track.state.size(); ++j) {
      t.radar.push_back({track.state[j][0], track.state[j][2], track.state[j][4]});
      t.reference_m.push_back(s.reference_m[j + 1]);  // the filter's track starts at plot 1
    }
    out.push_back(std::move(t));
  }
  return out;
}

FitOptions Declared(bool rts, const MeasurementNoise& noise, double q) {
  FitOptions o;
  o.solver = Solver::kClosedForm;  // the exact optimum: a smooth function of the data
  o.samples = rts ? SampleOrigin::kRtsSmoother : SampleOrigin::kForwardFilter;
  o.smoother_noise = noise;
  o.smoother_process_noise_m2_per_s3 = q;
  return o;
}

AngleBias Estimate(const Orientation& nominal, const std::vector<TargetSeries>& series,
                   const TrackerOptions& tracker, bool rts) {
  const std::vector<FitTrack> tracks = Tracks(series, tracker, rts);
  FitOptions o;
  o.solver = Solver::kClosedForm;
  const StatusOr<FitSummary> fit = Fit(nominal, tracks, o);
  EXPECT_TRUE(fit.ok()) << fit.status().message();
  return fit->bias();
}

// D Sigma D^T by central differences over every coordinate of every plot.
Mat3 FiniteDifferenceCovariance(const Scenario& scenario, std::vector<TargetSeries> series,
                                const TrackerOptions& tracker, bool rts) {
  const double sigma[3] = {scenario.noise.sigma_range_m, scenario.noise.sigma_sin_phi_b,
                           scenario.noise.sigma_sin_phi_h};
  Mat3 cov = Mat3::Zero();
  for (TargetSeries& s : series) {
    for (Biconic& z : s.measured) {
      double* coordinate[3] = {&z.range_m, &z.sin_phi_b, &z.sin_phi_h};
      for (int c = 0; c < 3; ++c) {
        const double saved = *coordinate[c];
        const double step = 1e-3 * sigma[c];
        *coordinate[c] = saved + step;
        const AngleBias plus = Estimate(scenario.nominal, series, tracker, rts);
        *coordinate[c] = saved - step;
        const AngleBias minus = Estimate(scenario.nominal, series, tracker, rts);
        *coordinate[c] = saved;
        const Vec3 column = (plus - minus) / (2.0 * step) * sigma[c];
        cov += column * column.transpose();
      }
    }
  }
  return cov;
}

// Checks Fit's covariance against finite differences, entry by entry relative to the diagonal.
void ExpectPropagationMatches(const MeasurementNoise& noise, double q, bool rts, double tolerance) {
  const Scenario scenario = ShortScenario(noise);
  Rng rng(20261217);
  const StatusOr<std::vector<TargetSeries>> series = SimulateMeasurements(scenario, &rng);
  ASSERT_TRUE(series.ok()) << series.status().message();
  const TrackerOptions tracker{.noise = noise, .process_noise_m2_per_s3 = q};

  const std::vector<FitTrack> tracks = Tracks(*series, tracker, rts);
  const StatusOr<FitSummary> fit = Fit(scenario.nominal, tracks, Declared(rts, noise, q));
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  ASSERT_EQ(fit->uncertainty, UncertaintyMethod::kSmootherPropagation);
  const Mat3 want = FiniteDifferenceCovariance(scenario, *series, tracker, rts);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const double scale = std::sqrt(want(i, i) * want(j, j));
      EXPECT_NEAR(fit->covariance(i, j), want(i, j), tolerance * scale)
          << (rts ? "RTS" : "forward") << " (" << i << ", " << j << ")";
    }
  }
}

// With the noise 100 times smaller the filter is linear over its errors, and the gains rebuilt
// along the smoothed track are the filter's own: the sweeps' algebra is checked to 1e-4 (measured
// 3e-5).
constexpr MeasurementNoise kSmallNoise{
    .sigma_range_m = 0.5, .sigma_sin_phi_b = 2e-5, .sigma_sin_phi_h = 2e-5};

TEST(UncertaintyPropagation, ForwardFilterMatchesFiniteDifferences) {
  ExpectPropagationMatches(kSmallNoise, 0.0, false, 1e-4);
}

TEST(UncertaintyPropagation, RtsSmootherMatchesFiniteDifferences) {
  ExpectPropagationMatches(kSmallNoise, 0.0, true, 1e-4);
}

// At the spec's noise the first seconds of an EKF track are nonlinear (two-point rates off by
// hundreds of m/s), and the gains are rebuilt along the smoothed track rather than the filter's
// own estimates: the linearisation still holds to 1% (measured 0.3%).
TEST(UncertaintyPropagation, AtTheSpecNoiseTheLinearisationHolds) {
  ExpectPropagationMatches(MeasurementNoise{}, 1e-6, false, 0.01);
  ExpectPropagationMatches(MeasurementNoise{}, 1e-6, true, 0.01);
}

// Which method each origin gets; the estimate does not depend on it.
TEST(UncertaintyMethod, EachOriginGetsItsMethodAndTheSameEstimate) {
  const Scenario scenario = ShortScenario(MeasurementNoise{});
  Rng rng(7);
  const StatusOr<std::vector<TargetSeries>> series = SimulateMeasurements(scenario, &rng);
  ASSERT_TRUE(series.ok());
  const std::vector<FitTrack> tracks = Tracks(*series, {.noise = scenario.noise}, false);
  struct Case {
    SampleOrigin origin;
    bool smoother_noise;
    UncertaintyMethod want;
  };
  const Case cases[] = {
      {SampleOrigin::kRaw, false, UncertaintyMethod::kSandwich},
      {SampleOrigin::kUnknownSmoother, false, UncertaintyMethod::kNone},
      {SampleOrigin::kForwardFilter, false, UncertaintyMethod::kNone},
      {SampleOrigin::kForwardFilter, true, UncertaintyMethod::kSmootherPropagation},
      {SampleOrigin::kRtsSmoother, true, UncertaintyMethod::kSmootherPropagation},
  };
  FitOptions base;
  const StatusOr<FitSummary> raw = Fit(scenario.nominal, tracks, base);
  ASSERT_TRUE(raw.ok());
  for (const std::vector<Parameter>& parameters :
       {std::vector<Parameter>{},
        {Parameter::kEpsilon, Parameter::kTau, Parameter::kBetaA, Parameter::kRangeBias}}) {
    for (const Case& c : cases) {
      FitOptions o;
      o.parameters = parameters;
      o.samples = c.origin;
      if (c.smoother_noise) o.smoother_noise = scenario.noise;
      const StatusOr<FitSummary> fit = Fit(scenario.nominal, tracks, o);
      ASSERT_TRUE(fit.ok()) << fit.status().message();
      EXPECT_EQ(fit->uncertainty, c.want) << static_cast<int>(c.origin);
      if (parameters.empty()) {
        EXPECT_EQ(fit->bias(), raw->bias());  // bit for bit
      }
      for (const Parameter p : fit->parameters) {
        if (c.want == UncertaintyMethod::kNone) {
          EXPECT_EQ(fit->stddev[Index(p)], 0.0);
        } else {
          EXPECT_GT(fit->stddev[Index(p)], 0.0);
        }
      }
    }
  }
  // Maximum likelihood is the Fisher information for raw plots, and nothing for smoothed ones.
  FitOptions ml;
  ml.noise = scenario.noise;
  ml.solver = Solver::kLevenbergMarquardt;
  EXPECT_EQ(Fit(scenario.nominal, tracks, ml)->uncertainty, UncertaintyMethod::kFisherInformation);
  ml.samples = SampleOrigin::kUnknownSmoother;
  const StatusOr<FitSummary> smoothed_ml = Fit(scenario.nominal, tracks, ml);
  EXPECT_EQ(smoothed_ml->uncertainty, UncertaintyMethod::kNone);
  EXPECT_EQ(smoothed_ml->stddev, FullBias::Zero());
}

TEST(UncertaintyMethod, ContradictoryDeclarationsAreRefusedByName) {
  FitOptions o;
  o.samples = SampleOrigin::kForwardFilter;
  o.noise = MeasurementNoise{};
  EXPECT_EQ(o.Validate().message().rfind("noise: ", 0), 0u) << o.Validate().message();
  o.noise.reset();
  o.smoother_process_noise_m2_per_s3 = -1.0;
  EXPECT_EQ(o.Validate().message(), "smoother_process_noise_m2_per_s3: must be >= 0 and finite");
  o.smoother_process_noise_m2_per_s3 = 1e-6;
  o.smoother_noise = MeasurementNoise{.sigma_range_m = 0.0};
  EXPECT_EQ(o.Validate().message(), "smoother_noise.sigma_range_m: must be > 0 and finite");
  o.samples = SampleOrigin::kRaw;
  o.smoother_noise = MeasurementNoise{};
  EXPECT_EQ(o.Validate().message(), "smoother_noise: only with a declared smoother");
}

TEST(UncertaintyMethod, ADeclaredSmootherNeedsEverySampleStamped) {
  const Scenario scenario = ShortScenario(MeasurementNoise{});
  Rng rng(7);
  const StatusOr<std::vector<TargetSeries>> series = SimulateMeasurements(scenario, &rng);
  ASSERT_TRUE(series.ok());
  std::vector<FitTrack> tracks = Tracks(*series, {.noise = scenario.noise}, false);
  const FitOptions o = Declared(false, scenario.noise, 1e-6);
  tracks[1].time_s.clear();
  StatusOr<FitSummary> fit = Fit(scenario.nominal, tracks, o);
  ASSERT_FALSE(fit.ok());
  ASSERT_TRUE(fit.status().location().has_value());
  EXPECT_EQ(*fit.status().location(), (SampleLocation{.track = 1,
                                                      .sample = std::nullopt,
                                                      .field = SampleField::kTime,
                                                      .fault = SampleFault::kTooFewStamps}));
  tracks[1].time_s = tracks[0].time_s;
  tracks[1].time_s[5] = tracks[1].time_s[4];
  fit = Fit(scenario.nominal, tracks, o);
  ASSERT_FALSE(fit.ok());
  EXPECT_EQ(*fit.status().location(), (SampleLocation{.track = 1,
                                                      .sample = 5,
                                                      .field = SampleField::kTime,
                                                      .fault = SampleFault::kNotIncreasing}));
}

}  // namespace
}  // namespace radalign::core
