#include "radalign/core/extended_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "radalign/core/crlb.h"
#include "radalign/core/random.h"
#include "radalign/core/scenario.h"
#include "vectors.h"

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
                   const Vec3& acceleration_mps2 = Vec3::Zero()) {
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
    t.target_id = "T" + std::to_string(i + 1);
    std::vector<Vec3> vel;
    auto position = [&](double time) {
      return Vec3(targets[i].position_m + targets[i].velocity_mps * time +
                  0.5 * acceleration_mps2 * time * time);
    };
    for (int k = 0; k < n; ++k) {
      const double time = k / rate_hz;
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

ExtendedFitOptions Options(std::vector<Parameter> set, Solver solver) {
  ExtendedFitOptions o;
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
void ExpectRecovered(const ExtendedFitSummary& fit, const FullBias& truth, double rel,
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
      const auto fit = FitExtended(kNominal, d.tracks, Options(set, s));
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
      ExtendedFitOptions o = Options(set, s);
      o.noise = MeasurementNoise{};
      const auto fit = FitExtended(kNominal, d.tracks, o);
      ASSERT_TRUE(fit.ok()) << SetName(set) << SolverName(s) << ": " << fit.status().message();
      ExpectRecovered(*fit, truth, kNoiselessRelTol, SetName(set) + SolverName(s) + " ML");
      EXPECT_LT(fit->rms_normalised_after, 1e-6) << fit->message;
    }
  }
}

// The paper's reduced fit with LM (fit.h) reaches the closed-form optimum of the shared vector.
TEST(ExtendedFit, ReducedLevenbergMarquardtReachesTheClosedForm) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  FitOptions lm, cf;
  lm.solver = Solver::kLevenbergMarquardt;
  cf.solver = Solver::kClosedForm;
  const auto a = FitAlignment(c.nominal, c.tracks, lm, false);
  const auto b = FitAlignment(c.nominal, c.tracks, cf, false);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT((a->solution.bias - b->solution.bias).cwiseAbs().maxCoeff() * kArcsecPerRad, 1e-6)
      << a->message;
  EXPECT_GT(a->solution.evaluations, 1);
}

}  // namespace
}  // namespace radalign::core
