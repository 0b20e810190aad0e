#include "api/convert.h"

#include <span>
#include <string_view>

namespace radalign::api::internal {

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

namespace {

// How the tracks were made (FitOptions.input, tracks_smoothed_by); validation refuses a smoother
// declared for raw plots.
core::SampleOrigin SampleOrigin(const v1::FitOptions& o) {
  if (o.input() == v1::RAW) return core::SampleOrigin::kRaw;
  switch (o.tracks_smoothed_by()) {
    case v1::SMOOTHER_FORWARD_FILTER:
      return core::SampleOrigin::kForwardFilter;
    case v1::SMOOTHER_RTS:
      return core::SampleOrigin::kRtsSmoother;
    default:
      return core::SampleOrigin::kUnknownSmoother;
  }
}

// The warnings of a response without a stddev. Stable texts: clients may match them, and the
// tests hold them exactly.
constexpr std::string_view kWarningSmootherUnknown =
    "bias_stddev: not reported: the tracks are smoothed (options.input SMOOTHED) and "
    "options.tracks_smoothed_by does not say by what; a smoothed track's errors are correlated "
    "along it, so the residuals do not give the estimate's uncertainty. Declare "
    "options.tracks_smoothed_by and options.noise (the raw plots' noise), or send raw plots with "
    "options.input RAW";
constexpr std::string_view kWarningSmootherWithoutNoise =
    "bias_stddev: not reported: options.tracks_smoothed_by declares the smoother, but "
    "options.noise does not give the raw plots' noise behind it, which the uncertainty is "
    "propagated from. Add options.noise (sigma_range_m, sigma_sin_phi_b, sigma_sin_phi_h)";
// Declared in full, or raw plots, and still none: core could not compute it (a declared smoother
// that cannot be rebuilt on a track starting at the edge of the biconic domain, or no more
// residuals than estimated parameters).
constexpr std::string_view kWarningNotComputable =
    "bias_stddev: not reported: the uncertainty cannot be computed from these tracks (a track "
    "that starts at the edge of the biconic domain, where the declared smoother cannot be "
    "rebuilt, or no more residuals than estimated parameters)";

// The schema's numbers are core's (UNCERTAINTY_NONE = kNone = 0).
static_assert(v1::UNCERTAINTY_NONE == static_cast<int>(core::UncertaintyMethod::kNone));
static_assert(v1::FISHER_INFORMATION ==
              static_cast<int>(core::UncertaintyMethod::kFisherInformation));
static_assert(v1::SANDWICH == static_cast<int>(core::UncertaintyMethod::kSandwich));
static_assert(v1::SMOOTHER_PROPAGATION ==
              static_cast<int>(core::UncertaintyMethod::kSmootherPropagation));
static_assert(v1::UncertaintyMethod_ARRAYSIZE == 4);

v1::UncertaintyMethod MethodOf(core::UncertaintyMethod m) {
  return static_cast<v1::UncertaintyMethod>(m);
}

}  // namespace

std::string_view NoUncertaintyWarning(const v1::FitOptions& o) {
  const core::SampleOrigin origin = SampleOrigin(o);
  if (origin == core::SampleOrigin::kUnknownSmoother) return kWarningSmootherUnknown;
  if (core::DeclaresSmoother(origin) && !o.has_noise()) return kWarningSmootherWithoutNoise;
  return kWarningNotComputable;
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
  // A declared smoother keeps the fit in position space: noise is then the raw noise behind it.
  out.samples = SampleOrigin(o);
  if (o.has_noise()) {
    (core::DeclaresSmoother(out.samples) ? out.smoother_noise : out.noise) = ToCore(o.noise());
  }
  if (o.process_noise_m2_per_s3() > 0.0) {
    out.smoother_process_noise_m2_per_s3 = o.process_noise_m2_per_s3();
  }
  if (o.initial_step_rad() > 0.0) out.paper_initial_step_rad = o.initial_step_rad();
  if (o.x_tolerance_rad() > 0.0) out.paper_x_tolerance_rad = o.x_tolerance_rad();
  if (o.max_evaluations() > 0) {
    out.paper_max_evaluations = static_cast<int>(o.max_evaluations());
    out.max_evaluations = static_cast<int>(o.max_evaluations());
  }
  out.include_residuals = include_residuals;
  return out;
}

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

void ToProto(const core::AngleBias& fractions, v1::AngleFractions* out) {
  out->set_epsilon(fractions[0]);
  out->set_tau(fractions[1]);
  out->set_beta_a(fractions[2]);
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

void ToProto(const core::MeasurementNoise& n, v1::NoiseModel* out) {
  out->set_sigma_range_m(n.sigma_range_m);
  out->set_sigma_sin_phi_b(n.sigma_sin_phi_b);
  out->set_sigma_sin_phi_h(n.sigma_sin_phi_h);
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
v1::FitResponse ToProto(const core::FitSummary& s, std::span<const core::FitTrack> tracks,
                        const v1::FitOptions& options) {
  v1::FitResponse out;
  ToProto(core::AngleBias(s.value.head<3>()), out.mutable_bias());
  out.set_uncertainty(MethodOf(s.uncertainty));
  // An unknown uncertainty is no message at all, not zeros that read as a perfect fit.
  if (s.uncertainty == core::UncertaintyMethod::kNone) {
    out.add_warnings(std::string(NoUncertaintyWarning(options)));
  } else {
    ToProto(core::AngleBias(s.stddev.head<3>()), out.mutable_bias_stddev());
  }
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

core::Scenario ToCoreScenario(const v1::SimulateRequest& request,
                              const SimulateSettings& settings) {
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
  for (const auto& t : request.targets()) {
    scenario.targets.push_back(
        {.position_m = ToCore(t.position_m()), .velocity_mps = ToCore(t.velocity_mps())});
  }
  return scenario;
}

double ProcessNoise(const v1::SimulateRequest& r) {
  return r.process_noise_m2_per_s3() > 0.0 ? r.process_noise_m2_per_s3()
                                           : core::TrackerOptions{}.process_noise_m2_per_s3;
}

core::MonteCarloOptions ToCoreMonteCarlo(const v1::SimulateRequest& request,
                                         const SimulateSettings& settings) {
  core::MonteCarloOptions options;
  options.runs = static_cast<int>(settings.runs);
  options.seed = request.seed();
  options.report_times_s.assign(request.report_times_s().begin(), request.report_times_s().end());
  if (options.report_times_s.empty()) options.report_times_s = {settings.duration_s};
  options.source = Source(request);
  options.tracker.process_noise_m2_per_s3 = ProcessNoise(request);
  options.fit = ToCore(request.fit());
  return options;
}

void ToProto(const core::RmsPoint& p, v1::RmsPoint* point) {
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
    stats->set_mean_reported_stddev(e.mean_reported_stddev);
    stats->set_coverage_1sigma(e.coverage_1sigma);
    stats->set_coverage_2sigma(e.coverage_2sigma);
  }
  // Absent, not zeros, when the fits report no stddev (FitResponse.uncertainty UNCERTAINTY_NONE).
  if (!p.mean_reported_stddev.isZero(0.0)) {
    ToProto(p.mean_reported_stddev, point->mutable_mean_reported_stddev());
    ToProto(p.coverage_1sigma, point->mutable_coverage_1sigma());
    ToProto(p.coverage_2sigma, point->mutable_coverage_2sigma());
  }
}

namespace {

// Run 0's tracks were made by Simulate's own smoother from the scenario's noise: the Fit request
// says so, as RunMonteCarlo's fits do, unless the request fits the smoothed tracks by maximum
// likelihood (fit.noise) or fits raw plots.
v1::FitOptions FitRequestOptions(const v1::SimulateRequest& request,
                                 const core::Scenario& scenario) {
  v1::FitOptions out = request.fit();
  if (out.input() != v1::SMOOTHED || out.has_noise()) return out;
  out.set_tracks_smoothed_by(request.smoother() == v1::RTS_SMOOTHER ? v1::SMOOTHER_RTS
                                                                    : v1::SMOOTHER_FORWARD_FILTER);
  out.set_process_noise_m2_per_s3(ProcessNoise(request));
  ToProto(scenario.noise, out.mutable_noise());
  return out;
}

}  // namespace

v1::SimulateResponse ToProto(const v1::SimulateRequest& request, const SimulateSettings& settings,
                             const core::Scenario& scenario, const core::MonteCarloResult& result) {
  v1::SimulateResponse out;
  for (const auto& t : scenario.targets) {
    auto* target = out.add_targets();
    ToProto(t.position_m, target->mutable_position_m());
    ToProto(t.velocity_mps, target->mutable_velocity_mps());
  }
  for (const auto& p : result.rms_vs_time) ToProto(p, out.add_rms_vs_time());
  const core::FirstRun& first = result.first_run;
  if (request.include_tracks()) {
    for (std::size_t i = 0; i < first.series.size() && i < first.estimates.size(); ++i) {
      ToProto(first.fit_tracks[i].target_id, first.series[i], first.estimates[i], out.add_tracks());
    }
  }
  v1::FitRequest* fit_request = out.mutable_fit_request();
  *fit_request->mutable_nominal() = request.nominal();
  *fit_request->mutable_options() = FitRequestOptions(request, scenario);
  for (const core::FitTrack& track : first.fit_tracks) ToProto(track, fit_request->add_tracks());
  out.set_monte_carlo_runs(settings.runs);
  return out;
}

}  // namespace radalign::api::internal
