// The cost models of the one fit (core/src/cost_models.h) against each other: the paper's 3 x 3
// reduction is the rotation block of the 16 x 16 moments, so the two one-pass forms must hold the
// same sums for the same samples.
#include "cost_models.h"

#include <gtest/gtest.h>

#include "common/vectors.h"

namespace radalign::core::internal {
namespace {

constexpr double kSumRelTol = 1e-12;  // two summation orders of the same products

TEST(CostModels, PaperReductionIsTheRotationBlockOfTheMoments) {
  for (const char* name : {"fit_noiseless.json", "fit_noisy_raw.json"}) {
    SCOPED_TRACE(name);
    const testing::FitCase c = testing::LoadFitCase(name);
    const Mat3 w0 = SiteToAntenna(c.nominal).transpose();
    StatusOr<Data> data = Prepare(c.tracks, /*timed=*/false);
    ASSERT_TRUE(data.ok()) << data.status().message();
    Moments z = Moments::Zero();
    AlignmentReduction reduction;
    for (std::size_t i = 0; i < c.tracks.size(); ++i) {
      z += ReduceMoments(*data, w0, i);
      for (std::size_t k = 0; k < c.tracks[i].radar.size(); ++k) {
        reduction.Add(BiconicToAntenna(c.tracks[i].radar[k]), c.tracks[i].reference_m[k], w0);
      }
    }
    const double scale_s = reduction.scatter.norm(), scale_e = reduction.cross_error.norm();
    EXPECT_LE((z.block<3, 3>(kA, kA) - reduction.scatter).norm(), kSumRelTol * scale_s);
    EXPECT_LE((z.block<3, 3>(kE, kA) - reduction.cross_error).norm(), kSumRelTol * scale_e);
    const double j_w0 = z.block<3, 3>(kE, kE).trace();
    EXPECT_NEAR(j_w0, reduction.objective_m2, kSumRelTol * reduction.objective_m2);
    EXPECT_EQ(z(kOne, kOne), static_cast<double>(reduction.samples));
  }
}

}  // namespace
}  // namespace radalign::core::internal
