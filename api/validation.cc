#include "api/validation.h"

#include <google/protobuf/unknown_field_set.h>

#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <string_view>
#include <utility>

#include "api/convert.h"
#include "radalign/core/frames.h"
#include "radalign/core/status.h"

namespace radalign::api {
namespace {

using internal::FromCore;
using internal::Num;
using internal::Settings;
using internal::SimulateSettings;
using internal::ToCore;

// The Kalman filter starts from two-point differencing (tracker.h), so a target needs two samples:
// core's contract, not a setting of the API, hence not in Limits.
constexpr double kMinSamplesPerTarget = 2;

#define RADALIGN_RETURN_IF_ERROR(expr)       \
  do {                                       \
    if (auto error_ = (expr)) return error_; \
  } while (false)

using MaybeError = std::optional<Error>;

std::string Indexed(std::string_view path, std::size_t index) {
  return std::string(path) + "[" + std::to_string(index) + "]";
}

std::string Field(std::string_view parent, std::string_view name) {
  return parent.empty() ? std::string(name) : std::string(parent) + "." + std::string(name);
}

Error Invalid(std::string_view path, std::string_view reason) {
  return InvalidArgument(std::string(path) + ": " + std::string(reason));
}

std::string_view WireTypeName(google::protobuf::UnknownField::Type type) {
  using google::protobuf::UnknownField;
  switch (type) {
    case UnknownField::TYPE_VARINT:
      return "varint";
    case UnknownField::TYPE_FIXED32:
      return "fixed32";
    case UnknownField::TYPE_FIXED64:
      return "fixed64";
    case UnknownField::TYPE_LENGTH_DELIMITED:
      return "length-delimited";
    case UnknownField::TYPE_GROUP:
      return "group";
  }
  return "unknown";
}

// Binary protobuf keeps a field number that the schema does not have, or a field sent with
// another wire type than its type's, as an unknown field and parses on; the JSON codec refuses an
// unknown field. Refused here too, so that both transports read one request alike and no field
// a client sent is dropped unseen. The first one in `message` or inside it, as (its path below
// `message`, the reason): the path is built on the way out, so that a request without one (a
// million tracks, say) builds no strings.
std::optional<std::pair<std::string, std::string>> FindUnknownField(
    const google::protobuf::Message& message) {
  const google::protobuf::Reflection& reflection = *message.GetReflection();
  const google::protobuf::Descriptor& descriptor = *message.GetDescriptor();
  const google::protobuf::UnknownFieldSet& unknown = reflection.GetUnknownFields(message);
  if (!unknown.empty()) {
    const google::protobuf::UnknownField& first = unknown.field(0);
    const std::string wire_type(WireTypeName(first.type()));
    if (const auto* field = descriptor.FindFieldByNumber(first.number())) {
      return std::pair(field->name(), "wire type " + wire_type +
                                          " does not match the field's type (" +
                                          field->type_name() + ")");
    }
    return std::pair("#" + std::to_string(first.number()),
                     "unknown field (binary protobuf, wire type " + wire_type + ")");
  }
  for (int f = 0; f < descriptor.field_count(); ++f) {
    const google::protobuf::FieldDescriptor* field = descriptor.field(f);
    if (field->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE) continue;
    if (!field->is_repeated()) {
      if (!reflection.HasField(message, field)) continue;
      if (auto found = FindUnknownField(reflection.GetMessage(message, field))) {
        return std::pair(Field(field->name(), found->first), std::move(found->second));
      }
      continue;
    }
    for (int i = 0; i < reflection.FieldSize(message, field); ++i) {
      if (auto found = FindUnknownField(reflection.GetRepeatedMessage(message, field, i))) {
        return std::pair(Field(Indexed(field->name(), static_cast<std::size_t>(i)), found->first),
                         std::move(found->second));
      }
    }
  }
  return std::nullopt;
}

MaybeError CheckNoUnknownFields(const google::protobuf::Message& message) {
  if (auto found = FindUnknownField(message)) return Invalid(found->first, found->second);
  return std::nullopt;
}

MaybeError CheckFinite(std::string_view path, double value) {
  if (std::isfinite(value)) return std::nullopt;
  return Invalid(path, "must be finite, got " + Num(value));
}

// Zero selects the documented default, so only negative and non-finite values are refused.
MaybeError CheckNonNegative(std::string_view path, double value) {
  RADALIGN_RETURN_IF_ERROR(CheckFinite(path, value));
  if (value < 0.0) return Invalid(path, "must be >= 0, got " + Num(value));
  return std::nullopt;
}

MaybeError CheckPositive(std::string_view path, double value) {
  RADALIGN_RETURN_IF_ERROR(CheckFinite(path, value));
  if (value <= 0.0) return Invalid(path, "must be > 0, got " + Num(value));
  return std::nullopt;
}

MaybeError CheckOrientation(std::string_view path, const v1::Orientation& o) {
  RADALIGN_RETURN_IF_ERROR(CheckFinite(Field(path, "epsilon_rad"), o.epsilon_rad()));
  RADALIGN_RETURN_IF_ERROR(CheckFinite(Field(path, "tau_rad"), o.tau_rad()));
  RADALIGN_RETURN_IF_ERROR(CheckFinite(Field(path, "beta_a_rad"), o.beta_a_rad()));
  return CheckFinite(Field(path, "epsilon_a_rad"), o.epsilon_a_rad());
}

MaybeError CheckBias(std::string_view path, const v1::Bias& b) {
  RADALIGN_RETURN_IF_ERROR(CheckFinite(Field(path, "epsilon_rad"), b.epsilon_rad()));
  RADALIGN_RETURN_IF_ERROR(CheckFinite(Field(path, "tau_rad"), b.tau_rad()));
  return CheckFinite(Field(path, "beta_a_rad"), b.beta_a_rad());
}

MaybeError CheckSiteVector(std::string_view path, const v1::SiteVector& v) {
  RADALIGN_RETURN_IF_ERROR(CheckFinite(Field(path, "north"), v.north()));
  RADALIGN_RETURN_IF_ERROR(CheckFinite(Field(path, "up"), v.up()));
  return CheckFinite(Field(path, "east"), v.east());
}

MaybeError CheckNoise(std::string_view path, const v1::NoiseModel& noise) {
  RADALIGN_RETURN_IF_ERROR(CheckPositive(Field(path, "sigma_range_m"), noise.sigma_range_m()));
  RADALIGN_RETURN_IF_ERROR(CheckPositive(Field(path, "sigma_sin_phi_b"), noise.sigma_sin_phi_b()));
  return CheckPositive(Field(path, "sigma_sin_phi_h"), noise.sigma_sin_phi_h());
}

// Known values, each at most once; whether the set is observable is core's call (it needs the
// data).
MaybeError CheckParameters(std::string_view path,
                           const google::protobuf::RepeatedField<int>& parameters) {
  constexpr int kNotSeen = -1;
  std::array<int, v1::Parameter_ARRAYSIZE> first_at;
  first_at.fill(kNotSeen);
  for (int i = 0; i < parameters.size(); ++i) {
    const int p = parameters.Get(i);
    const std::string item = Indexed(path, static_cast<std::size_t>(i));
    if (!v1::Parameter_IsValid(p)) return Invalid(item, "unknown value " + std::to_string(p));
    if (p == v1::PARAMETER_UNSPECIFIED)
      return Invalid(item, "PARAMETER_UNSPECIFIED is not a parameter");
    if (first_at[p] != kNotSeen) {
      return Invalid(item, v1::Parameter_Name(p) + " repeated (first at " +
                               Indexed(path, static_cast<std::size_t>(first_at[p])) + ")");
    }
    first_at[p] = i;
  }
  return std::nullopt;
}

// tracks_smoothed_by says how SMOOTHED tracks were made, and process_noise_m2_per_s3 is that
// smoother's q: neither means anything without the other's context.
MaybeError CheckDeclaredSmoother(std::string_view path, const v1::FitOptions& o) {
  const std::string smoother_path = Field(path, "tracks_smoothed_by");
  if (!v1::TracksSmoothedBy_IsValid(o.tracks_smoothed_by())) {
    return Invalid(smoother_path, "unknown value " + std::to_string(o.tracks_smoothed_by()));
  }
  if (o.input() == v1::RAW && o.tracks_smoothed_by() != v1::SMOOTHER_UNKNOWN) {
    return Invalid(smoother_path, "raw plots (" + Field(path, "input") +
                                      " RAW) are not smoothed; leave it unset, or send the "
                                      "smoothed tracks with input SMOOTHED");
  }
  const std::string q_path = Field(path, "process_noise_m2_per_s3");
  RADALIGN_RETURN_IF_ERROR(CheckNonNegative(q_path, o.process_noise_m2_per_s3()));
  if (o.process_noise_m2_per_s3() != 0.0 && o.tracks_smoothed_by() == v1::SMOOTHER_UNKNOWN) {
    return Invalid(q_path, "is the declared smoother's q; set it only with " + smoother_path);
  }
  return std::nullopt;
}

MaybeError CheckFitOptions(std::string_view path, const v1::FitOptions& o, const Limits& limits) {
  // Proto3 enums are open: an unknown number survives parsing and must be refused here.
  if (!v1::Solver_IsValid(o.solver())) {
    return Invalid(Field(path, "solver"), "unknown value " + std::to_string(o.solver()));
  }
  RADALIGN_RETURN_IF_ERROR(CheckNonNegative(Field(path, "initial_step_rad"), o.initial_step_rad()));
  RADALIGN_RETURN_IF_ERROR(CheckNonNegative(Field(path, "x_tolerance_rad"), o.x_tolerance_rad()));
  if (o.max_evaluations() > limits.max_fit_evaluations) {
    return ResourceExhausted(Field(path, "max_evaluations") + ": " +
                             std::to_string(o.max_evaluations()) + " is over the limit of " +
                             std::to_string(limits.max_fit_evaluations));
  }
  if (!v1::TrackInput_IsValid(o.input())) {
    return Invalid(Field(path, "input"), "unknown value " + std::to_string(o.input()));
  }
  RADALIGN_RETURN_IF_ERROR(CheckParameters(Field(path, "parameters"), o.parameters()));
  if (!v1::Loss_IsValid(o.loss())) {
    return Invalid(Field(path, "loss"), "unknown value " + std::to_string(o.loss()));
  }
  const std::string scale_path = Field(path, "loss_scale");
  RADALIGN_RETURN_IF_ERROR(CheckFinite(scale_path, o.loss_scale()));
  if (o.loss() == v1::SQUARED && o.loss_scale() != 0.0) {
    return Invalid(scale_path, "must be 0 (unset) with loss SQUARED, got " + Num(o.loss_scale()) +
                                   "; the scale belongs to HUBER and CAUCHY");
  }
  // Zero with a robust loss is the documented default: a scale picked from the data.
  if (o.loss_scale() < 0.0) {
    return Invalid(scale_path, "must be > 0, or 0 (unset) for a scale picked from the data, got " +
                                   Num(o.loss_scale()));
  }
  if (o.has_noise()) RADALIGN_RETURN_IF_ERROR(CheckNoise(Field(path, "noise"), o.noise()));
  RADALIGN_RETURN_IF_ERROR(CheckDeclaredSmoother(path, o));
  // The extended solvers scale their own steps; these two are in radians of the paper's angles.
  if (!ToCore(o).IsPaperModel()) {
    for (const auto& [name, value] :
         {std::pair<std::string_view, double>{"initial_step_rad", o.initial_step_rad()},
          {"x_tolerance_rad", o.x_tolerance_rad()}}) {
      if (value != 0.0) {
        return Invalid(Field(path, name),
                       "steers the paper's Nelder-Mead only (EPSILON, TAU, BETA_A, squared loss, "
                       "no noise); the extended solvers scale their own steps");
      }
    }
  }
  return std::nullopt;
}

MaybeError CheckTrackShape(std::size_t index, const v1::Track& track) {
  const std::string base = Indexed("tracks", index);
  const int n = track.time_s_size();
  if (n == 0) return Invalid(Field(base, "time_s"), "empty; a track needs at least one sample");
  const std::pair<std::string_view, int> columns[] = {
      {"range_m", track.range_m_size()},     {"sin_phi_b", track.sin_phi_b_size()},
      {"sin_phi_h", track.sin_phi_h_size()}, {"ref_north_m", track.ref_north_m_size()},
      {"ref_up_m", track.ref_up_m_size()},   {"ref_east_m", track.ref_east_m_size()},
  };
  for (const auto& [name, size] : columns) {
    if (size != n) {
      return Invalid(Field(base, name), "length " + std::to_string(size) + ", expected " +
                                            std::to_string(n) + " (time_s)");
    }
  }
  return std::nullopt;
}

MaybeError CheckSine(const std::string& path, double value) {
  RADALIGN_RETURN_IF_ERROR(CheckFinite(path, value));
  if (std::abs(value) > 1.0) return Invalid(path, "|value| > 1");
  return std::nullopt;
}

// Every check of CheckTrackValues on sample k, without building a field path (a few allocations a
// column, ~0.6 us a sample: ten times the fit's own cost per sample).
// Time k finite and not before time k - 1.
bool TimeValid(const v1::Track& track, int k) {
  const double t = track.time_s(k);
  return std::isfinite(t) & (k == 0 || t >= track.time_s(k - 1));
}

bool SampleValid(const v1::Track& track, int k) {
  // u^2 + v^2 <= 1 implies |u|, |v| <= 1.
  return TimeValid(track, k) &&
         core::IsValidBiconic({track.range_m(k), track.sin_phi_b(k), track.sin_phi_h(k)}) &&
         std::isfinite(track.ref_north_m(k)) && std::isfinite(track.ref_up_m(k)) &&
         std::isfinite(track.ref_east_m(k));
}

// Sample k of a track: the first value that breaks the schema's rules, named by its field path.
MaybeError CheckSampleValues(std::size_t index, const v1::Track& track, int k) {
  const std::string base = Indexed("tracks", index);
  const auto path = [&base](std::string_view column, int k) {
    return Indexed(Field(base, column), static_cast<std::size_t>(k));
  };
  RADALIGN_RETURN_IF_ERROR(CheckFinite(path("time_s", k), track.time_s(k)));
  if (k > 0 && track.time_s(k) < track.time_s(k - 1)) {
    return Invalid(path("time_s", k), "decreases: " + Num(track.time_s(k)) + " < " +
                                          Num(track.time_s(k - 1)) + "; times must not decrease");
  }
  RADALIGN_RETURN_IF_ERROR(CheckPositive(path("range_m", k), track.range_m(k)));
  RADALIGN_RETURN_IF_ERROR(CheckSine(path("sin_phi_b", k), track.sin_phi_b(k)));
  RADALIGN_RETURN_IF_ERROR(CheckSine(path("sin_phi_h", k), track.sin_phi_h(k)));
  const double u = track.sin_phi_b(k);
  const double v = track.sin_phi_h(k);
  if (u * u + v * v > 1.0) {
    return Invalid(path("sin_phi_h", k), "sin_phi_b^2 + sin_phi_h^2 = " + Num(u * u + v * v) +
                                             " > 1 (outside the biconic domain)");
  }
  RADALIGN_RETURN_IF_ERROR(CheckFinite(path("ref_north_m", k), track.ref_north_m(k)));
  RADALIGN_RETURN_IF_ERROR(CheckFinite(path("ref_up_m", k), track.ref_up_m(k)));
  RADALIGN_RETURN_IF_ERROR(CheckFinite(path("ref_east_m", k), track.ref_east_m(k)));
  return std::nullopt;
}

// Sample by sample, so the first bad sample is the one reported. The paths are built only for a
// sample that fails SampleValid.
MaybeError CheckTrackValues(std::size_t index, const v1::Track& track) {
  for (int k = 0; k < track.time_s_size(); ++k) {
    if (SampleValid(track, k)) continue;
    RADALIGN_RETURN_IF_ERROR(CheckSampleValues(index, track, k));
  }
  return std::nullopt;
}

// The targets, explicit or random, and their number.
MaybeError CheckSimulateTargets(const v1::SimulateRequest& request, const Limits& limits) {
  if (static_cast<std::uint64_t>(request.targets_size()) > limits.max_simulate_targets) {
    return ResourceExhausted("targets: " + std::to_string(request.targets_size()) +
                             " targets, over the limit of " +
                             std::to_string(limits.max_simulate_targets));
  }
  for (int i = 0; i < request.targets_size(); ++i) {
    const std::string base = Indexed("targets", static_cast<std::size_t>(i));
    RADALIGN_RETURN_IF_ERROR(
        CheckSiteVector(Field(base, "position_m"), request.targets(i).position_m()));
    RADALIGN_RETURN_IF_ERROR(
        CheckSiteVector(Field(base, "velocity_mps"), request.targets(i).velocity_mps()));
  }
  if (request.targets_size() > 0 && request.random_targets() > 0) {
    return Invalid("random_targets", "must be 0 (unset) when targets are given");
  }
  if (request.random_targets() > limits.max_simulate_targets) {
    return ResourceExhausted("random_targets: " + std::to_string(request.random_targets()) +
                             " is over the limit of " +
                             std::to_string(limits.max_simulate_targets));
  }
  return std::nullopt;
}

// duration_s and rate_hz, and the samples per target and per run that they give.
MaybeError CheckSimulateSampling(const v1::SimulateRequest& request,
                                 const SimulateSettings& settings, const Limits& limits) {
  RADALIGN_RETURN_IF_ERROR(CheckNonNegative("duration_s", request.duration_s()));
  RADALIGN_RETURN_IF_ERROR(CheckNonNegative("rate_hz", request.rate_hz()));
  // In double: the product of two large finite values must not overflow an integer.
  const double samples_per_target = std::round(settings.duration_s * settings.rate_hz);
  if (samples_per_target > static_cast<double>(limits.max_samples_per_target)) {
    return ResourceExhausted("duration_s: " + Num(settings.duration_s) + " s at " +
                             Num(settings.rate_hz) + " Hz gives " + Num(samples_per_target) +
                             " samples per target, over the limit of " +
                             std::to_string(limits.max_samples_per_target));
  }
  if (samples_per_target < kMinSamplesPerTarget) {
    return Invalid("duration_s", Num(settings.duration_s) + " s at " + Num(settings.rate_hz) +
                                     " Hz gives " + Num(samples_per_target) +
                                     " samples per target; the tracker needs at least " +
                                     Num(kMinSamplesPerTarget));
  }
  const double samples_per_run = samples_per_target * settings.target_count;
  if (samples_per_run > static_cast<double>(limits.max_samples_per_run)) {
    return ResourceExhausted("duration_s: " + Num(samples_per_target) + " samples per target for " +
                             std::to_string(settings.target_count) + " targets gives " +
                             Num(samples_per_run) + " samples per run, over the limit of " +
                             std::to_string(limits.max_samples_per_run));
  }
  return std::nullopt;
}

// The injected truth beyond the three angles: sensor biases and outliers.
MaybeError CheckInjectedTruth(const v1::SimulateRequest& request) {
  RADALIGN_RETURN_IF_ERROR(
      CheckFinite("true_bias_epsilon_a_rad", request.true_bias_epsilon_a_rad()));
  RADALIGN_RETURN_IF_ERROR(CheckFinite("true_range_bias_m", request.true_range_bias_m()));
  RADALIGN_RETURN_IF_ERROR(CheckFinite("true_range_gain", request.true_range_gain()));
  if (!(request.true_range_gain() > -1.0)) {
    return Invalid("true_range_gain", "must be > -1 (the range reads (1 + k) R + dR), got " +
                                          Num(request.true_range_gain()));
  }
  RADALIGN_RETURN_IF_ERROR(CheckFinite("true_time_bias_s", request.true_time_bias_s()));
  RADALIGN_RETURN_IF_ERROR(CheckSiteVector("true_site_offset_m", request.true_site_offset_m()));
  RADALIGN_RETURN_IF_ERROR(CheckFinite("outlier_fraction", request.outlier_fraction()));
  if (!(request.outlier_fraction() >= 0.0 && request.outlier_fraction() < 1.0)) {
    return Invalid("outlier_fraction",
                   "must lie in [0, 1), got " + Num(request.outlier_fraction()));
  }
  return CheckNonNegative("outlier_scale_m", request.outlier_scale_m());
}

// Increasing, positive and within the simulation.
MaybeError CheckReportTimes(const v1::SimulateRequest& request, const SimulateSettings& settings,
                            const Limits& limits) {
  if (request.report_times_s_size() > limits.max_report_times) {
    return ResourceExhausted("report_times_s: " + std::to_string(request.report_times_s_size()) +
                             " entries, over the limit of " +
                             std::to_string(limits.max_report_times));
  }
  for (int i = 0; i < request.report_times_s_size(); ++i) {
    const std::string path = Indexed("report_times_s", static_cast<std::size_t>(i));
    const double t = request.report_times_s(i);
    RADALIGN_RETURN_IF_ERROR(CheckPositive(path, t));
    if (t > settings.duration_s) {
      return Invalid(path, Num(t) + " is after the end of the simulation (duration_s " +
                               Num(settings.duration_s) + ")");
    }
    if (i > 0 && t <= request.report_times_s(i - 1)) {
      return Invalid(path, Num(t) + " is not after report_times_s[" + std::to_string(i - 1) +
                               "] = " + Num(request.report_times_s(i - 1)) +
                               "; times must increase");
    }
  }
  return std::nullopt;
}

}  // namespace

// A core error about the request's samples: core gives the location, and the schema's path is
// named here (a bad value by that sample's own check, so its message is the validation's).
Error internal::NameSampleError(const core::Status& status, const v1::FitRequest& request) {
  const std::optional<core::SampleLocation>& at = status.location();
  if (!at || at->track >= static_cast<std::size_t>(request.tracks_size())) return FromCore(status);
  const v1::Track& track = request.tracks(static_cast<int>(at->track));
  const std::string base = Indexed("tracks", at->track);
  if (at->field == core::SampleField::kLengths) {
    return FromCore({status.code(), base + ": " + status.message()});
  }
  if (at->field == core::SampleField::kTime) {
    const std::string path =
        at->sample ? Indexed(Field(base, "time_s"), *at->sample) : Field(base, "time_s");
    return FromCore({status.code(), path + ": " + status.message()});
  }
  if (at->sample && *at->sample < static_cast<std::size_t>(track.time_s_size())) {
    if (auto error = CheckSampleValues(at->track, track, static_cast<int>(*at->sample))) {
      return *std::move(error);
    }
  }
  return FromCore(status);
}

// Fixed notation in the range people read without exponents (plain shortest would print 600000
// as "6e+05").
std::string internal::Num(double value) {
  char buffer[400];
  const double magnitude = std::abs(value);
  const bool fixed = magnitude == 0.0 || (magnitude >= 1e-4 && magnitude < 1e15);
  const auto [end, ec] =
      fixed ? std::to_chars(buffer, buffer + sizeof buffer, value, std::chars_format::fixed)
            : std::to_chars(buffer, buffer + sizeof buffer, value);
  return ec == std::errc() ? std::string(buffer, end) : std::to_string(value);
}

MaybeError internal::CheckFitRequestShape(const v1::FitRequest& request, const Limits& limits) {
  RADALIGN_RETURN_IF_ERROR(CheckNoUnknownFields(request));
  RADALIGN_RETURN_IF_ERROR(CheckOrientation("nominal", request.nominal()));
  RADALIGN_RETURN_IF_ERROR(CheckFitOptions("options", request.options(), limits));
  if (request.tracks_size() == 0) return Invalid("tracks", "at least one track is required");
  // Shapes and the size limit first: they are cheap, and a request over the limit is not walked.
  std::int64_t total_samples = 0;
  for (int i = 0; i < request.tracks_size(); ++i) {
    RADALIGN_RETURN_IF_ERROR(CheckTrackShape(static_cast<std::size_t>(i), request.tracks(i)));
    total_samples += request.tracks(i).time_s_size();
  }
  if (total_samples > limits.max_fit_samples) {
    return ResourceExhausted("tracks: " + std::to_string(total_samples) +
                             " samples in total, over the limit of " +
                             std::to_string(limits.max_fit_samples));
  }
  return std::nullopt;
}

MaybeError internal::CheckFitRequestValues(const v1::FitRequest& request) {
  for (int i = 0; i < request.tracks_size(); ++i) {
    RADALIGN_RETURN_IF_ERROR(CheckTrackValues(static_cast<std::size_t>(i), request.tracks(i)));
  }
  return std::nullopt;
}

bool internal::TimesValid(const v1::FitRequest& request) {
  for (const v1::Track& track : request.tracks()) {
    bool valid = true;
    for (int k = 0; k < track.time_s_size(); ++k) valid &= TimeValid(track, k);
    if (!valid) return false;
  }
  return true;
}

std::optional<Error> ValidateFitRequest(const v1::FitRequest& request, const Limits& limits) {
  RADALIGN_RETURN_IF_ERROR(internal::CheckFitRequestShape(request, limits));
  return internal::CheckFitRequestValues(request);
}

std::optional<Error> ValidateSimulateRequest(const v1::SimulateRequest& request,
                                             const Limits& limits) {
  RADALIGN_RETURN_IF_ERROR(CheckNoUnknownFields(request));
  RADALIGN_RETURN_IF_ERROR(CheckOrientation("nominal", request.nominal()));
  RADALIGN_RETURN_IF_ERROR(CheckBias("true_bias", request.true_bias()));
  RADALIGN_RETURN_IF_ERROR(CheckSimulateTargets(request, limits));
  const SimulateSettings settings = Settings(request);
  RADALIGN_RETURN_IF_ERROR(CheckSimulateSampling(request, settings, limits));
  if (request.has_noise()) RADALIGN_RETURN_IF_ERROR(CheckNoise("noise", request.noise()));
  RADALIGN_RETURN_IF_ERROR(CheckInjectedTruth(request));
  if (request.monte_carlo_runs() > limits.max_simulate_runs) {
    return ResourceExhausted("monte_carlo_runs: " + std::to_string(request.monte_carlo_runs()) +
                             " is over the limit of " + std::to_string(limits.max_simulate_runs));
  }
  RADALIGN_RETURN_IF_ERROR(CheckReportTimes(request, settings, limits));
  // Simulate's tracks come from its own smoother, and its fit_request declares it.
  if (request.fit().tracks_smoothed_by() != v1::SMOOTHER_UNKNOWN) {
    return Invalid("fit.tracks_smoothed_by",
                   "Simulate smooths its tracks itself (smoother); leave it unset");
  }
  if (request.fit().process_noise_m2_per_s3() != 0.0) {
    return Invalid("fit.process_noise_m2_per_s3",
                   "Simulate's tracker q is process_noise_m2_per_s3; leave it unset");
  }
  RADALIGN_RETURN_IF_ERROR(CheckFitOptions("fit", request.fit(), limits));
  if (!v1::Smoother_IsValid(request.smoother())) {
    return Invalid("smoother", "unknown value " + std::to_string(request.smoother()));
  }
  return CheckNonNegative("process_noise_m2_per_s3", request.process_noise_m2_per_s3());
}

}  // namespace radalign::api
