// The orchestration of the API: validate (validation.h) -> convert (convert.h) -> core -> convert.
#include "api/alignment_api.h"

#include <exception>
#include <new>
#include <string>
#include <utility>
#include <vector>

#include "api/convert.h"
#include "api/validation.h"
#include "radalign/core/fit.h"
#include "radalign/core/frames.h"
#include "radalign/core/monte_carlo.h"
#include "radalign/core/scenario.h"

namespace radalign::api {
namespace {

using internal::CheckFitRequestShape;
using internal::CheckFitRequestValues;
using internal::ColumnsOf;
using internal::FromCore;
using internal::NameSampleError;
using internal::Num;
using internal::Settings;
using internal::SimulateSettings;
using internal::TimesValid;
using internal::ToCore;
using internal::ToCoreMonteCarlo;
using internal::ToCoreScenario;
using internal::ToProto;

// Core reports errors as values; this only guards the boundary against allocation failures and
// defects, so that no exception reaches a transport.
template <class F>
auto Guarded(F&& body) -> decltype(body()) {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    return ResourceExhausted("out of memory");
  } catch (const std::exception& e) {
    return Error{ErrorCode::kInternal, std::string("internal error: ") + e.what()};
  }
}

// The extended model takes core's copy of the samples, checked in full first.
Result<v1::FitResponse> FitExtendedModel(const v1::FitRequest& request,
                                         const core::FitOptions& options) {
  if (auto error = CheckFitRequestValues(request)) return *std::move(error);
  std::vector<core::FitTrack> tracks;
  tracks.reserve(request.tracks_size());
  for (const auto& track : request.tracks()) tracks.push_back(ToCore(track));
  auto summary = core::Fit(ToCore(request.nominal()), tracks, options);
  if (!summary.ok()) return NameSampleError(summary.status(), request);
  return ToProto(*summary, tracks, request.options());
}

// The paper's model reads the columns in place, no copy of the samples, and checks each sample's
// domain in the same pass; core gives a bad sample's location, and that sample alone is checked
// again for the field path. A request with a bad sample gets the same error as from
// ValidateFitRequest.
Result<v1::FitResponse> FitPaperModel(const v1::FitRequest& request,
                                      const core::FitOptions& options) {
  if (!TimesValid(request)) {
    if (auto error = CheckFitRequestValues(request)) return *std::move(error);
  }
  std::vector<core::FitTrackColumns> tracks;
  tracks.reserve(request.tracks_size());
  for (const auto& track : request.tracks()) tracks.push_back(ColumnsOf(track));
  auto summary = core::Fit(ToCore(request.nominal()), tracks, options);
  if (!summary.ok()) return NameSampleError(summary.status(), request);
  return ToProto(*summary, {}, request.options());
}

// Draws the random targets unless the request gives them; kFailedPrecondition when too few stay
// in the field of view.
std::optional<Error> DrawTargetsIfRandom(const v1::SimulateRequest& request,
                                         const SimulateSettings& settings,
                                         core::Scenario& scenario) {
  if (request.targets_size() > 0) return std::nullopt;
  scenario.targets = core::DrawTargets(static_cast<int>(settings.target_count), scenario.nominal,
                                       settings.duration_s, request.seed());
  if (scenario.targets.size() < settings.target_count) {
    return Error{ErrorCode::kFailedPrecondition,
                 "random_targets: only " + std::to_string(scenario.targets.size()) + " of " +
                     std::to_string(settings.target_count) +
                     " random targets stay in the field of view for duration_s = " +
                     Num(settings.duration_s) + " s; shorten it or give the targets"};
  }
  return std::nullopt;
}

}  // namespace

Result<v1::FitResponse> Fit(const v1::FitRequest& request, const Limits& limits,
                            const FitControl& control) {
  if (auto error = CheckFitRequestShape(request, limits)) return *std::move(error);
  return Guarded([&]() -> Result<v1::FitResponse> {
    core::FitOptions options = ToCore(request.options(), request.include_residuals());
    options.stop_requested = control.stop_requested;
    return options.ReportsExtended() ? FitExtendedModel(request, options)
                                     : FitPaperModel(request, options);
  });
}

Result<v1::SimulateResponse> Simulate(const v1::SimulateRequest& request,
                                      const SimulateControl& control, const Limits& limits) {
  if (auto error = ValidateSimulateRequest(request, limits)) return *std::move(error);
  return Guarded([&]() -> Result<v1::SimulateResponse> {
    const SimulateSettings settings = Settings(request);
    core::Scenario scenario = ToCoreScenario(request, settings);
    if (auto error = DrawTargetsIfRandom(request, settings, scenario)) return *std::move(error);
    core::MonteCarloOptions options = ToCoreMonteCarlo(request, settings);
    options.threads = control.threads;
    options.cancel = control.cancel;
    options.progress = control.progress;
    auto result = core::RunMonteCarlo(scenario, options);
    if (!result.ok()) return FromCore(result.status());
    return ToProto(request, settings, scenario, *result);
  });
}

v1::SimulateRequest PaperScenario(std::uint32_t runs) {
  v1::SimulateRequest r;
  r.mutable_nominal()->set_epsilon_rad(0.0);
  r.mutable_nominal()->set_tau_rad(0.0);
  r.mutable_nominal()->set_beta_a_rad(30.0 * core::kRadPerDeg);
  r.mutable_nominal()->set_epsilon_a_rad(15.0 * core::kRadPerDeg);
  r.mutable_true_bias()->set_epsilon_rad(100.152 / core::kArcsecPerRad);
  r.mutable_true_bias()->set_tau_rad(-50.565 / core::kArcsecPerRad);
  r.mutable_true_bias()->set_beta_a_rad(-415.685 / core::kArcsecPerRad);
  r.set_random_targets(4);
  r.set_duration_s(100.0);
  r.set_rate_hz(10.0);
  r.mutable_noise()->set_sigma_range_m(50.0);
  r.mutable_noise()->set_sigma_sin_phi_b(0.002);
  r.mutable_noise()->set_sigma_sin_phi_h(0.002);
  r.set_seed(1);
  r.set_monte_carlo_runs(runs);
  for (int t_s = 5; t_s <= 100; t_s += 5) r.add_report_times_s(t_s);
  r.set_include_tracks(true);
  r.mutable_fit()->set_solver(v1::NELDER_MEAD);
  return r;
}

}  // namespace radalign::api
