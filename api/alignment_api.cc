#include "api/alignment_api.h"

#include <array>
#include <charconv>
#include <cmath>
#include <exception>
#include <new>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "radalign/core/bias_model.h"
#include "radalign/core/fit.h"
#include "radalign/core/frames.h"
#include "radalign/core/monte_carlo.h"
#include "radalign/core/scenario.h"
#include "radalign/core/status.h"

namespace radalign::api {
namespace {

// Defaults of SimulateRequest's zero fields (alignment.proto comments).
constexpr std::uint32_t kDefaultRandomTargets = 4;
constexpr double kDefaultDurationS = 100.0;
constexpr double kDefaultRateHz = 10.0;
constexpr std::uint32_t kDefaultRuns = 1;
// The Kalman filter starts from two-point differencing, so a target needs two samples.
constexpr double kMinSamplesPerTarget = 2;

#define RADALIGN_RETURN_IF_ERROR(expr)       \
  do {                                       \
    if (auto error_ = (expr)) return error_; \
  } while (false)

using MaybeError = std::optional<Error>;

// The shortest text that reads back as the same double; fixed notation in the range people read
// without exponents (plain shortest would print 600000 as "6e+05").
std::string Num(double value) {
  char buffer[400];
  const double magnitude = std::abs(value);
  const bool fixed = magnitude == 0.0 || (magnitude >= 1e-4 && magnitude < 1e15);
  const auto [end, ec] =
      fixed ? std::to_chars(buffer, buffer + sizeof buffer, value, std::chars_format::fixed)
            : std::to_chars(buffer, buffer + sizeof buffer, value);
  return ec == std::errc() ? std::string(buffer, end) : std::to_string(value);
}

std::string Indexed(std::string_view path, std::size_t index) {
  return std::string(path) + "[" + std::to_string(index) + "]";
}

std::string Field(std::string_view parent, std::string_view name) {
  return parent.empty() ? std::string(name) : std::string(parent) + "." + std::string(name);
}

Error Invalid(std::string_view path, std::string_view reason) {
  return InvalidArgument(std::string(path) + ": " + std::string(reason));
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

// Defined with the conversions below; core decides which options are the paper's.
core::FitOptions ToCore(const v1::FitOptions& o, bool include_residuals = false);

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

// Sample by sample, so the first bad sample is the one reported. The paths are built only for a
// sample that fails SampleValid.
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

MaybeError CheckTrackValues(std::size_t index, const v1::Track& track) {
  for (int k = 0; k < track.time_s_size(); ++k) {
    if (SampleValid(track, k)) continue;
    RADALIGN_RETURN_IF_ERROR(CheckSampleValues(index, track, k));
  }
  return std::nullopt;
}

ErrorCode FromCore(core::StatusCode code) {
  switch (code) {
    case core::StatusCode::kInvalidArgument:
      return ErrorCode::kInvalidArgument;
    case core::StatusCode::kFailedPrecondition:
      return ErrorCode::kFailedPrecondition;
    case core::StatusCode::kCancelled:
      return ErrorCode::kCancelled;
    case core::StatusCode::kOk:  // an error without a code is a defect, not the caller's fault
    case core::StatusCode::kInternal:
      break;
  }
  return ErrorCode::kInternal;
}

Error FromCore(const core::Status& status) { return {FromCore(status.code()), status.message()}; }

// A core error about the request's samples: core gives the location, the schema's path is named
// here (a bad value by the sample's own check, so its message is the validation's).
Error FromCore(const core::Status& status, const v1::FitRequest& request) {
  const std::optional<core::SampleLocation>& at = status.location();
  if (!at || at->track >= static_cast<std::size_t>(request.tracks_size())) return FromCore(status);
  const v1::Track& track = request.tracks(static_cast<int>(at->track));
  const std::string base = Indexed("tracks", at->track);
  if (at->field == core::SampleField::kLengths)
    return FromCore({status.code(), base + ": " + status.message()});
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

// --- proto <-> core -----------------------------------------------------------------------------

core::Orientation ToCore(const v1::Orientation& o) {
  return {.epsilon_rad = o.epsilon_rad(),
          .tau_rad = o.tau_rad(),
          .beta_a_rad = o.beta_a_rad(),
          .epsilon_a_rad = o.epsilon_a_rad()};
}

core::AngleBias ToCore(const v1::Bias& b) {
  return core::AngleBias(b.epsilon_rad(), b.tau_rad(), b.beta_a_rad());
}

core::Vec3 ToCore(const v1::SiteVector& v) { return core::Vec3(v.north(), v.up(), v.east()); }

// The schema's enum numbers are core's Parameter indices plus one (zero is unspecified).
static_assert(v1::EPSILON == core::Index(core::Parameter::kEpsilon) + 1);
static_assert(v1::TAU == core::Index(core::Parameter::kTau) + 1);
static_assert(v1::BETA_A == core::Index(core::Parameter::kBetaA) + 1);
static_assert(v1::EPSILON_A == core::Index(core::Parameter::kEpsilonA) + 1);
static_assert(v1::RANGE_BIAS == core::Index(core::Parameter::kRangeBias) + 1);
static_assert(v1::RANGE_GAIN == core::Index(core::Parameter::kRangeGain) + 1);
static_assert(v1::TIME_BIAS == core::Index(core::Parameter::kTimeBias) + 1);
static_assert(v1::SITE_NORTH == core::Index(core::Parameter::kSiteNorth) + 1);
static_assert(v1::SITE_UP == core::Index(core::Parameter::kSiteUp) + 1);
static_assert(v1::SITE_EAST == core::Index(core::Parameter::kSiteEast) + 1);
static_assert(v1::Parameter_ARRAYSIZE == core::kParameterCount + 1);

core::Parameter ToCore(v1::Parameter p) { return static_cast<core::Parameter>(p - 1); }
v1::Parameter ToProto(core::Parameter p) { return static_cast<v1::Parameter>(core::Index(p) + 1); }

core::Solver ToCore(v1::Solver s) {
  switch (s) {
    case v1::CLOSED_FORM:
      return core::Solver::kClosedForm;
    case v1::LEVENBERG_MARQUARDT:
      return core::Solver::kLevenbergMarquardt;
    default:
      return core::Solver::kNelderMead;
  }
}

core::Loss ToCore(v1::Loss l) {
  switch (l) {
    case v1::HUBER:
      return core::Loss::kHuber;
    case v1::CAUCHY:
      return core::Loss::kCauchy;
    default:
      return core::Loss::kSquared;
  }
}

core::MeasurementNoise ToCore(const v1::NoiseModel& n) {
  return {.sigma_range_m = n.sigma_range_m(),
          .sigma_sin_phi_b = n.sigma_sin_phi_b(),
          .sigma_sin_phi_h = n.sigma_sin_phi_h()};
}

// The one core::FitOptions: its member defaults are the documented defaults of the zero fields.
// The wire's step and tolerance are the paper's Nelder-Mead's; its evaluation budget bounds both
// Nelder-Mead drivers.
core::FitOptions ToCore(const v1::FitOptions& o, bool include_residuals) {
  core::FitOptions out;
  for (const int p : o.parameters()) out.parameters.push_back(ToCore(v1::Parameter(p)));
  out.solver = ToCore(o.solver());
  out.loss = ToCore(o.loss());
  out.loss_scale = o.loss_scale();  // 0: picked from the data
  if (o.has_noise()) out.noise = ToCore(o.noise());
  if (o.initial_step_rad() > 0.0) out.paper_initial_step_rad = o.initial_step_rad();
  if (o.x_tolerance_rad() > 0.0) out.paper_x_tolerance_rad = o.x_tolerance_rad();
  if (o.max_evaluations() > 0) {
    out.paper_max_evaluations = static_cast<int>(o.max_evaluations());
    out.max_evaluations = static_cast<int>(o.max_evaluations());
  }
  out.include_residuals = include_residuals;
  return out;
}

// A view of the message's columns; the request outlives it.
core::FitTrackColumns ColumnsOf(const v1::Track& t) {
  const auto column = [](const google::protobuf::RepeatedField<double>& c) {
    return std::span<const double>(c.data(), static_cast<std::size_t>(c.size()));
  };
  return {.target_id = t.target_id(),
          .time_s = column(t.time_s()),
          .range_m = column(t.range_m()),
          .sin_phi_b = column(t.sin_phi_b()),
          .sin_phi_h = column(t.sin_phi_h()),
          .ref_north_m = column(t.ref_north_m()),
          .ref_up_m = column(t.ref_up_m()),
          .ref_east_m = column(t.ref_east_m())};
}

core::FitTrack ToCore(const v1::Track& t) {
  core::FitTrack out;
  out.target_id = t.target_id();
  out.time_s.assign(t.time_s().begin(), t.time_s().end());
  const int n = t.time_s_size();
  out.radar.reserve(n);
  out.reference_m.reserve(n);
  for (int k = 0; k < n; ++k) {
    out.radar.push_back(
        {.range_m = t.range_m(k), .sin_phi_b = t.sin_phi_b(k), .sin_phi_h = t.sin_phi_h(k)});
    out.reference_m.emplace_back(t.ref_north_m(k), t.ref_up_m(k), t.ref_east_m(k));
  }
  return out;
}

void ToProto(const core::Orientation& o, v1::Orientation* out) {
  out->set_epsilon_rad(o.epsilon_rad);
  out->set_tau_rad(o.tau_rad);
  out->set_beta_a_rad(o.beta_a_rad);
  out->set_epsilon_a_rad(o.epsilon_a_rad);
}

void ToProto(const core::AngleBias& b, v1::Bias* out) {
  out->set_epsilon_rad(b[0]);
  out->set_tau_rad(b[1]);
  out->set_beta_a_rad(b[2]);
}

void ToProto(const core::Vec3& v, v1::SiteVector* out) {
  out->set_north(v[0]);
  out->set_up(v[1]);
  out->set_east(v[2]);
}

void ToProto(const core::FitTrack& t, v1::Track* out) {
  out->set_target_id(t.target_id);
  out->mutable_time_s()->Add(t.time_s.begin(), t.time_s.end());
  for (const auto& b : t.radar) {
    out->add_range_m(b.range_m);
    out->add_sin_phi_b(b.sin_phi_b);
    out->add_sin_phi_h(b.sin_phi_h);
  }
  for (const auto& r : t.reference_m) {
    out->add_ref_north_m(r[0]);
    out->add_ref_up_m(r[1]);
    out->add_ref_east_m(r[2]);
  }
}

void ToProto(const core::TrackResidual& t, v1::TrackResidual* track) {
  track->set_target_id(t.target_id);
  track->set_samples(static_cast<std::uint32_t>(t.samples));
  track->set_rms_before_m(t.rms_before_m);
  track->set_rms_after_m(t.rms_after_m);
  for (const auto& r : t.residual_m) {
    track->add_residual_north_m(r[0]);
    track->add_residual_up_m(r[1]);
    track->add_residual_east_m(r[2]);
  }
}

// The one summary. The paper's fit without the extended report fills the paper's fields only;
// with it, the paper's fields keep their meaning (the angles among the estimates, zero for an
// angle that is held). `tracks` are the request's, for the outliers' stamps (extended only).
v1::FitResponse ToProto(const core::FitSummary& s, std::span<const core::FitTrack> tracks) {
  v1::FitResponse out;
  ToProto(core::AngleBias(s.value.head<3>()), out.mutable_bias());
  ToProto(core::AngleBias(s.stddev.head<3>()), out.mutable_bias_stddev());
  ToProto(s.corrected, out.mutable_corrected());
  out.set_rms_before_m(s.rms_before_m);
  out.set_rms_after_m(s.rms_after_m);
  out.set_samples(static_cast<std::uint32_t>(s.samples));
  out.set_evaluations(static_cast<std::uint32_t>(s.evaluations));
  out.set_termination(std::string(core::TerminationName(s.termination)));
  out.set_message(s.message);
  out.set_condition_number(s.condition_number);
  if (!s.measurement_space) out.set_objective_m2(s.cost_after);
  for (const auto& t : s.tracks) ToProto(t, out.add_tracks());
  if (!s.extended_report) return out;
  for (const core::Parameter p : s.parameters) {
    v1::Estimate* e = out.add_estimates();
    e->set_parameter(ToProto(p));
    e->set_value(s.value[core::Index(p)]);
    e->set_stddev(s.stddev[core::Index(p)]);
  }
  for (Eigen::Index i = 0; i < s.correlation.rows(); ++i) {
    for (Eigen::Index j = 0; j < s.correlation.cols(); ++j)
      out.add_correlation(s.correlation(i, j));
  }
  for (const auto& w : s.warnings) out.add_warnings(w);
  for (const auto& o : s.outliers) {
    const core::FitTrack& track = tracks[static_cast<std::size_t>(o.track)];
    v1::Outlier* outlier = out.add_outliers();
    outlier->set_target_id(track.target_id);
    outlier->set_sample(static_cast<std::uint32_t>(o.sample));
    outlier->set_time_s(track.time_s[static_cast<std::size_t>(o.sample)]);
    outlier->set_weight(o.weight);
  }
  for (const auto& f : s.flagged_tracks) {
    v1::FlaggedTrack* flagged = out.add_flagged_tracks();
    flagged->set_target_id(f.target_id);
    flagged->set_outlier_fraction(f.outlier_fraction);
    flagged->set_rms_after_m(f.rms_after_m);
  }
  out.set_loss_scale(s.loss_scale);
  if (s.measurement_space) out.set_rms_normalised_after(s.rms_normalised_after);
  return out;
}

void ToProto(const std::string& target_id, const core::TargetSeries& series,
             const core::SmoothedTrack& estimate, v1::SimulatedTrack* out) {
  out->set_target_id(target_id);
  out->mutable_time_s()->Add(series.time_s.begin(), series.time_s.end());
  for (const auto& b : series.truth) {
    out->add_true_range_m(b.range_m);
    out->add_true_sin_phi_b(b.sin_phi_b);
    out->add_true_sin_phi_h(b.sin_phi_h);
  }
  for (const auto& b : series.measured) {
    out->add_measured_range_m(b.range_m);
    out->add_measured_sin_phi_b(b.sin_phi_b);
    out->add_measured_sin_phi_h(b.sin_phi_h);
  }
  out->mutable_smoothed_time_s()->Add(estimate.time_s.begin(), estimate.time_s.end());
  for (const auto& x : estimate.state) {  // x = [R, Rdot, u, udot, v, vdot]
    out->add_smoothed_range_m(x[0]);
    out->add_smoothed_sin_phi_b(x[2]);
    out->add_smoothed_sin_phi_h(x[4]);
  }
}

// The request with its zero fields replaced by their defaults (alignment.proto comments).
struct SimulateSettings {
  double duration_s = kDefaultDurationS;
  double rate_hz = kDefaultRateHz;
  std::uint32_t target_count = kDefaultRandomTargets;
  std::uint32_t runs = kDefaultRuns;
};

SimulateSettings Settings(const v1::SimulateRequest& r) {
  SimulateSettings s;
  if (r.duration_s() > 0.0) s.duration_s = r.duration_s();
  if (r.rate_hz() > 0.0) s.rate_hz = r.rate_hz();
  if (r.targets_size() > 0) {
    s.target_count = static_cast<std::uint32_t>(r.targets_size());
  } else if (r.random_targets() > 0) {
    s.target_count = r.random_targets();
  }
  if (r.monte_carlo_runs() > 0) s.runs = r.monte_carlo_runs();
  return s;
}

core::TrackSource Source(const v1::SimulateRequest& r) {
  if (r.fit().input() == v1::RAW) return core::TrackSource::kRaw;
  if (r.smoother() == v1::RTS_SMOOTHER) return core::TrackSource::kSmoothed;
  return core::TrackSource::kFiltered;
}

// Everything of a FitRequest but the values of its samples.
MaybeError CheckFitRequestShape(const v1::FitRequest& request, const Limits& limits) {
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

MaybeError CheckFitRequestValues(const v1::FitRequest& request) {
  for (int i = 0; i < request.tracks_size(); ++i) {
    RADALIGN_RETURN_IF_ERROR(CheckTrackValues(static_cast<std::size_t>(i), request.tracks(i)));
  }
  return std::nullopt;
}

// The checks of CheckFitRequestValues that the paper's fit does not make itself: every time finite
// and none decreasing.
bool TimesValid(const v1::FitRequest& request) {
  for (const v1::Track& track : request.tracks()) {
    bool valid = true;
    for (int k = 0; k < track.time_s_size(); ++k) valid &= TimeValid(track, k);
    if (!valid) return false;
  }
  return true;
}

}  // namespace

std::optional<Error> ValidateFitRequest(const v1::FitRequest& request, const Limits& limits) {
  RADALIGN_RETURN_IF_ERROR(CheckFitRequestShape(request, limits));
  return CheckFitRequestValues(request);
}

std::optional<Error> ValidateSimulateRequest(const v1::SimulateRequest& request,
                                             const Limits& limits) {
  RADALIGN_RETURN_IF_ERROR(CheckOrientation("nominal", request.nominal()));
  RADALIGN_RETURN_IF_ERROR(CheckBias("true_bias", request.true_bias()));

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

  RADALIGN_RETURN_IF_ERROR(CheckNonNegative("duration_s", request.duration_s()));
  RADALIGN_RETURN_IF_ERROR(CheckNonNegative("rate_hz", request.rate_hz()));
  const SimulateSettings settings = Settings(request);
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
                                     " samples per target; the tracker needs at least 2");
  }
  const double samples_per_run = samples_per_target * settings.target_count;
  if (samples_per_run > static_cast<double>(limits.max_samples_per_run)) {
    return ResourceExhausted("duration_s: " + Num(samples_per_target) + " samples per target for " +
                             std::to_string(settings.target_count) + " targets gives " +
                             Num(samples_per_run) + " samples per run, over the limit of " +
                             std::to_string(limits.max_samples_per_run));
  }

  if (request.has_noise()) RADALIGN_RETURN_IF_ERROR(CheckNoise("noise", request.noise()));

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
  RADALIGN_RETURN_IF_ERROR(CheckNonNegative("outlier_scale_m", request.outlier_scale_m()));

  if (request.monte_carlo_runs() > limits.max_simulate_runs) {
    return ResourceExhausted("monte_carlo_runs: " + std::to_string(request.monte_carlo_runs()) +
                             " is over the limit of " + std::to_string(limits.max_simulate_runs));
  }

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

  RADALIGN_RETURN_IF_ERROR(CheckFitOptions("fit", request.fit(), limits));
  if (!v1::Smoother_IsValid(request.smoother())) {
    return Invalid("smoother", "unknown value " + std::to_string(request.smoother()));
  }
  return CheckNonNegative("process_noise_m2_per_s3", request.process_noise_m2_per_s3());
}

Result<v1::FitResponse> Fit(const v1::FitRequest& request, const Limits& limits) {
  if (auto error = CheckFitRequestShape(request, limits)) return *std::move(error);
  return Guarded([&]() -> Result<v1::FitResponse> {
    const core::FitOptions options = ToCore(request.options(), request.include_residuals());
    if (options.ReportsExtended()) {
      if (auto error = CheckFitRequestValues(request)) return *std::move(error);
      std::vector<core::FitTrack> tracks;
      tracks.reserve(request.tracks_size());
      for (const auto& track : request.tracks()) tracks.push_back(ToCore(track));
      auto summary = core::Fit(ToCore(request.nominal()), tracks, options);
      if (!summary.ok()) return FromCore(summary.status(), request);
      return ToProto(*summary, tracks);
    }
    // The paper's fit reads the columns in place, no copy of the samples, and checks each sample's
    // domain in the same pass; core names a bad sample by its location, and that sample alone is
    // checked again for the field path. A request with a bad sample gets the same error as from
    // ValidateFitRequest.
    if (!TimesValid(request)) {
      if (auto error = CheckFitRequestValues(request)) return *std::move(error);
    }
    std::vector<core::FitTrackColumns> tracks;
    tracks.reserve(request.tracks_size());
    for (const auto& track : request.tracks()) tracks.push_back(ColumnsOf(track));
    auto summary = core::Fit(ToCore(request.nominal()), tracks, options);
    if (!summary.ok()) return FromCore(summary.status(), request);
    return ToProto(*summary, {});
  });
}

Result<v1::SimulateResponse> Simulate(const v1::SimulateRequest& request,
                                      const SimulateControl& control, const Limits& limits) {
  if (auto error = ValidateSimulateRequest(request, limits)) return *std::move(error);
  return Guarded([&]() -> Result<v1::SimulateResponse> {
    const SimulateSettings settings = Settings(request);

    core::Scenario scenario;
    scenario.nominal = ToCore(request.nominal());
    scenario.true_bias = ToCore(request.true_bias());
    scenario.sensor_bias = {.epsilon_a_rad = request.true_bias_epsilon_a_rad(),
                            .range_bias_m = request.true_range_bias_m(),
                            .range_gain = request.true_range_gain(),
                            .time_bias_s = request.true_time_bias_s(),
                            .site_offset_m = ToCore(request.true_site_offset_m())};
    scenario.outliers.fraction = request.outlier_fraction();
    if (request.outlier_scale_m() > 0.0) scenario.outliers.scale_m = request.outlier_scale_m();
    scenario.duration_s = settings.duration_s;
    scenario.rate_hz = settings.rate_hz;
    if (request.has_noise()) {
      scenario.noise = {.sigma_range_m = request.noise().sigma_range_m(),
                        .sigma_sin_phi_b = request.noise().sigma_sin_phi_b(),
                        .sigma_sin_phi_h = request.noise().sigma_sin_phi_h()};
    }
    if (request.targets_size() > 0) {
      for (const auto& t : request.targets()) {
        scenario.targets.push_back(
            {.position_m = ToCore(t.position_m()), .velocity_mps = ToCore(t.velocity_mps())});
      }
    } else {
      scenario.targets = core::DrawTargets(static_cast<int>(settings.target_count),
                                           scenario.nominal, settings.duration_s, request.seed());
      if (scenario.targets.size() < settings.target_count) {
        return Error{ErrorCode::kFailedPrecondition,
                     "random_targets: only " + std::to_string(scenario.targets.size()) + " of " +
                         std::to_string(settings.target_count) +
                         " random targets stay in the field of view for duration_s = " +
                         Num(settings.duration_s) + " s; shorten it or give the targets"};
      }
    }

    core::MonteCarloOptions options;
    options.runs = static_cast<int>(settings.runs);
    options.seed = request.seed();
    options.report_times_s.assign(request.report_times_s().begin(), request.report_times_s().end());
    if (options.report_times_s.empty()) options.report_times_s = {settings.duration_s};
    options.source = Source(request);
    if (request.process_noise_m2_per_s3() > 0.0) {
      options.tracker.process_noise_m2_per_s3 = request.process_noise_m2_per_s3();
    }
    options.fit = ToCore(request.fit());
    options.threads = control.threads;
    options.cancel = control.cancel;
    options.progress = control.progress;

    auto result = core::RunMonteCarlo(scenario, options);
    if (!result.ok()) return FromCore(result.status());

    v1::SimulateResponse out;
    for (const auto& t : scenario.targets) {
      auto* target = out.add_targets();
      ToProto(t.position_m, target->mutable_position_m());
      ToProto(t.velocity_mps, target->mutable_velocity_mps());
    }
    for (const auto& p : result->rms_vs_time) {
      auto* point = out.add_rms_vs_time();
      point->set_time_s(p.time_s);
      ToProto(p.rms_error, point->mutable_rms_error());
      ToProto(p.mean_error, point->mutable_mean_error());
      ToProto(p.crlb_stddev, point->mutable_crlb_stddev());
      point->set_samples(static_cast<std::uint32_t>(p.samples));
      for (const auto& e : p.parameters) {
        v1::ParameterStatistics* stats = point->add_parameters();
        stats->set_parameter(ToProto(e.parameter));
        stats->set_rms_error(e.rms_error);
        stats->set_mean_error(e.mean_error);
        stats->set_crlb_stddev(e.crlb_stddev);
        stats->set_efficiency(e.efficiency);
      }
    }
    const core::FirstRun& first = result->first_run;
    if (request.include_tracks()) {
      for (std::size_t i = 0; i < first.series.size() && i < first.estimates.size(); ++i) {
        ToProto(first.fit_tracks[i].target_id, first.series[i], first.estimates[i],
                out.add_tracks());
      }
    }
    v1::FitRequest* fit_request = out.mutable_fit_request();
    *fit_request->mutable_nominal() = request.nominal();
    *fit_request->mutable_options() = request.fit();
    for (std::size_t i = 0; i < first.fit_tracks.size(); ++i) {
      v1::Track* track = fit_request->add_tracks();
      ToProto(first.fit_tracks[i], track);
    }
    out.set_monte_carlo_runs(settings.runs);
    return out;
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
