#include "radalign/core/fit.h"

#include <gtest/gtest.h>

#include "common/tolerances.h"
#include "common/vectors.h"
#include "radalign/core/random.h"
#include "radalign/core/scenario.h"

namespace radalign::core {
namespace {

using testing::kNoiselessTol_arcsec;
using testing::kNoisyTol_arcsec;
constexpr double kReducedRelTol = 1e-12;  // the bound for the one-pass objective
constexpr double kResidualRelTol = 1e-9;

double MaxArcsec(const AngleBias& a, const AngleBias& b) {
  return (a - b).cwiseAbs().maxCoeff() * kArcsecPerRad;
}

AngleBias ArcsecVector(const google::protobuf::Value& v, const std::string& key) {
  return AngleBias(testing::Vec3Of(v, key)) / kArcsecPerRad;
}

double DirectObjective(const Orientation& nominal, const std::vector<FitTrack>& tracks,
                       const AngleBias& theta) {
  const Mat3 w = SiteToAntenna(WithBias(nominal, theta)).transpose();
  double sum = 0.0;
  for (const FitTrack& t : tracks) {
    for (std::size_t k = 0; k < t.radar.size(); ++k) {
      sum += (w * BiconicToAntenna(t.radar[k]) - t.reference_m[k]).squaredNorm();
    }
  }
  return sum;
}

AlignmentReduction Reduce(const Orientation& nominal, const std::vector<FitTrack>& tracks) {
  const Mat3 w = SiteToAntenna(nominal).transpose();
  AlignmentReduction r;
  for (const FitTrack& t : tracks) {
    for (std::size_t k = 0; k < t.radar.size(); ++k) {
      r.Add(BiconicToAntenna(t.radar[k]), t.reference_m[k], w);
    }
  }
  return r;
}

FitOptions WithSolver(Solver s) {
  FitOptions o;
  o.solver = s;
  return o;
}

// A track's samples as owned columns, and the view of them that core::Fit reads in place.
struct OwnedColumns {
  std::string target_id;
  std::vector<double> time_s, range_m, sin_phi_b, sin_phi_h, ref_north_m, ref_up_m, ref_east_m;

  explicit OwnedColumns(const FitTrack& t) : target_id(t.target_id), time_s(t.time_s) {
    for (const Biconic& b : t.radar) {
      range_m.push_back(b.range_m);
      sin_phi_b.push_back(b.sin_phi_b);
      sin_phi_h.push_back(b.sin_phi_h);
    }
    for (const Vec3& r : t.reference_m) {
      ref_north_m.push_back(r[0]);
      ref_up_m.push_back(r[1]);
      ref_east_m.push_back(r[2]);
    }
  }
  FitTrackColumns View() const {
    return {target_id, time_s, range_m, sin_phi_b, sin_phi_h, ref_north_m, ref_up_m, ref_east_m};
  }
};

StatusOr<FitSummary> FitColumns(const Orientation& nominal, const std::vector<FitTrack>& tracks,
                                const FitOptions& options, bool include_residuals) {
  const std::vector<OwnedColumns> owned(tracks.begin(), tracks.end());
  std::vector<FitTrackColumns> views;
  for (const OwnedColumns& c : owned) views.push_back(c.View());
  return testing::FitWith(nominal, views, options, include_residuals);
}

TEST(Fit, ReducedObjectiveEqualsDirectSum) {
  for (const char* name : {"fit_noisy_raw.json", "fit_noiseless.json"}) {
    const testing::FitCase c = testing::LoadFitCase(name);
    const AlignmentReduction about_nominal = Reduce(c.nominal, c.tracks);
    const Mat3 w_nominal = SiteToAntenna(c.nominal).transpose();
    const AngleBias expected = testing::BiasOf(testing::Field(c.expected(), "biasRad"));
    Rng rng(5);
    std::vector<AngleBias> points = {AngleBias::Zero(), expected};
    for (int i = 0; i < 10; ++i) {
      points.push_back(expected + 1e-3 * AngleBias(rng.Normal(), rng.Normal(), rng.Normal()));
    }
    // Beyond the small-angle series (|theta| > 0.05 rad), and straddling it.
    points.push_back(AngleBias(0.1, -0.07, 0.2));
    points.push_back(AngleBias(0.0499, -0.0501, 3.0));
    // Expanded about the nominal rotation and about the closed-form optimum.
    const Mat3 w_opt = SiteToAntenna(WithBias(c.nominal, expected)).transpose();
    const ReducedObjective about_nom(c.nominal, about_nominal, w_nominal);
    const ReducedObjective about_opt(c.nominal, about_nominal.About(w_nominal, w_opt), w_opt);
    for (const AngleBias& theta : points) {
      const double direct = DirectObjective(c.nominal, c.tracks, theta);
      if (direct < 1e-6) {
        // Noiseless optimum: J is pure rounding there; check absolutely.
        EXPECT_LT(std::abs(about_opt(theta)), 1e-6) << name;
        continue;
      }
      EXPECT_NEAR(about_opt(theta), direct, kReducedRelTol * direct) << name;
      EXPECT_NEAR(about_nom(theta), direct, kReducedRelTol * direct) << name;
    }
  }
}

TEST(Fit, ArrayReductionEqualsSampleBySample) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  const Mat3 w = SiteToAntenna(c.nominal).transpose();
  AlignmentReduction one_by_one, arrays;
  for (const FitTrack& t : c.tracks) {
    std::vector<Vec3> antenna;
    for (const Biconic& b : t.radar) antenna.push_back(BiconicToAntenna(b));
    for (std::size_t k = 0; k < antenna.size(); ++k)
      one_by_one.Add(antenna[k], t.reference_m[k], w);
    arrays.Add(antenna, t.reference_m, w);
  }
  EXPECT_EQ(arrays.samples, one_by_one.samples);
  EXPECT_LT((arrays.scatter - one_by_one.scatter).norm(), 1e-13 * one_by_one.scatter.norm());
  EXPECT_LT((arrays.cross_error - one_by_one.cross_error).norm(),
            1e-12 * one_by_one.cross_error.norm());
  EXPECT_NEAR(arrays.objective_m2, one_by_one.objective_m2, 1e-12 * one_by_one.objective_m2);
}

TEST(Fit, NoiselessVectorRecoveredByBothSolvers) {
  const testing::FitCase c = testing::LoadFitCase("fit_noiseless.json");
  const AngleBias truth = ArcsecVector(c.expected(), "trueBiasArcsec");
  for (Solver s : {Solver::kNelderMead, Solver::kClosedForm}) {
    const StatusOr<FitSummary> fit = testing::FitWith(c.nominal, c.tracks, WithSolver(s), false);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    EXPECT_LT(MaxArcsec(fit->bias(), truth), kNoiselessTol_arcsec)
        << "solver " << static_cast<int>(s) << ": " << fit->message;
    EXPECT_LT(fit->rms_after_m, 1e-6);
    EXPECT_NEAR(fit->rms_before_m, testing::Number(c.expected(), "rmsBeforeM"),
                kResidualRelTol * fit->rms_before_m);
    EXPECT_EQ(fit->samples, static_cast<std::int64_t>(testing::Number(c.expected(), "samples")));
  }
}

TEST(Fit, NoisyVectorReachesTheGlobalOptimum) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  const AngleBias expected = testing::BiasOf(testing::Field(c.expected(), "biasRad"));
  for (Solver s : {Solver::kNelderMead, Solver::kClosedForm}) {
    const StatusOr<FitSummary> fit = testing::FitWith(c.nominal, c.tracks, WithSolver(s), true);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    EXPECT_LT(MaxArcsec(fit->bias(), expected), kNoisyTol_arcsec) << fit->message;
    EXPECT_NEAR(fit->rms_before_m, testing::Number(c.expected(), "rmsBeforeM"),
                kResidualRelTol * fit->rms_before_m);
    EXPECT_NEAR(fit->rms_after_m, testing::Number(c.expected(), "rmsAfterM"),
                kResidualRelTol * fit->rms_after_m);
    const double objective = testing::Number(c.expected(), "objectiveAtOptimumM2");
    EXPECT_NEAR(fit->cost_after, objective, 1e-9 * objective);
    ASSERT_EQ(fit->tracks.size(), 4u);
    EXPECT_EQ(fit->tracks[2].residual_m.size(), c.tracks[2].radar.size());
    if (s == Solver::kNelderMead) {
      EXPECT_GT(fit->evaluations, 50);
      EXPECT_LT(fit->evaluations, 2000);
    }
  }
}

TEST(Fit, ColumnsInPlaceGiveTheAnswerOfTracksBitForBit) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  for (Solver s : {Solver::kNelderMead, Solver::kClosedForm, Solver::kLevenbergMarquardt}) {
    const StatusOr<FitSummary> rows = testing::FitWith(c.nominal, c.tracks, WithSolver(s), true);
    const StatusOr<FitSummary> columns = FitColumns(c.nominal, c.tracks, WithSolver(s), true);
    ASSERT_TRUE(rows.ok() && columns.ok());
    EXPECT_EQ(columns->bias(), rows->bias());
    EXPECT_EQ(columns->covariance, rows->covariance);
    EXPECT_EQ(columns->cost_after, rows->cost_after);
    EXPECT_EQ(columns->rms_before_m, rows->rms_before_m);
    EXPECT_EQ(columns->message, rows->message);
    ASSERT_EQ(columns->tracks.size(), rows->tracks.size());
    for (std::size_t i = 0; i < rows->tracks.size(); ++i) {
      EXPECT_EQ(columns->tracks[i].target_id, rows->tracks[i].target_id);
      EXPECT_EQ(columns->tracks[i].rms_after_m, rows->tracks[i].rms_after_m);
      EXPECT_EQ(columns->tracks[i].residual_m, rows->tracks[i].residual_m);
    }
  }
}

// Without residuals the RMS after comes from each track's moments re-expanded about the estimate,
// with them sample by sample; on noisy and on noiseless data the two agree.
TEST(Fit, RmsAfterFromMomentsMatchesTheSampleSum) {
  for (const char* name : {"fit_noisy_raw.json", "fit_noiseless.json"}) {
    const testing::FitCase c = testing::LoadFitCase(name);
    const StatusOr<FitSummary> moments = testing::FitWith(c.nominal, c.tracks, {}, false);
    const StatusOr<FitSummary> samples = testing::FitWith(c.nominal, c.tracks, {}, true);
    ASSERT_TRUE(moments.ok() && samples.ok());
    EXPECT_EQ(moments->bias(), samples->bias());
    const double tolerance_m = 1e-12 * samples->rms_before_m;
    EXPECT_NEAR(moments->rms_after_m, samples->rms_after_m, tolerance_m) << name;
    for (std::size_t i = 0; i < samples->tracks.size(); ++i) {
      EXPECT_NEAR(moments->tracks[i].rms_after_m, samples->tracks[i].rms_after_m, tolerance_m)
          << name << " track " << i;
    }
    EXPECT_NEAR(moments->cost_after, samples->cost_after, 1e-9 * samples->cost_after + 1e-12)
        << name;
  }
}

// ObjectiveAbout takes the moments down to J2 = 1e-6 M. Tracks whose errors the bias dominates, as
// filtered ones' do, sit between 1e-6 and 1e-3 M: there the RMS after must still be the sample
// sum's to 1e-8.
TEST(Fit, RmsAfterFromMomentsHoldsWhereTheBiasDominates) {
  const testing::FitCase c = testing::LoadFitCase("fit_noiseless.json");
  const Mat3 w_nominal = SiteToAntenna(c.nominal).transpose();
  Rng rng(5);
  int in_band = 0;
  for (const double sigma_m : {1.0, 0.1, 0.01}) {
    std::vector<FitTrack> tracks = c.tracks;
    for (FitTrack& t : tracks) {
      for (Vec3& b : t.reference_m) b += sigma_m * Vec3(rng.Normal(), rng.Normal(), rng.Normal());
    }
    const StatusOr<FitSummary> moments = testing::FitWith(c.nominal, tracks, {}, false);
    const StatusOr<FitSummary> samples = testing::FitWith(c.nominal, tracks, {}, true);
    ASSERT_TRUE(moments.ok() && samples.ok());
    const Mat3 w_hat = SiteToAntenna(moments->corrected).transpose();
    const Mat3 d = w_hat - w_nominal;
    for (std::size_t i = 0; i < tracks.size(); ++i) {
      AlignmentReduction r;
      for (std::size_t k = 0; k < tracks[i].radar.size(); ++k) {
        r.Add(BiconicToAntenna(tracks[i].radar[k]), tracks[i].reference_m[k], w_nominal);
      }
      const double q = ((d * r.scatter).cwiseProduct(d)).sum();
      const double share = r.About(w_nominal, w_hat).objective_m2 /
                           std::pow(std::sqrt(r.objective_m2) + std::sqrt(q), 2);
      in_band += share > 1e-6 && share < 1e-3;
      EXPECT_NEAR(moments->tracks[i].rms_after_m, samples->tracks[i].rms_after_m,
                  1e-8 * samples->tracks[i].rms_after_m)
          << "sigma " << sigma_m << " m, track " << i << ", J2 / M = " << share;
    }
    EXPECT_NEAR(moments->rms_after_m, samples->rms_after_m, 1e-8 * samples->rms_after_m);
  }
  EXPECT_GT(in_band, 0) << "no track between 1e-6 and 1e-3 M: the test does not reach the band";
}

TEST(Fit, NelderMeadAgreesWithClosedFormOnRandomGeometries) {
  Rng rng(21);
  for (int trial = 0; trial < 20; ++trial) {
    Scenario s;
    // Azimuths across the wrap at +-180 deg as well as near 0.
    s.nominal = {rng.Uniform(-0.01, 0.01), rng.Uniform(-0.01, 0.01), rng.Uniform(-3.14, 3.14),
                 rng.Uniform(0.0, 0.4)};
    s.true_bias = AngleBias(rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(-3, 3)) * 1e-3;
    s.duration_s = 20.0;
    s.targets = DrawTargets(3, s.nominal, s.duration_s, 100 + trial);
    ASSERT_EQ(s.targets.size(), 3u);
    Rng noise(trial);
    const auto series = SimulateMeasurements(s, trial % 2 == 0 ? &noise : nullptr);
    ASSERT_TRUE(series.ok()) << series.status().message();
    std::vector<FitTrack> tracks;
    for (const TargetSeries& t : *series)
      tracks.push_back({"", t.time_s, t.measured, t.truth_site_m});
    const auto nm = testing::FitWith(s.nominal, tracks, WithSolver(Solver::kNelderMead), false);
    const auto cf = testing::FitWith(s.nominal, tracks, WithSolver(Solver::kClosedForm), false);
    ASSERT_TRUE(nm.ok() && cf.ok());
    EXPECT_LT(MaxArcsec(nm->bias(), cf->bias()), kNoisyTol_arcsec)
        << "trial " << trial << ": " << nm->message;
    if (trial % 2 == 1) {  // noiseless: both recover the truth
      EXPECT_LT(MaxArcsec(cf->bias(), s.true_bias), kNoiselessTol_arcsec);
      EXPECT_LT(MaxArcsec(nm->bias(), s.true_bias), kNoiselessTol_arcsec);
    }
  }
}

TEST(Fit, NormalMatrixMatchesFiniteDifferenceJacobian) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  const AlignmentReduction r = Reduce(c.nominal, c.tracks);
  const AngleBias theta(3e-4, -2e-4, -2e-3);
  constexpr double kStep = 1e-7;
  Mat3 fd_normal = Mat3::Zero();
  for (const FitTrack& t : c.tracks) {
    for (std::size_t k = 0; k < t.radar.size(); ++k) {
      const Vec3 a = BiconicToAntenna(t.radar[k]);
      Mat3 jac;
      for (int i = 0; i < 3; ++i) {
        AngleBias step = AngleBias::Zero();
        step[i] = kStep;
        jac.col(i) = (SiteToAntenna(WithBias(c.nominal, theta + step)).transpose() * a -
                      SiteToAntenna(WithBias(c.nominal, theta - step)).transpose() * a) /
                     (2 * kStep);
      }
      fd_normal += jac.transpose() * jac;
    }
  }
  const Mat3 normal = NormalMatrix(c.nominal, theta, r.scatter);
  EXPECT_LT((normal - fd_normal).norm(), 1e-6 * normal.norm());
}

TEST(Fit, ClosedFormWrapsAzimuthAcrossPlusMinusPi) {
  // Nominal beta_a just below +180 deg, true just past it: the bias must come back small, not ~2
  // pi.
  Scenario s;
  s.nominal = {0.0, 0.0, std::numbers::pi - 1e-4, 0.1};
  s.true_bias = AngleBias(1e-4, -2e-4, 3e-4);
  s.duration_s = 10.0;
  s.targets = DrawTargets(3, s.nominal, s.duration_s, 9);
  const auto series = SimulateMeasurements(s, nullptr);
  ASSERT_TRUE(series.ok());
  std::vector<FitTrack> tracks;
  for (const TargetSeries& t : *series)
    tracks.push_back({"", t.time_s, t.measured, t.truth_site_m});
  const auto fit = testing::FitWith(s.nominal, tracks, WithSolver(Solver::kClosedForm), false);
  ASSERT_TRUE(fit.ok());
  EXPECT_LT(MaxArcsec(fit->bias(), s.true_bias), kNoiselessTol_arcsec);
}

TEST(Fit, WrapAngle) {
  EXPECT_DOUBLE_EQ(WrapAngle(0.25), 0.25);
  EXPECT_NEAR(WrapAngle(2 * std::numbers::pi + 0.1), 0.1, 1e-15);
  EXPECT_NEAR(WrapAngle(-std::numbers::pi), std::numbers::pi, 1e-15);
  EXPECT_NEAR(WrapAngle(std::numbers::pi), std::numbers::pi, 1e-15);
}

// --- refusals ---

std::vector<FitTrack> LineOfSightTrack(int samples) {
  FitTrack t;
  t.target_id = "radial";
  for (int k = 0; k < samples; ++k) {
    t.radar.push_back({40e3 + 100.0 * k, 0.1, 0.05});  // one direction: roll about it is free
    t.reference_m.push_back(BiconicToSite(Mat3::Identity(), t.radar.back()));
  }
  return {t};
}

TEST(FitRefusal, NoSamples) {
  const auto fit = testing::FitWith({}, std::vector<FitTrack>{}, {}, false);
  ASSERT_FALSE(fit.ok());
  EXPECT_EQ(fit.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(fit.status().message().find("no samples"), std::string::npos);
}

TEST(FitRefusal, FewerThanThreeSamples) {
  std::vector<FitTrack> tracks = LineOfSightTrack(2);
  tracks[0].radar[1].sin_phi_b = -0.2;
  const auto fit = testing::FitWith({}, tracks, {}, false);
  ASSERT_FALSE(fit.ok());
  EXPECT_EQ(fit.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(fit.status().message().find("fewer than 3"), std::string::npos);
}

TEST(FitRefusal, DegenerateGeometry) {
  for (Solver s : {Solver::kNelderMead, Solver::kClosedForm}) {
    const auto fit = testing::FitWith({}, LineOfSightTrack(50), WithSolver(s), false);
    ASSERT_FALSE(fit.ok());
    EXPECT_EQ(fit.status().code(), StatusCode::kFailedPrecondition);
    EXPECT_NE(fit.status().message().find("degenerate geometry"), std::string::npos)
        << fit.status().message();
  }
}

// Core names a bad sample by its location, as data, with a plain message; the API turns it into
// the schema's field path. Both layouts give the same location.
TEST(FitRefusal, NonFiniteAndOutOfDomainValuesGiveTheSampleLocation) {
  using F = SampleField;
  using E = SampleFault;
  struct Case {
    std::function<void(FitTrack&)> spoil;
    std::string expect;
    SampleLocation where;
  };
  const std::vector<Case> cases = {
      {[](FitTrack& t) { t.radar[7].range_m = NAN; },
       "non-finite",
       {0, 7, F::kRange, E::kNonFinite}},
      {[](FitTrack& t) { t.radar[2].sin_phi_b = NAN; },
       "non-finite",
       {0, 2, F::kSinPhiB, E::kNonFinite}},
      {[](FitTrack& t) { t.radar[6].sin_phi_h = INFINITY; },
       "non-finite",
       {0, 6, F::kSinPhiH, E::kNonFinite}},
      {[](FitTrack& t) { t.radar[3].range_m = -1.0; },
       "range_m must be > 0",
       {0, 3, F::kRange, E::kNotPositive}},
      {[](FitTrack& t) {
         t.radar[4].sin_phi_b = 0.9;
         t.radar[4].sin_phi_h = 0.9;
       },
       "sin_phi_b^2 + sin_phi_h^2 > 1",
       {0, 4, F::kSinPhiH, E::kOutsideDomain}},
      {[](FitTrack& t) { t.reference_m[5].x() = INFINITY; },
       "non-finite reference",
       {0, 5, F::kRefNorth, E::kNonFinite}},
      {[](FitTrack& t) { t.reference_m[8].y() = NAN; },
       "non-finite reference",
       {0, 8, F::kRefUp, E::kNonFinite}},
      {[](FitTrack& t) { t.reference_m[1].z() = -INFINITY; },
       "non-finite reference",
       {0, 1, F::kRefEast, E::kNonFinite}},
  };
  for (const Case& c : cases) {
    std::vector<FitTrack> tracks = LineOfSightTrack(10);
    c.spoil(tracks[0]);
    const auto fit = testing::FitWith(Orientation{}, tracks, {}, false);
    ASSERT_FALSE(fit.ok());
    EXPECT_EQ(fit.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(fit.status().message().find(c.expect), std::string::npos) << fit.status().message();
    EXPECT_EQ(fit.status().message().find("tracks["), std::string::npos) << fit.status().message();
    EXPECT_EQ(fit.status().location(), std::optional<SampleLocation>(c.where)) << c.expect;
    // The same samples read in place as columns.
    const auto in_place = FitColumns({}, tracks, {}, false);
    ASSERT_FALSE(in_place.ok());
    EXPECT_EQ(in_place.status().code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(in_place.status().message(), fit.status().message());
    EXPECT_EQ(in_place.status().location(), fit.status().location()) << c.expect;
  }
}

TEST(FitRefusal, UnequalLengthsGiveTheTrack) {
  std::vector<FitTrack> tracks = LineOfSightTrack(10);
  tracks[0].reference_m.pop_back();
  const SampleLocation where{0, std::nullopt, SampleField::kLengths, SampleFault::kLengthMismatch};
  const auto fit = testing::FitWith(Orientation{}, tracks, {}, false);
  ASSERT_FALSE(fit.ok());
  EXPECT_NE(fit.status().message().find("reference positions"), std::string::npos);
  EXPECT_EQ(fit.status().location(), std::optional<SampleLocation>(where));
  const auto in_place = FitColumns({}, tracks, {}, false);  // a short column, named by its length
  ASSERT_FALSE(in_place.ok());
  EXPECT_NE(in_place.status().message().find("columns of 10 and 9 samples"), std::string::npos)
      << in_place.status().message();
  EXPECT_EQ(in_place.status().location(), std::optional<SampleLocation>(where));
}

}  // namespace
}  // namespace radalign::core
