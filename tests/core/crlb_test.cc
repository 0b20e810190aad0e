#include "radalign/core/crlb.h"

#include <gtest/gtest.h>

#include "common/vectors.h"
#include "radalign/core/monte_carlo.h"
#include "radalign/core/random.h"

namespace radalign::core {
namespace {

Biconic Measure(const Orientation& o, const Vec3& r_m) {
  return SiteToBiconic(SiteToAntenna(o), r_m);
}

TEST(Crlb, BiconicJacobianMatchesFiniteDifferences) {
  Rng rng(2);
  constexpr double kStep = 1e-7;
  for (int i = 0; i < 20; ++i) {
    const Orientation o{rng.Uniform(-0.01, 0.01), rng.Uniform(-0.01, 0.01), rng.Uniform(-3, 3),
                        rng.Uniform(0, 0.4)};
    const Vec3 r_m = SiteToAntenna(o).transpose() *
                     Vec3(rng.Uniform(3e4, 8e4), rng.Uniform(-2e4, 2e4), rng.Uniform(-2e4, 2e4));
    const Mat3 j = BiconicAngleJacobian(SiteToAntenna(o), SiteToAntennaDerivatives(o), r_m);
    for (int k = 0; k < 3; ++k) {
      AngleBias step = AngleBias::Zero();
      step[k] = kStep;
      const Biconic p = Measure(WithBias(o, step), r_m), m = Measure(WithBias(o, -step), r_m);
      const Vec3 fd((p.range_m - m.range_m) / (2 * kStep),
                    (p.sin_phi_b - m.sin_phi_b) / (2 * kStep),
                    (p.sin_phi_h - m.sin_phi_h) / (2 * kStep));
      EXPECT_NEAR(j(0, k), 0.0, 1e-6);  // a rotation does not change the range
      EXPECT_NEAR(j(1, k), fd[1], 1e-7);
      EXPECT_NEAR(j(2, k), fd[2], 1e-7);
      EXPECT_NEAR(fd[0], 0.0, 1e-3);
    }
  }
}

TEST(Crlb, FisherMatchesFiniteDifferenceFisher) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  const AngleBias truth =
      AngleBias(testing::Vec3Of(c.expected(), "trueBiasArcsec")) / kArcsecPerRad;
  const Orientation o = WithBias(c.nominal, truth);
  const MeasurementNoise noise{50.0, 0.002, 0.002};
  AngleFisherInformation fisher(o, noise);
  Mat3 fd_fisher = Mat3::Zero();
  constexpr double kStep = 1e-6;
  const Vec3 inverse_variance(1 / 2500.0, 1 / 4e-6, 1 / 4e-6);
  for (const FitTrack& t : c.tracks) {
    for (const Vec3& b : t.reference_m) {
      fisher.Add(b);
      Mat3 j;
      for (int k = 0; k < 3; ++k) {
        AngleBias step = AngleBias::Zero();
        step[k] = kStep;
        const Biconic p = Measure(WithBias(o, step), b), m = Measure(WithBias(o, -step), b);
        j.col(k) =
            Vec3(p.range_m - m.range_m, p.sin_phi_b - m.sin_phi_b, p.sin_phi_h - m.sin_phi_h) /
            (2 * kStep);
      }
      fd_fisher += j.transpose() * inverse_variance.asDiagonal() * j;
    }
  }
  EXPECT_LT((fisher.information() - fd_fisher).norm(), 1e-6 * fd_fisher.norm());
}

TEST(Crlb, MatchesTheSharedVector) {
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  const auto& noise_json = testing::Field(c.expected(), "noise");
  const MeasurementNoise noise{testing::Number(noise_json, "sigmaRangeM"),
                               testing::Number(noise_json, "sigmaSinPhiB"),
                               testing::Number(noise_json, "sigmaSinPhiH")};
  const AngleBias truth =
      AngleBias(testing::Vec3Of(c.expected(), "trueBiasArcsec")) / kArcsecPerRad;
  AngleFisherInformation fisher(WithBias(c.nominal, truth), noise);
  for (const FitTrack& t : c.tracks) {
    for (const Vec3& b : t.reference_m) fisher.Add(b);
  }
  const StatusOr<AngleBias> sd = fisher.Stddev();
  ASSERT_TRUE(sd.ok());
  const Vec3 want = testing::Vec3Of(c.expected(), "crlbStddevArcsec");
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR((*sd)[k] * kArcsecPerRad, want[k], 1e-4 * want[k]) << "angle " << k;
  }
}

TEST(Crlb, SingularInformationIsRefused) {
  AngleFisherInformation fisher({}, MeasurementNoise{});
  fisher.Add(Vec3(4e4, 1e3, 2e3));  // one point cannot fix three angles
  EXPECT_FALSE(fisher.Stddev().ok());
}

// The unweighted fit to raw measurements is close to, but not exactly, efficient: an independent
// implementation measured 0.99-1.15 x CRLB on three geometries of the paper's scenario.
TEST(Crlb, UnweightedRawFitStaysNearTheBoundOverMonteCarlo) {
  constexpr int kRuns = 300;
  for (std::uint64_t geometry : {1u, 2u, 3u}) {
    Scenario s;
    s.nominal = {0.0, 0.0, 30 * kRadPerDeg, 15 * kRadPerDeg};
    s.true_bias = AngleBias(100.152, -50.565, -415.685) / kArcsecPerRad;
    s.targets = DrawTargets(4, s.nominal, s.duration_s, geometry);
    ASSERT_EQ(s.targets.size(), 4u);
    MonteCarloOptions mc;
    mc.runs = kRuns;
    mc.seed = 1000 + geometry;
    mc.source = TrackSource::kRaw;
    const StatusOr<MonteCarloResult> r = RunMonteCarlo(s, mc);
    ASSERT_TRUE(r.ok()) << r.status().message();
    const RmsPoint& p = r->rms_vs_time.back();
    for (int k = 0; k < 3; ++k) {
      const double ratio = p.rms_error[k] / p.crlb_stddev[k];
      EXPECT_GT(ratio, 0.9) << "geometry " << geometry << " angle " << k;
      EXPECT_LT(ratio, 1.25) << "geometry " << geometry << " angle " << k;
      // The mean error is within 4 standard errors of zero: the fit is unbiased.
      EXPECT_LT(std::abs(p.mean_error[k]), 4.0 * p.rms_error[k] / std::sqrt(kRuns));
      std::printf("geometry %llu angle %d: RMS %.2f\" CRLB %.2f\" ratio %.3f\n",
                  static_cast<unsigned long long>(geometry), k, p.rms_error[k] * kArcsecPerRad,
                  p.crlb_stddev[k] * kArcsecPerRad, ratio);
    }
  }
}

}  // namespace
}  // namespace radalign::core
