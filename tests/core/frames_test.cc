#include "radalign/core/frames.h"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include "common/vectors.h"
#include "radalign/core/random.h"

namespace radalign::core {
namespace {

constexpr double kOrthonormalTol = 1e-14;
constexpr double kRoundTripTol = 1e-9;   // metres and m/s at ranges of 10^5 m
constexpr double kVectorRelTol = 1e-10;  // against the independent implementation
constexpr double kFiniteDifferenceTol = 1e-6;

Orientation RandomOrientation(Rng& rng) {
  return {rng.Uniform(-0.05, 0.05), rng.Uniform(-0.05, 0.05), rng.Uniform(-3.1, 3.1),
          rng.Uniform(0.0, 0.5)};
}

TEST(Frames, ElementaryAndFullRotationsAreProperOrthonormal) {
  Rng rng(1);
  for (int i = 0; i < 50; ++i) {
    const double angle = rng.Uniform(-4.0, 4.0);
    for (const Mat3& m : {BetaMatrix(angle), EpsilonMatrix(angle), TauMatrix(angle),
                          SiteToAntenna(RandomOrientation(rng))}) {
      EXPECT_LT((m * m.transpose() - Mat3::Identity()).norm(), kOrthonormalTol);
      EXPECT_NEAR(m.determinant(), 1.0, kOrthonormalTol);
    }
  }
}

TEST(Frames, ZeroAnglesMakeTheFramesCoincide) {
  EXPECT_LT((SiteToAntenna(Orientation{}) - Mat3::Identity()).norm(), 1e-15);
}

TEST(Frames, TargetAtAntennaAzimuthAndTiltLiesOnBoresight) {
  for (double beta : {-2.5, -0.3, 0.0, 0.5236, 1.7, 3.0}) {
    for (double tilt : {0.0, 0.2618, 0.6}) {
      const Orientation o{0.0, 0.0, beta, tilt};
      // Azimuth from north towards east, elevation from the horizon; site [north, up, east].
      const Vec3 r_m = 50e3 * Vec3(std::cos(tilt) * std::cos(beta), std::sin(tilt),
                                   std::cos(tilt) * std::sin(beta));
      const Biconic b = SiteToBiconic(SiteToAntenna(o), r_m);
      EXPECT_NEAR(b.range_m, 50e3, 1e-9);
      EXPECT_NEAR(b.sin_phi_b, 0.0, 1e-14) << "beta " << beta << " tilt " << tilt;
      EXPECT_NEAR(b.sin_phi_h, 0.0, 1e-14) << "beta " << beta << " tilt " << tilt;
    }
  }
}

TEST(Frames, AzimuthRotatesFromNorthTowardsEast) {
  // With beta_a = 90 deg the boresight points east, so an eastern target is straight ahead.
  const Mat3 a = SiteToAntenna({0.0, 0.0, std::numbers::pi / 2, 0.0});
  EXPECT_LT((a * Vec3(0, 0, 1) - Vec3(1, 0, 0)).norm(), 1e-15);
}

TEST(Frames, SharedTransformVectors) {
  const auto json = testing::LoadJson(testing::VectorPath("transforms.json"));
  const auto& cases = testing::Field(json, "cases").list_value().values();
  ASSERT_GE(cases.size(), 10);
  for (int i = 0; i < cases.size(); ++i) {
    const auto& c = cases[i];
    const Mat3 a = SiteToAntenna(testing::OrientationOf(testing::Field(c, "orientationRad")));
    const Vec3 r_m = testing::Vec3Of(c, "siteNUEM");
    const Vec3 v_m = testing::Vec3Of(c, "siteVelocityNUEMps");
    const auto& want = testing::Field(c, "biconic");
    const auto& want_rates = testing::Field(c, "biconicRates");
    const Biconic b = SiteToBiconic(a, r_m);
    const BiconicRates rates = SiteToBiconicRates(a, r_m, v_m);
    const double range = testing::Number(want, "rangeM");
    EXPECT_NEAR(b.range_m, range, kVectorRelTol * range) << "case " << i;
    EXPECT_NEAR(b.sin_phi_b, testing::Number(want, "sinPhiB"), kVectorRelTol) << "case " << i;
    EXPECT_NEAR(b.sin_phi_h, testing::Number(want, "sinPhiH"), kVectorRelTol) << "case " << i;
    EXPECT_NEAR(rates.range_rate_mps, testing::Number(want_rates, "rangeRateMps"),
                kVectorRelTol * v_m.norm())
        << "case " << i;
    const double angular_scale = v_m.norm() / range;
    EXPECT_NEAR(rates.sin_phi_b_rate_per_s, testing::Number(want_rates, "sinPhiBRatePerS"),
                kVectorRelTol * angular_scale)
        << "case " << i;
    EXPECT_NEAR(rates.sin_phi_h_rate_per_s, testing::Number(want_rates, "sinPhiHRatePerS"),
                kVectorRelTol * angular_scale)
        << "case " << i;
  }
}

TEST(Frames, SiteBiconicRoundTripForPositionsAndVelocities) {
  Rng rng(7);
  for (int i = 0; i < 200; ++i) {
    const Mat3 a = SiteToAntenna(RandomOrientation(rng));
    // A point in front of the antenna: draw it in the antenna frame, map to site.
    const Vec3 r_a(rng.Uniform(1e3, 2e5), rng.Uniform(-1e5, 1e5), rng.Uniform(-1e5, 1e5));
    const Vec3 r_m = a.transpose() * r_a;
    const Vec3 v_m(rng.Uniform(-400, 400), rng.Uniform(-100, 100), rng.Uniform(-400, 400));
    const Biconic b = SiteToBiconic(a, r_m);
    ASSERT_TRUE(CheckBiconic(b).ok());
    EXPECT_LT((BiconicToSite(a, b) - r_m).norm(), kRoundTripTol * r_m.norm() / 1e5);
    const BiconicRates rates = SiteToBiconicRates(a, r_m, v_m);
    EXPECT_LT((BiconicRatesToSite(a, b, rates) - v_m).norm(), kRoundTripTol);
  }
}

TEST(Frames, BiconicRatesMatchFiniteDifferencesOfPositions) {
  Rng rng(11);
  constexpr double kStep_s = 1e-3;
  for (int i = 0; i < 100; ++i) {
    const Mat3 a = SiteToAntenna(RandomOrientation(rng));
    const Vec3 r_m =
        a.transpose() * Vec3(rng.Uniform(2e4, 1e5), rng.Uniform(-3e4, 3e4), rng.Uniform(-3e4, 3e4));
    const Vec3 v_m(rng.Uniform(-300, 300), rng.Uniform(-50, 50), rng.Uniform(-300, 300));
    const Biconic plus = SiteToBiconic(a, r_m + v_m * kStep_s);
    const Biconic minus = SiteToBiconic(a, r_m - v_m * kStep_s);
    const BiconicRates rates = SiteToBiconicRates(a, r_m, v_m);
    const double range_rate_fd = (plus.range_m - minus.range_m) / (2 * kStep_s);
    const double u_rate_fd = (plus.sin_phi_b - minus.sin_phi_b) / (2 * kStep_s);
    const double v_rate_fd = (plus.sin_phi_h - minus.sin_phi_h) / (2 * kStep_s);
    EXPECT_NEAR(rates.range_rate_mps, range_rate_fd, kFiniteDifferenceTol * v_m.norm());
    const double angular_scale = v_m.norm() / r_m.norm();
    EXPECT_NEAR(rates.sin_phi_b_rate_per_s, u_rate_fd, kFiniteDifferenceTol * angular_scale);
    EXPECT_NEAR(rates.sin_phi_h_rate_per_s, v_rate_fd, kFiniteDifferenceTol * angular_scale);
  }
}

TEST(Frames, OrientationDerivativesMatchFiniteDifferences) {
  Rng rng(3);
  constexpr double kStep = 1e-6;
  for (int i = 0; i < 20; ++i) {
    const Orientation o = RandomOrientation(rng);
    const std::array<Mat3, 3> da = SiteToAntennaDerivatives(o);
    for (int k = 0; k < 3; ++k) {
      AngleBias step = AngleBias::Zero();
      step[k] = kStep;
      const Mat3 fd =
          (SiteToAntenna(WithBias(o, step)) - SiteToAntenna(WithBias(o, -step))) / (2 * kStep);
      EXPECT_LT((fd - da[k]).norm(), 1e-8) << "angle " << k;
    }
  }
}

TEST(Frames, DomainChecksNameTheRule) {
  EXPECT_TRUE(CheckBiconic({1e4, 0.3, -0.4}).ok());
  EXPECT_NE(CheckBiconic({0.0, 0.1, 0.1}).message().find("range_m must be > 0"), std::string::npos);
  EXPECT_NE(CheckBiconic({-5.0, 0.1, 0.1}).message().find("range_m"), std::string::npos);
  EXPECT_NE(CheckBiconic({1e4, 0.8, 0.7}).message().find("> 1"), std::string::npos);
  EXPECT_EQ(CheckBiconic({NAN, 0.1, 0.1}).code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(InBiconicDomain(Vec3(-1.0, 0.0, 0.0)));
  EXPECT_TRUE(InBiconicDomain(Vec3(0.0, 1.0, 0.0)));
}

}  // namespace
}  // namespace radalign::core
