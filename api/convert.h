// proto <-> core conversions of the API layer (alignment_api.cc): the schema's messages to core's
// types and core's results back to response messages. Internal to radalign::api; every input has
// been validated (validation.h) before it is converted, so nothing here fails.
// Units are the same on both sides: radians, metres, seconds.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "api/error.h"
#include "radalign/core/bias_model.h"
#include "radalign/core/fit.h"
#include "radalign/core/monte_carlo.h"
#include "radalign/core/scenario.h"
#include "radalign/core/status.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api::internal {

// Core's error codes as the API's; kOk and kInternal (a defect) give kInternal.
ErrorCode FromCore(core::StatusCode code);
Error FromCore(const core::Status& status);

core::Orientation ToCore(const v1::Orientation& o);
core::AngleBias ToCore(const v1::Bias& b);
core::Vec3 ToCore(const v1::SiteVector& v);
core::Parameter ToCore(v1::Parameter p);
v1::Parameter ToProto(core::Parameter p);
core::Solver ToCore(v1::Solver s);
core::Loss ToCore(v1::Loss l);
core::MeasurementNoise ToCore(const v1::NoiseModel& n);
// The warning of a response without a stddev (core's UncertaintyMethod::kNone), by what the
// request's options declared: why, and what the caller can add.
std::string_view NoUncertaintyWarning(const v1::FitOptions& o);

// The fit's options; zero fields keep core's defaults, and core decides whether they are the
// paper's model (core::FitOptions::IsPaperModel).
core::FitOptions ToCore(const v1::FitOptions& o, bool include_residuals = false);

// A view of the message's columns; the request outlives it.
core::FitTrackColumns ColumnsOf(const v1::Track& t);
core::FitTrack ToCore(const v1::Track& t);

void ToProto(const core::Orientation& o, v1::Orientation* out);
void ToProto(const core::AngleBias& b, v1::Bias* out);
void ToProto(const core::AngleBias& fractions, v1::AngleFractions* out);
void ToProto(const core::Vec3& v, v1::SiteVector* out);
void ToProto(const core::FitTrack& t, v1::Track* out);
void ToProto(const core::TrackResidual& t, v1::TrackResidual* track);
void ToProto(const core::MeasurementNoise& n, v1::NoiseModel* out);
// `tracks` are the fit's input, for the outliers' target ids and times (the extended report only);
// `options` the request's, for the warning of a response without a stddev.
v1::FitResponse ToProto(const core::FitSummary& s, std::span<const core::FitTrack> tracks,
                        const v1::FitOptions& options);
void ToProto(const core::RmsPoint& p, v1::RmsPoint* point);
void ToProto(const std::string& target_id, const core::TargetSeries& series,
             const core::SmoothedTrack& estimate, v1::SimulatedTrack* out);

// Defaults of SimulateRequest's zero fields, as the schema documents them (alignment.proto): part
// of the request's meaning, so constants here and not deployment settings in Limits.
constexpr std::uint32_t kDefaultRandomTargets = 4;  // random_targets, when no targets are given
constexpr double kDefaultDurationS = 100.0;         // duration_s
constexpr double kDefaultRateHz = 10.0;             // rate_hz
constexpr std::uint32_t kDefaultRuns = 1;           // monte_carlo_runs

// The request with its zero fields replaced by their defaults.
struct SimulateSettings {
  double duration_s = kDefaultDurationS;
  double rate_hz = kDefaultRateHz;
  std::uint32_t target_count = kDefaultRandomTargets;
  std::uint32_t runs = kDefaultRuns;
};
SimulateSettings Settings(const v1::SimulateRequest& r);
// The tracker's q: the request's, or core's default 1e-6 m^2/s^3.
double ProcessNoise(const v1::SimulateRequest& r);

core::TrackSource Source(const v1::SimulateRequest& r);

// The request's scenario with its explicit targets; random targets are drawn by the caller.
core::Scenario ToCoreScenario(const v1::SimulateRequest& request, const SimulateSettings& settings);
// Everything but the caller's control (threads, cancel, progress).
core::MonteCarloOptions ToCoreMonteCarlo(const v1::SimulateRequest& request,
                                         const SimulateSettings& settings);
// The response of a Simulate over `scenario` that gave `result`.
v1::SimulateResponse ToProto(const v1::SimulateRequest& request, const SimulateSettings& settings,
                             const core::Scenario& scenario, const core::MonteCarloResult& result);

}  // namespace radalign::api::internal
