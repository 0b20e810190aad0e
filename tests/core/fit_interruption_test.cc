// core::Fit's stop_requested (fit.h "Interruption"), on every route: polling changes nothing, a
// stop at any poll gives kCancelled, and a pass over a long track is polled block by block.
#include <gtest/gtest.h>

#include <functional>
#include <string>
#include <vector>

#include "common/vectors.h"
#include "radalign/core/fit.h"

namespace radalign::core {
namespace {

// fit_noisy_raw.json's tracks as one track of `copies` x 1200 samples: several blocks of 16384.
FitTrack LongTrack(const testing::FitCase& c, int copies) {
  FitTrack out;
  out.target_id = "long";
  for (int i = 0; i < copies; ++i) {
    for (const FitTrack& t : c.tracks) {
      out.radar.insert(out.radar.end(), t.radar.begin(), t.radar.end());
      out.reference_m.insert(out.reference_m.end(), t.reference_m.begin(), t.reference_m.end());
    }
  }
  return out;
}

// A stop_requested that never stops and counts its polls.
std::function<bool()> CountingPolls(int* polls) {
  return [polls] {
    ++*polls;
    return false;
  };
}

struct Route {
  std::string name;
  FitOptions options;
};

std::vector<Route> Routes() {
  std::vector<Route> routes;
  routes.push_back({"paper Nelder-Mead", {}});
  FitOptions closed;
  closed.solver = Solver::kClosedForm;
  routes.push_back({"paper closed form", closed});
  FitOptions lm;
  lm.parameters = {Parameter::kEpsilon, Parameter::kTau, Parameter::kBetaA, Parameter::kRangeBias};
  lm.solver = Solver::kLevenbergMarquardt;
  routes.push_back({"moments, LM", lm});
  FitOptions huber = lm;
  huber.loss = Loss::kHuber;
  routes.push_back({"samples, Huber, LM", huber});
  FitOptions nelder_mead = huber;
  nelder_mead.solver = Solver::kNelderMead;  // the stop is thrown inside NLopt's objective
  routes.push_back({"samples, Huber, Nelder-Mead", nelder_mead});
  FitOptions ml = lm;
  ml.noise = MeasurementNoise{50.0, 0.002, 0.002};
  routes.push_back({"measurement space, LM", ml});
  return routes;
}

class FitInterruption : public ::testing::Test {
 protected:
  const testing::FitCase c_ = testing::LoadFitCase("fit_noisy_raw.json");
  const std::vector<FitTrack> tracks_{LongTrack(c_, 20)};  // 24,000 samples
};

TEST_F(FitInterruption, PollingChangesNothingAndAStopAtAnyPollCancels) {
  for (const Route& route : Routes()) {
    SCOPED_TRACE(route.name);
    const StatusOr<FitSummary> plain = Fit(c_.nominal, tracks_, route.options);
    ASSERT_TRUE(plain.ok()) << plain.status().message();

    FitOptions counted = route.options;
    int polls = 0;
    counted.stop_requested = CountingPolls(&polls);
    const StatusOr<FitSummary> polled = Fit(c_.nominal, tracks_, counted);
    ASSERT_TRUE(polled.ok()) << polled.status().message();
    EXPECT_EQ(polled->value, plain->value);
    EXPECT_EQ(polled->cost_after, plain->cost_after);
    EXPECT_EQ(polled->evaluations, plain->evaluations);
    ASSERT_GE(polls, 2);

    for (const int stop_at : {1, polls / 2, polls}) {
      FitOptions stopped = route.options;
      int seen = 0;
      stopped.stop_requested = [&seen, stop_at] { return ++seen >= stop_at; };
      const StatusOr<FitSummary> out = Fit(c_.nominal, tracks_, stopped);
      ASSERT_FALSE(out.ok()) << "stop at poll " << stop_at << " of " << polls;
      EXPECT_EQ(out.status().code(), StatusCode::kCancelled) << out.status().message();
      EXPECT_NE(out.status().message().find("fit stopped"), std::string::npos);
      EXPECT_EQ(seen, stop_at) << "the fit went on polling after the stop";
    }
  }
}

// Every evaluation of the per-sample model walks the 24,000 samples and polls at samples 0 and
// 16384 of the track: at least two polls an evaluation, however the solver counts them.
TEST_F(FitInterruption, APassOverALongTrackIsPolledEveryBlockOfSamples) {
  FitOptions ml = Routes().back().options;
  int polls = 0;
  ml.stop_requested = CountingPolls(&polls);
  const StatusOr<FitSummary> out = Fit(c_.nominal, tracks_, ml);
  ASSERT_TRUE(out.ok()) << out.status().message();
  ASSERT_GT(out->evaluations, 0);
  EXPECT_GE(polls, 2 * out->evaluations);
}

// The columns read in place take the paper's route with the same polls.
TEST_F(FitInterruption, ColumnsAreInterruptibleToo) {
  const FitTrack& t = tracks_.front();
  std::vector<double> range, u, v, north, up, east;
  for (std::size_t k = 0; k < t.radar.size(); ++k) {
    range.push_back(t.radar[k].range_m);
    u.push_back(t.radar[k].sin_phi_b);
    v.push_back(t.radar[k].sin_phi_h);
    north.push_back(t.reference_m[k][0]);
    up.push_back(t.reference_m[k][1]);
    east.push_back(t.reference_m[k][2]);
  }
  const std::vector<FitTrackColumns> columns{{"long", {}, range, u, v, north, up, east}};
  FitOptions options;
  options.stop_requested = [] { return true; };
  const StatusOr<FitSummary> out = Fit(c_.nominal, columns, options);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), StatusCode::kCancelled);
}

}  // namespace
}  // namespace radalign::core
