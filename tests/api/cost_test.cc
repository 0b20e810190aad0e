// api::EstimateCost and CheckRequestCost (api/cost.h): the requests of issue 11 are refused by the
// default caps with a message naming the cap and the figure, ordinary requests pass, and the
// estimate grows with each of the factors that drive the work.
#include "api/cost.h"

#include <gtest/gtest.h>

#include <string>

#include "api/json/json.h"
#include "common/api_vectors.h"

namespace radalign::api {
namespace {

v1::SimulateRequest Simulate(const std::string& json) {
  auto request = ParseJsonAs<v1::SimulateRequest>(json);
  EXPECT_TRUE(request.ok()) << request.error().message;
  return *request;
}

std::string Refusal(const RequestCost& cost, const Limits& limits = {}) {
  auto error = CheckRequestCost(cost, limits);
  if (!error) return "";
  EXPECT_EQ(error->code, ErrorCode::kResourceExhausted);
  return error->message;
}

TEST(RequestCost, TheIssuesCostlyStudiesAreRefusedByTheDefaultCaps) {
  // 430 s of a worker before the caps.
  const std::string runs = Refusal(EstimateCost(Simulate(R"({"monteCarloRuns":100000})")));
  EXPECT_NE(runs.find("s of CPU"), std::string::npos) << runs;
  EXPECT_NE(runs.find("over the cap of 30 s (--max-request-cpu-s)"), std::string::npos) << runs;
  // A 243 MB answer before the caps.
  const std::string big = Refusal(EstimateCost(Simulate(R"({"randomTargets":2,"rateHz":10000})")));
  EXPECT_NE(big.find("over the cap of 64 MiB (--max-response-bytes)"), std::string::npos) << big;
}

TEST(RequestCost, OrdinaryRequestsPassTheDefaultCaps) {
  EXPECT_EQ(Refusal(EstimateCost(PaperScenario(500))), "");
  EXPECT_EQ(Refusal(EstimateCost(Simulate("{}"))), "");
  EXPECT_EQ(Refusal(EstimateCost(testing::VectorRequest("fit_noisy_raw.json"))), "");
  EXPECT_EQ(Refusal(EstimateFitCost(100'000, v1::FitOptions(), true)), "");
}

TEST(RequestCost, EachCapNamesItselfAndTheRequestsFigure) {
  const RequestCost cost = EstimateCost(PaperScenario(500));
  Limits limits;
  limits.max_request_cpu_s = cost.cpu_s / 2;
  EXPECT_NE(Refusal(cost, limits).find("--max-request-cpu-s"), std::string::npos);
  limits = Limits();
  limits.max_response_bytes = cost.response_bytes / 2;
  EXPECT_NE(Refusal(cost, limits).find("--max-response-bytes"), std::string::npos);
  limits = Limits();
  limits.max_request_working_bytes = cost.working_bytes / 2;
  EXPECT_NE(Refusal(cost, limits).find("--max-request-memory-bytes"), std::string::npos);
  // 0 is no cap.
  limits = {.max_request_cpu_s = 0, .max_request_working_bytes = 0, .max_response_bytes = 0};
  EXPECT_EQ(Refusal(EstimateCost(Simulate(R"({"monteCarloRuns":100000})")), limits), "");
}

TEST(RequestCost, GrowsWithEveryFactorOfTheWork) {
  const v1::SimulateRequest base = PaperScenario(10);
  const RequestCost cost = EstimateCost(base);
  EXPECT_GT(cost.cpu_s, 0.0);
  EXPECT_GT(cost.response_bytes, 0);
  EXPECT_EQ(cost.work_items, 10 * 4 * 1000 * 20);

  v1::SimulateRequest more = base;
  more.set_monte_carlo_runs(100);  // beside run 0's fixed part (it is returned in full)
  EXPECT_GT(EstimateCost(more).cpu_s, 5 * cost.cpu_s);
  more = base;
  more.set_random_targets(8);
  EXPECT_GT(EstimateCost(more).cpu_s, 1.9 * cost.cpu_s);
  EXPECT_GT(EstimateCost(more).response_bytes, cost.response_bytes);
  more = base;
  more.set_rate_hz(20);
  EXPECT_GT(EstimateCost(more).working_bytes, 1.9 * cost.working_bytes);
  more = base;
  more.set_include_tracks(false);
  EXPECT_LT(EstimateCost(more).response_bytes, cost.response_bytes / 2);
  more = base;
  more.set_smoother(v1::RTS_SMOOTHER);  // refits the smoothed prefix at every report time
  EXPECT_GT(EstimateCost(more).cpu_s, 2 * cost.cpu_s);
  more = base;
  more.mutable_fit()->set_loss(v1::HUBER);  // walks the samples in every evaluation
  EXPECT_GT(EstimateCost(more).cpu_s, 2 * cost.cpu_s);

  // A Fit: the extended model's per-sample evaluations against the paper's one pass.
  v1::FitOptions robust;
  robust.set_loss(v1::CAUCHY);
  EXPECT_GT(EstimateFitCost(1e5, robust, false).cpu_s,
            10 * EstimateFitCost(1e5, v1::FitOptions(), false).cpu_s);
  EXPECT_GT(EstimateFitCost(1e5, v1::FitOptions(), true).response_bytes,
            EstimateFitCost(1e5, v1::FitOptions(), false).response_bytes + 1e5 * 3 * 8);
}

// The reported uncertainty's work (fit.h "Uncertainty"): none for the default (undeclared)
// smoothed tracks, a pass for raw plots, the propagation through a declared smoother; the RTS
// one holds memory per sample of its track, so a long declared RTS track meets the memory cap.
TEST(RequestCost, TheUncertaintysWorkIsCounted) {
  v1::FitOptions raw, forward, rts;
  raw.set_input(v1::RAW);
  forward.set_tracks_smoothed_by(v1::SMOOTHER_FORWARD_FILTER);
  forward.mutable_noise()->set_sigma_range_m(50);
  forward.mutable_noise()->set_sigma_sin_phi_b(0.002);
  forward.mutable_noise()->set_sigma_sin_phi_h(0.002);
  rts = forward;
  rts.set_tracks_smoothed_by(v1::SMOOTHER_RTS);
  const RequestCost undeclared = EstimateFitCost(1e5, v1::FitOptions(), false);
  EXPECT_GT(EstimateFitCost(1e5, raw, false).cpu_s, undeclared.cpu_s);
  EXPECT_GT(EstimateFitCost(1e5, forward, false).cpu_s, 2 * undeclared.cpu_s);
  EXPECT_GT(EstimateFitCost(1e5, rts, false).cpu_s, 2 * EstimateFitCost(1e5, forward, false).cpu_s);
  EXPECT_EQ(Refusal(EstimateFitCost(1e6, forward, false)), "");
  const std::string memory = Refusal(EstimateFitCost(1e6, rts, false, 1e6));
  EXPECT_NE(memory.find("--max-request-memory-bytes"), std::string::npos) << memory;
  // Spread over 100 tracks, the same samples fit.
  EXPECT_EQ(Refusal(EstimateFitCost(1e6, rts, false, 1e4)).find("memory"), std::string::npos);

  // Simulate's RTS runs keep the smoother's linearisation of each target's pass.
  v1::SimulateRequest smoothed = PaperScenario(10);
  const RequestCost filtered = EstimateCost(smoothed);
  smoothed.set_smoother(v1::RTS_SMOOTHER);
  EXPECT_GT(EstimateCost(smoothed).working_bytes, filtered.working_bytes);
}

}  // namespace
}  // namespace radalign::api
