#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <thread>

#include "common/vectors.h"
#include "radalign/core/crlb.h"
#include "radalign/core/fit.h"
#include "radalign/core/random.h"
#include "radalign/core/scenario.h"

namespace radalign::core {
namespace {

using P = Parameter;

constexpr double kNoiselessRelTol = 1e-6;  // the bound for noiseless recovery
constexpr double kArcsec = 1.0 / kArcsecPerRad;

// The paper's biases and values of the other parameters of the order met in practice.
FullBias PaperTruth() {
  FullBias t = FullBias::Zero();
  t[Index(P::kEpsilon)] = 100.152 * kArcsec;
  t[Index(P::kTau)] = -50.565 * kArcsec;
  t[Index(P::kBetaA)] = -415.685 * kArcsec;
  t[Index(P::kEpsilonA)] = 200.0 * kArcsec;
  t[Index(P::kRangeBias)] = 25.0;
  t[Index(P::kRangeGain)] = 3e-4;
  t[Index(P::kTimeBias)] = 0.04;
  t[Index(P::kSiteNorth)] = 12.0;
  t[Index(P::kSiteUp)] = -5.0;
  t[Index(P::kSiteEast)] = 8.0;
  return t;
}

// `truth` restricted to `set`: the parameters outside it are zero (held at the default initial).
FullBias Restrict(const FullBias& truth, const std::vector<Parameter>& set) {
  FullBias out = FullBias::Zero();
  for (const Parameter p : set) out[Index(p)] = truth[Index(p)];
  return out;
}

const Orientation kNominal{0.0, 0.0, 30 * kRadPerDeg, 15 * kRadPerDeg};

struct Synthetic {
  std::vector<TargetMotion> targets;
  std::vector<FitTrack> tracks;
  std::vector<std::vector<Vec3>> velocity;  // the reference's, at the stamps
};

// Measurements built here from the spec, independently of MeasureWithBias: a sample stamped t was
// taken at t - dt, where the target was at r(t - dt); the radar sees r - s through A(true), and
// measures (1 + k) R + dR. The reference is the target's position at the stamp.
Synthetic MakeData(const FullBias& truth, const std::vector<TargetMotion>& targets,
                   double duration_s, double rate_hz, Rng* rng, const MeasurementNoise& noise = {},
                   const Vec3& acceleration_mps2 = Vec3::Zero(), double stamp_jitter_s = 0.0) {
  Rng jitter(99);
  Synthetic out;
  out.targets = targets;
  const Orientation true_orientation{kNominal.epsilon_rad + truth[0], kNominal.tau_rad + truth[1],
                                     kNominal.beta_a_rad + truth[2],
                                     kNominal.epsilon_a_rad + truth[3]};
  const Mat3 a = SiteToAntenna(true_orientation);
  const Vec3 site = truth.segment<3>(Index(P::kSiteNorth));
  const int n = SampleCount(duration_s, rate_hz);
  for (std::size_t i = 0; i < targets.size(); ++i) {
    FitTrack t;
    t.target_id = "T";
    t.target_id += std::to_string(i + 1);
    std::vector<Vec3> vel;
    auto position = [&](double time) {
      return Vec3(targets[i].position_m + targets[i].velocity_mps * time +
                  0.5 * acceleration_mps2 * time * time);
    };
    for (int k = 0; k < n; ++k) {
      const double time = k / rate_hz + stamp_jitter_s * jitter.Uniform(-1.0, 1.0);
      Biconic z = SiteToBiconic(a, position(time - truth[Index(P::kTimeBias)]) - site);
      z.range_m = (1.0 + truth[Index(P::kRangeGain)]) * z.range_m + truth[Index(P::kRangeBias)];
      if (rng != nullptr) {
        z.range_m += noise.sigma_range_m * rng->Normal();
        z.sin_phi_b += noise.sigma_sin_phi_b * rng->Normal();
        z.sin_phi_h += noise.sigma_sin_phi_h * rng->Normal();
      }
      t.time_s.push_back(time);
      t.radar.push_back(z);
      t.reference_m.push_back(position(time));
      vel.push_back(targets[i].velocity_mps + acceleration_mps2 * time);
    }
    out.tracks.push_back(std::move(t));
    out.velocity.push_back(std::move(vel));
  }
  return out;
}

std::vector<TargetMotion> PaperTargets(std::uint64_t seed, double duration_s = 100.0) {
  std::vector<TargetMotion> t = DrawTargets(4, kNominal, duration_s, seed);
  EXPECT_EQ(t.size(), 4u);
  return t;
}

FitOptions Options(std::vector<Parameter> set, Solver solver) {
  FitOptions o;
  o.parameters = std::move(set);
  o.solver = solver;
  return o;
}

std::string SetName(const std::vector<Parameter>& set) {
  std::string s;
  for (const Parameter p : set) s += std::string(ParameterName(p)) + " ";
  return s;
}

const char* SolverName(Solver s) {
  return s == Solver::kClosedForm ? "closed form"
                                  : (s == Solver::kNelderMead ? "Nelder-Mead" : "LM");
}

// Every estimated parameter within `rel` of its (non-zero) true value.
void ExpectRecovered(const FitSummary& fit, const FullBias& truth, double rel,
                     const std::string& what) {
  for (const Parameter p : fit.parameters) {
    const double want = truth[Index(p)];
    EXPECT_NEAR(fit.value[Index(p)], want, rel * std::abs(want))
        << what << ": " << ParameterName(p) << " relative error "
        << std::abs(fit.value[Index(p)] - want) / std::abs(want) << "; " << fit.message;
  }
}

// The sets of the issue: the paper's, each extension on its own, and together.
const std::vector<std::vector<Parameter>> kSets = {
    {P::kEpsilon, P::kTau, P::kBetaA},
    {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeGain},
    {P::kEpsilon, P::kTau, P::kBetaA, P::kSiteNorth, P::kSiteUp, P::kSiteEast},
    {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeGain, P::kSiteNorth, P::kSiteUp, P::kSiteEast},
    {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeBias},
    {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeBias, P::kRangeGain},
    {P::kEpsilon, P::kTau, P::kBetaA, P::kTimeBias},
    {P::kTau, P::kBetaA, P::kEpsilonA},
    {P::kBetaA, P::kRangeBias},
    {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeBias, P::kRangeGain, P::kTimeBias, P::kSiteNorth,
     P::kSiteUp, P::kSiteEast},
};

bool ClosedFormApplies(const std::vector<Parameter>& set) {
  int rotation = 0, site = 0, other = 0;
  for (const Parameter p : set) {
    if (Index(p) < 3)
      ++rotation;
    else if (Index(p) >= Index(P::kSiteNorth))
      ++site;
    else if (p != P::kRangeGain)
      ++other;
  }
  return rotation == 3 && other == 0 && (site == 0 || site == 3);
}

TEST(ExtendedFit, NoiselessRecoveryOfEverySetByEverySolverInPositionSpace) {
  const std::vector<TargetMotion> targets = PaperTargets(1, 30.0);
  for (const auto& set : kSets) {
    const FullBias truth = Restrict(PaperTruth(), set);
    const Synthetic d = MakeData(truth, targets, 30.0, 10.0, nullptr);
    for (Solver s : {Solver::kLevenbergMarquardt, Solver::kNelderMead, Solver::kClosedForm}) {
      if (s == Solver::kClosedForm && !ClosedFormApplies(set)) continue;
      const auto fit = Fit(kNominal, d.tracks, Options(set, s));
      ASSERT_TRUE(fit.ok()) << SetName(set) << SolverName(s) << ": " << fit.status().message();
      ExpectRecovered(*fit, truth, kNoiselessRelTol, SetName(set) + SolverName(s));
      EXPECT_LT(fit->rms_after_m, 1e-5) << fit->message;
      EXPECT_TRUE(fit->warnings.empty()) << SetName(set) << fit->warnings.front();
    }
  }
}

TEST(ExtendedFit, NoiselessRecoveryOfEverySetInMeasurementSpace) {
  const std::vector<TargetMotion> targets = PaperTargets(2, 20.0);
  for (const auto& set : kSets) {
    const FullBias truth = Restrict(PaperTruth(), set);
    const Synthetic d = MakeData(truth, targets, 20.0, 5.0, nullptr);
    for (Solver s : {Solver::kLevenbergMarquardt, Solver::kNelderMead}) {
      FitOptions o = Options(set, s);
      o.noise = MeasurementNoise{};
      const auto fit = Fit(kNominal, d.tracks, o);
      ASSERT_TRUE(fit.ok()) << SetName(set) << SolverName(s) << ": " << fit.status().message();
      ExpectRecovered(*fit, truth, kNoiselessRelTol, SetName(set) + SolverName(s) + " ML");
      EXPECT_LT(fit->rms_normalised_after, 1e-6) << fit->message;
    }
  }
}

// The paper's reduced fit with the one LM (SolveReduced, alignment_reduction.h) reaches the
// closed-form optimum of the shared vector.
TEST(ExtendedFit, ReducedLevenbergMarquardtReachesTheClosedForm) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  AlignmentReduction reduction;
  const Mat3 w_nominal = SiteToAntenna(c.nominal).transpose();
  for (const FitTrack& t : c.tracks) {
    for (std::size_t k = 0; k < t.radar.size(); ++k) {
      reduction.Add(BiconicToAntenna(t.radar[k]), t.reference_m[k], w_nominal);
    }
  }
  FitOptions lm;
  lm.solver = Solver::kLevenbergMarquardt;
  const auto a = SolveReduced(c.nominal, reduction, lm);
  ASSERT_TRUE(a.ok());
  const AngleBias b = ClosedFormBias(c.nominal, reduction);
  EXPECT_LT((a->bias - b).cwiseAbs().maxCoeff() * kArcsecPerRad, 1e-6)
      << TerminationName(a->termination);
  EXPECT_GT(a->evaluations, 1);
}

// --- the paper's route ---

TEST(ExtendedFit, DefaultIsThePapersFitExactly) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  for (Solver s : {Solver::kNelderMead, Solver::kClosedForm}) {
    FitOptions paper;
    paper.solver = s;
    const auto want = testing::FitWith(c.nominal, c.tracks, paper, true);
    FitOptions o;  // parameters empty: the paper's three
    o.solver = s;
    o.include_residuals = true;
    const auto got = Fit(c.nominal, c.tracks, o);
    ASSERT_TRUE(want.ok() && got.ok());
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(got->value[i], want->bias()[i]) << SolverName(s);
      EXPECT_EQ(got->stddev[i], want->bias_stddev()[i]);
    }
    EXPECT_TRUE(got->value.tail<7>().isZero(0.0));
    EXPECT_EQ(got->rms_before_m, want->rms_before_m);
    EXPECT_EQ(got->rms_after_m, want->rms_after_m);
    EXPECT_EQ(got->evaluations, want->evaluations);
    EXPECT_EQ(got->termination, want->termination);
    ASSERT_EQ(got->tracks.size(), want->tracks.size());
    EXPECT_EQ(got->tracks[1].residual_m, want->tracks[1].residual_m);
    EXPECT_EQ(got->parameters, (std::vector<Parameter>{P::kEpsilon, P::kTau, P::kBetaA}));
  }
}

// --- Jacobians ---

struct Point {
  Orientation nominal;
  FullBias theta;
  Vec3 reference, velocity, acceleration;
  Biconic measured;
};

Point RandomPoint(Rng& rng) {
  Point p;
  p.nominal = {rng.Uniform(-0.01, 0.01), rng.Uniform(-0.01, 0.01), rng.Uniform(-3, 3),
               rng.Uniform(0, 0.4)};
  p.theta << rng.Uniform(-1, 1) * 1e-3, rng.Uniform(-1, 1) * 1e-3, rng.Uniform(-1, 1) * 1e-3,
      rng.Uniform(-1, 1) * 1e-3, rng.Uniform(-30, 30), rng.Uniform(-1, 1) * 1e-3,
      rng.Uniform(-0.1, 0.1), rng.Uniform(-20, 20), rng.Uniform(-20, 20), rng.Uniform(-20, 20);
  p.reference = SiteToAntenna(p.nominal).transpose() *
                Vec3(rng.Uniform(3e4, 8e4), rng.Uniform(-2e4, 2e4), rng.Uniform(-2e4, 2e4));
  p.velocity = Vec3(rng.Uniform(-250, 250), rng.Uniform(-20, 20), rng.Uniform(-250, 250));
  p.acceleration = Vec3(rng.Uniform(-5, 5), rng.Uniform(-1, 1), rng.Uniform(-5, 5));
  p.measured = SiteToBiconic(SiteToAntenna(p.nominal), p.reference);
  p.measured.range_m += rng.Uniform(-100, 100);
  p.measured.sin_phi_b += rng.Uniform(-0.01, 0.01);
  p.measured.sin_phi_h += rng.Uniform(-0.01, 0.01);
  return p;
}

// Central-difference steps: about 1e-6 of each parameter's scale.
FullBias FdSteps() {
  FullBias h;
  h << 1e-7, 1e-7, 1e-7, 1e-7, 1e-4, 1e-7, 1e-6, 1e-4, 1e-4, 1e-4;
  return h;
}

TEST(ExtendedFitJacobian, PositionResidualAndJacobianMatchTheModelAndFiniteDifferences) {
  Rng rng(3);
  const FullBias h = FdSteps();
  for (int trial = 0; trial < 30; ++trial) {
    const Point p = RandomPoint(rng);
    const SampleLinearisation l =
        LinearisePosition(p.nominal, p.theta, p.measured, p.reference, p.velocity, p.acceleration);
    // The residual from the spec's formula, written out here.
    const Orientation o{p.nominal.epsilon_rad + p.theta[0], p.nominal.tau_rad + p.theta[1],
                        p.nominal.beta_a_rad + p.theta[2], p.nominal.epsilon_a_rad + p.theta[3]};
    const double dt = p.theta[6];
    const Vec3 want =
        SiteToAntenna(o).transpose() * ((p.measured.range_m - p.theta[4]) / (1 + p.theta[5])) *
            DirectionCosines(p.measured.sin_phi_b, p.measured.sin_phi_h) +
        p.theta.tail<3>() - (p.reference - dt * p.velocity + 0.5 * dt * dt * p.acceleration);
    EXPECT_LT((l.residual - want).norm(), 1e-9);
    for (int j = 0; j < kParameterCount; ++j) {
      FullBias plus = p.theta, minus = p.theta;
      plus[j] += h[j];
      minus[j] -= h[j];
      const Vec3 fd =
          (LinearisePosition(p.nominal, plus, p.measured, p.reference, p.velocity, p.acceleration)
               .residual -
           LinearisePosition(p.nominal, minus, p.measured, p.reference, p.velocity, p.acceleration)
               .residual) /
          (2 * h[j]);
      EXPECT_LT((l.jacobian.col(j) - fd).norm(), 1e-6 * l.jacobian.col(j).norm() + 1e-7)
          << ParameterName(static_cast<Parameter>(j)) << " trial " << trial;
    }
  }
}

TEST(ExtendedFitJacobian, MeasurementResidualAndJacobianMatchTheModelAndFiniteDifferences) {
  Rng rng(4);
  const FullBias h = FdSteps();
  const MeasurementNoise noise{50.0, 0.002, 0.003};
  for (int trial = 0; trial < 30; ++trial) {
    const Point p = RandomPoint(rng);
    const SampleLinearisation l = LineariseMeasurement(p.nominal, p.theta, noise, p.measured,
                                                       p.reference, p.velocity, p.acceleration);
    const Orientation o{p.nominal.epsilon_rad + p.theta[0], p.nominal.tau_rad + p.theta[1],
                        p.nominal.beta_a_rad + p.theta[2], p.nominal.epsilon_a_rad + p.theta[3]};
    const double dt = p.theta[6];
    Biconic predicted =
        SiteToBiconic(SiteToAntenna(o), p.reference - dt * p.velocity +
                                            0.5 * dt * dt * p.acceleration - p.theta.tail<3>());
    predicted.range_m = (1 + p.theta[5]) * predicted.range_m + p.theta[4];
    const Vec3 want((p.measured.range_m - predicted.range_m) / noise.sigma_range_m,
                    (p.measured.sin_phi_b - predicted.sin_phi_b) / noise.sigma_sin_phi_b,
                    (p.measured.sin_phi_h - predicted.sin_phi_h) / noise.sigma_sin_phi_h);
    EXPECT_LT((l.residual - want).norm(), 1e-9 * want.norm());
    for (int j = 0; j < kParameterCount; ++j) {
      FullBias plus = p.theta, minus = p.theta;
      plus[j] += h[j];
      minus[j] -= h[j];
      const Vec3 fd = (LineariseMeasurement(p.nominal, plus, noise, p.measured, p.reference,
                                            p.velocity, p.acceleration)
                           .residual -
                       LineariseMeasurement(p.nominal, minus, noise, p.measured, p.reference,
                                            p.velocity, p.acceleration)
                           .residual) /
                      (2 * h[j]);
      EXPECT_LT((l.jacobian.col(j) - fd).norm(), 1e-6 * l.jacobian.col(j).norm() + 1e-8)
          << ParameterName(static_cast<Parameter>(j)) << " trial " << trial;
    }
  }
}

TEST(ExtendedFitJacobian, MeasureWithBiasIsTheSpecsModel) {
  Rng rng(5);
  for (int trial = 0; trial < 10; ++trial) {
    const Point p = RandomPoint(rng);
    const Orientation o{p.nominal.epsilon_rad + p.theta[0], p.nominal.tau_rad + p.theta[1],
                        p.nominal.beta_a_rad + p.theta[2], p.nominal.epsilon_a_rad + p.theta[3]};
    Biconic want = SiteToBiconic(SiteToAntenna(o), p.reference - p.theta.tail<3>());
    want.range_m = (1 + p.theta[5]) * want.range_m + p.theta[4];
    const Biconic got = MeasureWithBias(p.nominal, p.theta, p.reference);
    EXPECT_NEAR(got.range_m, want.range_m, 1e-8);
    EXPECT_NEAR(got.sin_phi_b, want.sin_phi_b, 1e-14);
    EXPECT_NEAR(got.sin_phi_h, want.sin_phi_h, 1e-14);
  }
}

// --- the extended bound ---

TEST(ExtendedCrlb, FisherMatchesFiniteDifferencesOfTheMeasurementModel) {
  Rng rng(6);
  const Point p0 = RandomPoint(rng);
  const MeasurementNoise noise{50.0, 0.002, 0.003};
  const Vec3 inverse_variance(1 / (50.0 * 50.0), 1 / 4e-6, 1 / 9e-6);
  std::vector<Parameter> all;
  for (int j = 0; j < kParameterCount; ++j) all.push_back(static_cast<Parameter>(j));
  FisherInformation fisher(p0.nominal, p0.theta, all, noise);
  Eigen::Matrix<double, kParameterCount, kParameterCount> fd_info =
      Eigen::Matrix<double, kParameterCount, kParameterCount>::Zero();
  const FullBias h = FdSteps();
  for (int k = 0; k < 50; ++k) {
    const Point p = RandomPoint(rng);
    fisher.Add(p.reference, p.velocity, p.acceleration);
    auto measure = [&](const FullBias& theta) {
      const double dt = theta[6];
      const Biconic b = MeasureWithBias(
          p0.nominal, theta, p.reference - dt * p.velocity + 0.5 * dt * dt * p.acceleration);
      return Vec3(b.range_m, b.sin_phi_b, b.sin_phi_h);
    };
    Eigen::Matrix<double, 3, kParameterCount> j;
    for (int c = 0; c < kParameterCount; ++c) {
      FullBias plus = p0.theta, minus = p0.theta;
      plus[c] += h[c];
      minus[c] -= h[c];
      j.col(c) = (measure(plus) - measure(minus)) / (2 * h[c]);
    }
    fd_info += j.transpose() * inverse_variance.asDiagonal() * j;
  }
  EXPECT_LT((fisher.information() - fd_info).norm(), 1e-6 * fd_info.norm());
  // Ten parameters, four of them rotations: a singular information, refused.
  EXPECT_FALSE(fisher.Bound().ok());
}

TEST(ExtendedCrlb, PaperSetEqualsTheAngleBoundAndTracksEqualSamples) {
  const FullBias truth = Restrict(PaperTruth(), {P::kEpsilon, P::kTau, P::kBetaA});
  const Synthetic d = MakeData(truth, PaperTargets(7), 100.0, 10.0, nullptr);
  const MeasurementNoise noise;
  const Orientation true_orientation{truth[0], truth[1], kNominal.beta_a_rad + truth[2],
                                     kNominal.epsilon_a_rad};
  AngleFisherInformation angles(true_orientation, noise);
  for (const FitTrack& t : d.tracks) {
    for (const Vec3& b : t.reference_m) angles.Add(b);
  }
  const auto want = angles.Stddev();
  const auto got = ExtendedCrlb(kNominal, truth, {}, d.tracks, noise);
  ASSERT_TRUE(want.ok() && got.ok()) << got.status().message();
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(got->stddev[i], (*want)[i], 1e-9 * (*want)[i]);
  EXPECT_NEAR(got->correlation(0, 0), 1.0, 1e-12);

  // With the time bias, the tracks' finite-difference velocities equal the exact ones (straight
  // lines).
  const std::vector<Parameter> set = {P::kEpsilon, P::kTau, P::kBetaA, P::kTimeBias, P::kRangeBias};
  FullBias truth2 = Restrict(PaperTruth(), set);
  FisherInformation exact(kNominal, truth2, set, noise);
  for (std::size_t i = 0; i < d.tracks.size(); ++i) {
    for (std::size_t k = 0; k < d.tracks[i].reference_m.size(); ++k) {
      exact.Add(d.tracks[i].reference_m[k], d.velocity[i][k]);
    }
  }
  const auto a = exact.Bound();
  const auto b = ExtendedCrlb(kNominal, truth2, set, d.tracks, noise);
  ASSERT_TRUE(a.ok() && b.ok());
  for (const Parameter p : set) {
    EXPECT_NEAR(b->stddev[Index(p)], a->stddev[Index(p)], 1e-6 * a->stddev[Index(p)]);
  }
}

// --- refusals and warnings ---

TEST(ExtendedFitRefusal, AFourthRotationIsRefusedNamingTheAngles) {
  const FullBias truth = Restrict(PaperTruth(), {P::kEpsilon, P::kTau, P::kBetaA});
  const Synthetic d = MakeData(truth, PaperTargets(1, 20.0), 20.0, 10.0, nullptr);
  for (Solver s : {Solver::kLevenbergMarquardt, Solver::kNelderMead}) {
    for (bool ml : {false, true}) {
      FitOptions o = Options({P::kEpsilonA, P::kEpsilon, P::kBetaA, P::kTau}, s);
      if (ml) o.noise = MeasurementNoise{};
      const auto fit = Fit(kNominal, d.tracks, o);
      ASSERT_FALSE(fit.ok());
      EXPECT_EQ(fit.status().code(), StatusCode::kFailedPrecondition);
      const std::string& m = fit.status().message();
      EXPECT_NE(m.find("not jointly observable"), std::string::npos) << m;
      for (const char* name : {"EPSILON,", "TAU", "BETA_A", "EPSILON_A"}) {
        EXPECT_NE(m.find(name), std::string::npos) << name << " missing in: " << m;
      }
    }
  }
}

TEST(ExtendedFitRefusal, AParameterWithoutEffectIsRefusedByName) {
  // Targets at rest: the time bias moves nothing.
  std::vector<TargetMotion> targets = PaperTargets(1, 20.0);
  for (TargetMotion& t : targets) t.velocity_mps.setZero();
  const Synthetic d = MakeData(FullBias::Zero(), targets, 20.0, 10.0, nullptr);
  const auto fit =
      Fit(kNominal, d.tracks, Options({P::kEpsilon, P::kTimeBias}, Solver::kLevenbergMarquardt));
  ASSERT_FALSE(fit.ok());
  EXPECT_EQ(fit.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(fit.status().message().find("TIME_BIAS is not observable"), std::string::npos)
      << fit.status().message();
}

TEST(ExtendedFitRefusal, BadOptionsAndInputsNameTheField) {
  const Synthetic d = MakeData(FullBias::Zero(), PaperTargets(1, 10.0), 10.0, 10.0, nullptr);
  struct Case {
    std::function<void(FitOptions&, std::vector<FitTrack>&)> spoil;
    StatusCode code;
    std::string expect;
    std::optional<SampleLocation> where = std::nullopt;  // a bad sample's, as data
  };
  const std::vector<Case> cases = {
      {[](FitOptions& o, auto&) {
         o.parameters = {P::kTau, P::kBetaA, P::kTau};
       },
       StatusCode::kInvalidArgument, "parameters[2]: TAU listed twice"},
      {[](FitOptions& o, auto&) { o.parameters = {static_cast<Parameter>(12)}; },
       StatusCode::kInvalidArgument, "parameters[0]: unknown parameter 12"},
      {[](FitOptions& o, auto&) {
         o.parameters = {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeBias};
         o.solver = Solver::kClosedForm;
       },
       StatusCode::kInvalidArgument, "closed form applies to"},
      {[](FitOptions& o, auto&) {
         o.parameters = {P::kEpsilon, P::kTau, P::kBetaA};
         o.solver = Solver::kClosedForm;
         o.loss = Loss::kHuber;
       },
       StatusCode::kInvalidArgument, "closed form needs the squared loss"},
      {[](FitOptions& o, auto&) {
         o.noise = MeasurementNoise{0.0, 0.002, 0.002};
       },
       StatusCode::kInvalidArgument, "noise.sigma_range_m: must be > 0"},
      {[](FitOptions& o, auto&) { o.initial[Index(P::kRangeGain)] = -1.0; },
       StatusCode::kInvalidArgument, "RANGE_GAIN must be > -1"},
      {[](FitOptions& o, auto& t) {
         o.parameters = {P::kEpsilon, P::kTimeBias};
         t[1].time_s[5] = t[1].time_s[4];
       },
       StatusCode::kInvalidArgument, "not after the previous stamp",
       SampleLocation{1, 5, SampleField::kTime, SampleFault::kNotIncreasing}},
      {[](FitOptions& o, auto& t) {
         o.parameters = {P::kEpsilon, P::kTimeBias};
         t[2].time_s.clear();
       },
       StatusCode::kInvalidArgument, "the time bias needs >= 3",
       SampleLocation{2, std::nullopt, SampleField::kTime, SampleFault::kTooFewStamps}},
      {[](FitOptions&, auto& t) { t[3].radar[7].sin_phi_b = 2.0; }, StatusCode::kInvalidArgument,
       "sin_phi_b^2 + sin_phi_h^2 > 1",
       SampleLocation{3, 7, SampleField::kSinPhiH, SampleFault::kOutsideDomain}},
      {[](FitOptions&, auto& t) { t.clear(); }, StatusCode::kInvalidArgument, "no samples"},
  };
  for (const Case& c : cases) {
    FitOptions o =
        Options({P::kEpsilon, P::kTau, P::kBetaA, P::kRangeBias}, Solver::kLevenbergMarquardt);
    std::vector<FitTrack> tracks = d.tracks;
    c.spoil(o, tracks);
    const auto fit = Fit(kNominal, tracks, o);
    ASSERT_FALSE(fit.ok()) << c.expect;
    EXPECT_EQ(fit.status().code(), c.code) << fit.status().message();
    EXPECT_NE(fit.status().message().find(c.expect), std::string::npos) << fit.status().message();
    EXPECT_EQ(fit.status().location(), c.where) << c.expect;
    EXPECT_EQ(fit.status().message().find("tracks["), std::string::npos) << "core names no path";
  }
}

TEST(ExtendedFitWarning, SiteOffsetInANarrowFarSectorIsFittedWithAWarning) {
  RandomTargetOptions narrow;
  narrow.min_range_m = 180e3;
  narrow.max_range_m = 185e3;
  narrow.azimuth_half_width_rad = 0.5 * kRadPerDeg;
  narrow.min_elevation_rad = 3.0 * kRadPerDeg;
  narrow.max_elevation_rad = 3.5 * kRadPerDeg;
  const std::vector<TargetMotion> targets = DrawTargets(4, kNominal, 10.0, 5, narrow);
  ASSERT_EQ(targets.size(), 4u);
  const std::vector<Parameter> set = {P::kEpsilon,   P::kTau,    P::kBetaA,
                                      P::kSiteNorth, P::kSiteUp, P::kSiteEast};
  const FullBias truth = Restrict(PaperTruth(), set);
  const Synthetic d = MakeData(truth, targets, 10.0, 10.0, nullptr);
  const auto fit = Fit(kNominal, d.tracks, Options(set, Solver::kLevenbergMarquardt));
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  std::printf("narrow: %s\n", fit->warnings.empty() ? "" : fit->warnings[0].c_str());
  ASSERT_EQ(fit->warnings.size(), 1u);
  EXPECT_NE(fit->warnings[0].find("weakly observable: condition number"), std::string::npos)
      << fit->warnings[0];
  EXPECT_GT(fit->condition_number, FitOptions{}.warn_condition);
  ExpectRecovered(*fit, truth, 1e-4, "narrow sector");  // noiseless: still recovered
  // The same set over the paper's wide sector is well observable.
  const Synthetic wide = MakeData(truth, PaperTargets(5, 30.0), 30.0, 10.0, nullptr);
  const auto ok = Fit(kNominal, wide.tracks, Options(set, Solver::kLevenbergMarquardt));
  ASSERT_TRUE(ok.ok());
  EXPECT_TRUE(ok->warnings.empty());
  std::printf("condition: narrow sector %.3g, paper's sector %.3g\n", fit->condition_number,
              ok->condition_number);
}

// --- more of the model ---

TEST(ExtendedFit, TimeBiasWithAcceleratingTargetsAndUnevenStamps) {
  // The quadratic through neighbouring references is exact for constant acceleration.
  const std::vector<Parameter> set = {P::kEpsilon, P::kTau, P::kBetaA, P::kTimeBias};
  FullBias truth = Restrict(PaperTruth(), set);
  truth[Index(P::kTimeBias)] = 0.35;  // beyond a sample interval
  const Synthetic d =
      MakeData(truth, PaperTargets(3, 30.0), 30.0, 10.0, nullptr, {}, Vec3(3.0, 0.5, -2.0), 0.03);
  for (bool ml : {false, true}) {
    FitOptions o = Options(set, Solver::kLevenbergMarquardt);
    if (ml) o.noise = MeasurementNoise{};
    const auto fit = Fit(kNominal, d.tracks, o);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    ExpectRecovered(*fit, truth, kNoiselessRelTol, ml ? "ML" : "position");
  }
}

TEST(ExtendedFit, RecoversTheTruthThatTheScenarioInjects) {
  // The simulation (scenario.h) and the fit share one convention for every parameter.
  Scenario s;
  s.nominal = kNominal;
  const FullBias want = PaperTruth();
  s.true_bias = want.head<3>();
  s.sensor_bias.range_bias_m = want[Index(P::kRangeBias)];
  s.sensor_bias.range_gain = want[Index(P::kRangeGain)];
  s.sensor_bias.time_bias_s = want[Index(P::kTimeBias)];
  s.sensor_bias.site_offset_m = want.tail<3>();
  s.duration_s = 30.0;
  s.targets = PaperTargets(4, s.duration_s);
  const auto series = SimulateMeasurements(s, nullptr);
  ASSERT_TRUE(series.ok()) << series.status().message();
  std::vector<FitTrack> tracks;
  for (const TargetSeries& t : *series) tracks.push_back({"", t.time_s, t.measured, t.reference_m});
  const std::vector<Parameter> set = {P::kEpsilon,   P::kTau,       P::kBetaA,
                                      P::kRangeBias, P::kRangeGain, P::kTimeBias,
                                      P::kSiteNorth, P::kSiteUp,    P::kSiteEast};
  for (bool ml : {false, true}) {
    FitOptions o = Options(set, Solver::kLevenbergMarquardt);
    if (ml) o.noise = MeasurementNoise{};
    const auto fit = Fit(kNominal, tracks, o);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    ExpectRecovered(*fit, TrueFullBias(s), kNoiselessRelTol, ml ? "ML" : "position");
  }
}

// --- agreement of the solvers on noisy data ---

TEST(ExtendedFitAgreement, AllSolversAgreeOnNoisyData) {
  const std::vector<TargetMotion> targets = PaperTargets(8, 20.0);
  Rng rng(11);
  for (const auto& set : kSets) {
    const FullBias truth = Restrict(PaperTruth(), set);
    const Synthetic d = MakeData(truth, targets, 20.0, 5.0, &rng);
    for (bool ml : {false, true}) {
      FitOptions o = Options(set, Solver::kLevenbergMarquardt);
      if (ml) o.noise = MeasurementNoise{};
      const auto lm = Fit(kNominal, d.tracks, o);
      ASSERT_TRUE(lm.ok()) << lm.status().message();
      std::vector<Solver> others = {Solver::kNelderMead};
      if (!ml && ClosedFormApplies(set)) others.push_back(Solver::kClosedForm);
      for (Solver s : others) {
        o.solver = s;
        const auto other = Fit(kNominal, d.tracks, o);
        ASSERT_TRUE(other.ok()) << other.status().message();
        // Nelder-Mead stops on its simplex size; the closed form is exact.
        const double tol = s == Solver::kNelderMead ? 1e-3 : 1e-6;
        for (const Parameter p : lm->parameters) {
          EXPECT_NEAR(other->value[Index(p)], lm->value[Index(p)], tol * lm->stddev[Index(p)])
              << SetName(set) << SolverName(s) << (ml ? " ML " : " ") << ParameterName(p) << ": "
              << other->message;
        }
        EXPECT_LE(lm->cost_after, other->cost_after * (1 + 1e-12)) << SetName(set);
      }
    }
  }
}

TEST(ExtendedFitAgreement, MomentsEqualSamplePasses) {
  // A Huber scale beyond every residual is the squared loss, but walks the samples.
  const std::vector<Parameter> set = kSets.back();
  const FullBias truth = Restrict(PaperTruth(), set);
  Rng rng(12);
  const Synthetic d = MakeData(truth, PaperTargets(9, 20.0), 20.0, 10.0, &rng);
  FitOptions o = Options(set, Solver::kLevenbergMarquardt);
  const auto moments = Fit(kNominal, d.tracks, o);
  o.loss = Loss::kHuber;
  o.loss_scale = 1e9;
  const auto samples = Fit(kNominal, d.tracks, o);
  ASSERT_TRUE(moments.ok() && samples.ok());
  for (const Parameter p : set) {
    EXPECT_NEAR(samples->value[Index(p)], moments->value[Index(p)],
                1e-6 * moments->stddev[Index(p)])
        << ParameterName(p);
    EXPECT_NEAR(samples->stddev[Index(p)], moments->stddev[Index(p)],
                1e-6 * moments->stddev[Index(p)]);
  }
  EXPECT_NEAR(samples->cost_after, moments->cost_after, 1e-9 * moments->cost_after);
  EXPECT_NEAR(samples->cost_before, moments->cost_before, 1e-9 * moments->cost_before);
  EXPECT_NEAR(samples->condition_number, moments->condition_number,
              1e-6 * moments->condition_number);
}

// --- efficiency: maximum likelihood on raw plots against the extended CRLB ---

struct RunStats {
  FullBias sum_error = FullBias::Zero(), sum_error2 = FullBias::Zero(),
           sum_stddev = FullBias::Zero();
  int runs = 0;
  void Add(const FitSummary& fit, const FullBias& truth) {
    const FullBias e = fit.value - truth;
    sum_error += e;
    sum_error2 += e.cwiseProduct(e);
    sum_stddev += fit.stddev;
    ++runs;
  }
  double Rms(Parameter p) const { return std::sqrt(sum_error2[Index(p)] / runs); }
  double Mean(Parameter p) const { return sum_error[Index(p)] / runs; }
  double MeanStddev(Parameter p) const { return sum_stddev[Index(p)] / runs; }
};

// A small Monte Carlo (the >= 2000-run acceptance is monte_carlo_test's): 100 runs bound the RMS
// to about +-7% (1 sigma) of its expectation.
TEST(ExtendedFitEfficiency, MaximumLikelihoodOnRawPlotsIsConsistentWithTheExtendedCrlb) {
  constexpr int kRuns = 100;
  const std::vector<Parameter> set = {P::kEpsilon,   P::kTau,       P::kBetaA,
                                      P::kRangeBias, P::kRangeGain, P::kTimeBias,
                                      P::kSiteNorth, P::kSiteUp,    P::kSiteEast};
  const FullBias truth = Restrict(PaperTruth(), set);
  const std::vector<TargetMotion> targets = PaperTargets(1);
  const MeasurementNoise noise;
  const Synthetic clean = MakeData(truth, targets, 100.0, 10.0, nullptr);
  const auto crlb = ExtendedCrlb(kNominal, truth, set, clean.tracks, noise);
  ASSERT_TRUE(crlb.ok()) << crlb.status().message();
  FitOptions o = Options(set, Solver::kLevenbergMarquardt);
  o.noise = noise;
  RunStats stats;
  for (int run = 0; run < kRuns; ++run) {
    Rng rng(StreamSeed(2024, run));
    const Synthetic d = MakeData(truth, targets, 100.0, 10.0, &rng, noise);
    const auto fit = Fit(kNominal, d.tracks, o);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    stats.Add(*fit, truth);
    if (run == 0) std::printf("%s\n", fit->message.c_str());
  }
  for (const Parameter p : set) {
    const double bound = crlb->stddev[Index(p)];
    const double ratio = stats.Rms(p) / bound;
    std::printf("%-10s RMS/CRLB %.3f  mean/CRLB %+.3f  reported stddev/CRLB %.4f\n",
                std::string(ParameterName(p)).c_str(), ratio, stats.Mean(p) / bound,
                stats.MeanStddev(p) / bound);
    EXPECT_GT(ratio, 0.75) << ParameterName(p);
    EXPECT_LT(ratio, 1.25) << ParameterName(p);
    EXPECT_LT(std::abs(stats.Mean(p)), 4.0 * stats.Rms(p) / std::sqrt(kRuns)) << ParameterName(p);
    // The Fisher information at the estimate is the bound at the truth, nearly.
    EXPECT_NEAR(stats.MeanStddev(p), bound, 0.02 * bound) << ParameterName(p);
  }
}

// --- robustness ---

// 5% of the samples get a gross reference error: moved by 3 km in a random direction.
std::vector<std::pair<int, int>> SpoilReferences(std::vector<FitTrack>* tracks, Rng& rng) {
  std::vector<std::pair<int, int>> spoiled;
  for (std::size_t i = 0; i < tracks->size(); ++i) {
    for (std::size_t k = 0; k < (*tracks)[i].reference_m.size(); ++k) {
      if (rng.Uniform() >= 0.05) continue;
      const Vec3 direction = Vec3(rng.Normal(), rng.Normal(), rng.Normal()).normalized();
      (*tracks)[i].reference_m[k] += 3e3 * direction;
      spoiled.emplace_back(static_cast<int>(i), static_cast<int>(k));
    }
  }
  return spoiled;
}

TEST(ExtendedFitRobust, GrossReferenceErrorsFailTheSquaredLossNotTheRobustOnes) {
  constexpr int kRuns = 20;
  const std::vector<Parameter> set = {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeBias};
  const FullBias truth = Restrict(PaperTruth(), set);
  const std::vector<TargetMotion> targets = PaperTargets(2, 50.0);
  const MeasurementNoise noise;
  const Synthetic clean = MakeData(truth, targets, 50.0, 10.0, nullptr);
  const auto crlb = ExtendedCrlb(kNominal, truth, set, clean.tracks, noise);
  ASSERT_TRUE(crlb.ok());
  struct Variant {
    const char* name;
    Loss loss;
    bool ml;
  };
  const std::vector<Variant> variants = {
      {"Cauchy ML", Loss::kCauchy, true},      {"Huber ML", Loss::kHuber, true},
      {"Huber position", Loss::kHuber, false}, {"Cauchy position", Loss::kCauchy, false},
      {"squared ML", Loss::kSquared, true},    {"squared position", Loss::kSquared, false}};
  std::vector<RunStats> stats(variants.size());
  std::int64_t found = 0, injected = 0, false_alarms = 0, clean_samples = 0;
  for (int run = 0; run < kRuns; ++run) {
    Rng rng(StreamSeed(77, run)), outliers(StreamSeed(78, run));
    Synthetic d = MakeData(truth, targets, 50.0, 10.0, &rng, noise);
    const auto spoiled = SpoilReferences(&d.tracks, outliers);
    for (std::size_t v = 0; v < variants.size(); ++v) {
      FitOptions o = Options(set, Solver::kLevenbergMarquardt);
      o.loss = variants[v].loss;
      if (variants[v].ml) o.noise = noise;
      const auto fit = Fit(kNominal, d.tracks, o);
      ASSERT_TRUE(fit.ok()) << fit.status().message();
      stats[v].Add(*fit, truth);
      if (v == 0) {
        injected += static_cast<std::int64_t>(spoiled.size());
        clean_samples += fit->samples - static_cast<std::int64_t>(spoiled.size());
        for (const Outlier& out : fit->outliers) {
          const bool hit = std::find(spoiled.begin(), spoiled.end(),
                                     std::pair<int, int>(
                                         out.track, static_cast<int>(out.sample))) != spoiled.end();
          (hit ? found : false_alarms) += 1;
        }
        EXPECT_TRUE(fit->flagged_tracks.empty());
      }
    }
  }
  for (std::size_t v = 0; v < variants.size(); ++v) {
    double worst = 0.0;
    for (const Parameter p : set) {
      worst = std::max(worst, stats[v].Rms(p) / crlb->stddev[Index(p)]);
    }
    std::printf("%-17s worst RMS / clean CRLB %.2f\n", variants[v].name, worst);
    if (variants[v].loss == Loss::kSquared) {
      EXPECT_GT(worst, 5.0) << variants[v].name << ": the squared loss should visibly fail";
    } else {
      EXPECT_LT(worst, 1.5) << variants[v].name;
    }
  }
  // The down-weighted samples are the spoiled ones, and about 0.2% of the clean ones (those beyond
  // the automatic Cauchy scale, 3.8 sigma: P(chi_3 > 3.85) = 0.002).
  std::printf("outliers: %lld of %lld injected found, %lld false alarms in %lld clean samples\n",
              static_cast<long long>(found), static_cast<long long>(injected),
              static_cast<long long>(false_alarms), static_cast<long long>(clean_samples));
  EXPECT_GT(found, 0.95 * injected);
  EXPECT_LT(false_alarms, 0.005 * clean_samples);
}

TEST(ExtendedFitRobust, ATrackOfAnotherTargetIsFlaggedByItsId) {
  const std::vector<Parameter> set = {P::kEpsilon, P::kTau, P::kBetaA};
  const FullBias truth = Restrict(PaperTruth(), set);
  std::vector<TargetMotion> targets = PaperTargets(6, 30.0);
  Rng rng(13);
  Synthetic d = MakeData(truth, targets, 30.0, 10.0, &rng);
  // Track T3's reference is another aircraft flying 2 km beside it.
  for (Vec3& b : d.tracks[2].reference_m) b += Vec3(1500.0, 300.0, -1300.0);
  for (Loss loss : {Loss::kCauchy, Loss::kHuber, Loss::kSquared}) {
    for (bool ml : {false, true}) {
      FitOptions o = Options(set, Solver::kLevenbergMarquardt);
      o.loss = loss;
      if (ml) o.noise = MeasurementNoise{};
      const auto fit = Fit(kNominal, d.tracks, o);
      ASSERT_TRUE(fit.ok());
      ASSERT_EQ(fit->flagged_tracks.size(), 1u) << fit->message;
      EXPECT_EQ(fit->flagged_tracks[0].target_id, "T3");
      EXPECT_EQ(fit->flagged_tracks[0].track, 2);
      EXPECT_GT(fit->flagged_tracks[0].outlier_fraction, 0.9);
    }
  }
}

TEST(ExtendedFit, ConcurrentCallsGiveTheSerialResult) {
  const std::vector<Parameter> set = {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeBias, P::kTimeBias};
  const FullBias truth = Restrict(PaperTruth(), set);
  Rng rng(14), outliers(15);
  Synthetic d = MakeData(truth, PaperTargets(7, 20.0), 20.0, 10.0, &rng);
  SpoilReferences(&d.tracks, outliers);
  FitOptions o = Options(set, Solver::kLevenbergMarquardt);
  o.loss = Loss::kCauchy;
  o.noise = MeasurementNoise{};
  const auto serial = Fit(kNominal, d.tracks, o);
  ASSERT_TRUE(serial.ok());
  std::vector<FullBias> values(4);
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      for (int repeat = 0; repeat < 3; ++repeat) {
        const auto fit = Fit(kNominal, d.tracks, o);
        values[i] = fit.ok() ? fit->value : FullBias::Constant(NAN);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (const FullBias& v : values) EXPECT_EQ(v, serial->value);
}

TEST(ExtendedFitAgreement, HeldParametersEnterEverySolver) {
  // Range bias, time bias and gain known (held at their true values); rotation and site fitted.
  const std::vector<Parameter> set = {P::kEpsilon,   P::kTau,    P::kBetaA,
                                      P::kSiteNorth, P::kSiteUp, P::kSiteEast};
  const FullBias truth = PaperTruth().cwiseProduct(
      (FullBias() << 1, 1, 1, 0, 1, 1, 1, 1, 1, 1).finished());  // eps_a unbiased
  const Synthetic d = MakeData(truth, PaperTargets(10, 20.0), 20.0, 10.0, nullptr);
  for (Solver s : {Solver::kClosedForm, Solver::kLevenbergMarquardt, Solver::kNelderMead}) {
    FitOptions o = Options(set, s);
    o.initial = truth;
    for (const Parameter p : set) o.initial[Index(p)] = 0.0;
    const auto fit = Fit(kNominal, d.tracks, o);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    ExpectRecovered(*fit, truth, kNoiselessRelTol, std::string("held, ") + SolverName(s));
    for (const Parameter p : {P::kRangeBias, P::kRangeGain, P::kTimeBias}) {
      EXPECT_EQ(fit->value[Index(p)], truth[Index(p)]);
      EXPECT_EQ(fit->stddev[Index(p)], 0.0);
    }
  }
}

TEST(ExtendedFitAgreement, LevenbergMarquardtAndNelderMeadAgreeOnRobustLosses) {
  const std::vector<Parameter> set = {P::kEpsilon, P::kTau, P::kBetaA, P::kRangeBias};
  const FullBias truth = Restrict(PaperTruth(), set);
  Rng rng(16), outliers(17);
  Synthetic d = MakeData(truth, PaperTargets(11, 20.0), 20.0, 5.0, &rng);
  SpoilReferences(&d.tracks, outliers);
  for (Loss loss : {Loss::kHuber, Loss::kCauchy}) {
    for (bool ml : {false, true}) {
      FitOptions o = Options(set, Solver::kLevenbergMarquardt);
      o.loss = loss;
      o.loss_scale = ml ? 4.0 : 200.0;  // standard deviations, or metres
      if (ml) o.noise = MeasurementNoise{};
      const auto lm = Fit(kNominal, d.tracks, o);
      o.solver = Solver::kNelderMead;
      const auto nm = Fit(kNominal, d.tracks, o);
      ASSERT_TRUE(lm.ok() && nm.ok());
      EXPECT_FALSE(lm->outliers.empty());
      for (const Parameter p : set) {
        EXPECT_NEAR(nm->value[Index(p)], lm->value[Index(p)], 1e-3 * lm->stddev[Index(p)])
            << (loss == Loss::kHuber ? "Huber" : "Cauchy") << (ml ? " ML " : " ")
            << ParameterName(p) << ": " << nm->message;
      }
      EXPECT_LE(lm->cost_after, nm->cost_after * (1 + 1e-12));
    }
  }
}

}  // namespace
}  // namespace radalign::core
