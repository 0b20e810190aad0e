// core::Fit: validates the options once and takes the paper's route or the extended model's
// (fit.h); FitOptions' own checks.
#include "radalign/core/fit.h"

#include <cmath>
#include <string>
#include <utility>

#include "fit_routes.h"
#include "interruption.h"
#include "radalign/core/crlb.h"
#include "uncertainty.h"

namespace radalign::core {
namespace {

Status MustBePositive(const char* field, double value) {
  if (value > 0.0 && std::isfinite(value)) return Status::Ok();
  return Status::InvalidArgument(std::string(field) + ": must be > 0 and finite");
}

Status MustBePositive(const char* field, int value) {
  if (value > 0) return Status::Ok();
  return Status::InvalidArgument(std::string(field) + ": must be > 0");
}

Status CheckNoise(const char* field, const MeasurementNoise& n) {
  for (const auto& [name, v] : {std::pair{"sigma_range_m", n.sigma_range_m},
                                std::pair{"sigma_sin_phi_b", n.sigma_sin_phi_b},
                                std::pair{"sigma_sin_phi_h", n.sigma_sin_phi_h}}) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      return Status::InvalidArgument(std::string(field) + "." + name + ": must be > 0 and finite");
    }
  }
  return Status::Ok();
}

Status CheckSampleOrigin(const FitOptions& o) {
  if (o.smoother_noise) {
    if (!DeclaresSmoother(o.samples)) {
      return Status::InvalidArgument("smoother_noise: only with a declared smoother");
    }
    if (Status s = CheckNoise("smoother_noise", *o.smoother_noise); !s.ok()) return s;
  }
  if (DeclaresSmoother(o.samples) && o.noise) {
    return Status::InvalidArgument(
        "noise: maximum likelihood weights raw plots; with a declared smoother the raw noise is "
        "smoother_noise");
  }
  const double q = o.smoother_process_noise_m2_per_s3;
  if (!(q >= 0.0) || !std::isfinite(q)) {
    return Status::InvalidArgument("smoother_process_noise_m2_per_s3: must be >= 0 and finite");
  }
  return Status::Ok();
}

Status CheckModel(const FitOptions& o) {
  if (StatusOr<std::vector<Parameter>> p = CanonicalParameters(o.parameters); !p.ok()) {
    return p.status();
  }
  if (!o.initial.allFinite()) return Status::InvalidArgument("initial: non-finite value");
  if (!(o.initial[Index(Parameter::kRangeGain)] > -1.0)) {
    return Status::InvalidArgument("initial: RANGE_GAIN must be > -1");
  }
  if (o.loss != Loss::kSquared && !std::isfinite(o.loss_scale)) {
    return Status::InvalidArgument("loss_scale: non-finite");
  }
  if (o.noise) {
    if (Status s = CheckNoise("noise", *o.noise); !s.ok()) return s;
  }
  return CheckSampleOrigin(o);
}

Status CheckSolvers(const FitOptions& o) {
  for (const Status& s : {
           MustBePositive("paper_initial_step_rad", o.paper_initial_step_rad),
           MustBePositive("paper_x_tolerance_rad", o.paper_x_tolerance_rad),
           MustBePositive("paper_max_evaluations", o.paper_max_evaluations),
           MustBePositive("max_iterations", o.max_iterations),
           MustBePositive("parameter_tolerance", o.parameter_tolerance),
           MustBePositive("initial_damping", o.initial_damping),
           MustBePositive("initial_step", o.initial_step),
           MustBePositive("x_tolerance", o.x_tolerance),
           MustBePositive("max_evaluations", o.max_evaluations),
           MustBePositive("max_restarts", o.max_restarts),
           MustBePositive("refuse_condition", o.refuse_condition),
           MustBePositive("warn_condition", o.warn_condition),
       }) {
    if (!s.ok()) return s;
  }
  const auto nonnegative = [](const char* field, double v) {
    return v >= 0.0 && std::isfinite(v)
               ? Status::Ok()
               : Status::InvalidArgument(std::string(field) + ": must be >= 0 and finite");
  };
  for (const Status& s : {nonnegative("paper_f_tolerance_rel", o.paper_f_tolerance_rel),
                          nonnegative("function_tolerance", o.function_tolerance),
                          nonnegative("paper_function_tolerance", o.paper_function_tolerance),
                          nonnegative("f_tolerance_rel", o.f_tolerance_rel)}) {
    if (!s.ok()) return s;
  }
  const auto fraction = [](const char* field, double v) {
    return v > 0.0 && v < 1.0 ? Status::Ok()
                              : Status::InvalidArgument(std::string(field) + ": must be in (0, 1)");
  };
  for (const Status& s : {fraction("min_inverse_condition", o.min_inverse_condition),
                          fraction("restart_step_shrink", o.restart_step_shrink),
                          fraction("dependent_component", o.dependent_component),
                          fraction("direction_component", o.direction_component),
                          fraction("outlier_weight", o.outlier_weight),
                          fraction("flagged_track_fraction", o.flagged_track_fraction)}) {
    if (!s.ok()) return s;
  }
  if (!(o.damping_factor > 1.0) || !std::isfinite(o.damping_factor)) {
    return Status::InvalidArgument("damping_factor: must be > 1 and finite");
  }
  return Status::Ok();
}

// The extended route reads rows; columns are copied into them (equal lengths checked first).
std::vector<FitTrack> Rows(std::span<const FitTrackColumns> tracks) {
  std::vector<FitTrack> rows(tracks.size());
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const FitTrackColumns& t = tracks[i];
    FitTrack& r = rows[i];
    r.target_id = std::string(t.target_id);
    r.time_s.assign(t.time_s.begin(), t.time_s.end());
    const std::size_t n = internal::Samples(t);
    r.radar.reserve(n);
    r.reference_m.reserve(n);
    for (std::size_t k = 0; k < n; ++k) {
      r.radar.push_back(internal::RadarAt(t, k));
      r.reference_m.push_back(internal::ReferenceAt(t, k));
    }
  }
  return rows;
}

// Runs a route and turns a stop (interruption.h), thrown from a pass over the samples, into
// kCancelled.
template <class Route>
StatusOr<FitSummary> Interruptible(Route route) {
  try {
    return route();
  } catch (const internal::Interrupted&) {
    return Status::Cancelled("fit stopped: its caller asked (deadline passed or cancelled)");
  }
}

// The declared smoother's stamps, before any work.
template <class Track>
Status CheckStamps(std::span<const Track> tracks, const FitOptions& options) {
  if (!options.PropagatesSmootherNoise()) return Status::Ok();
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const std::size_t n = internal::Samples(tracks[i]);
    if (Status s = internal::CheckSmootherStamps(tracks[i].time_s, n, i); !s.ok()) return s;
  }
  return Status::Ok();
}

// The route's covariance holds for measurement space (the Fisher information); in position space
// it assumed independent isotropic residuals, and is replaced (fit.h "Uncertainty").
StatusOr<FitSummary> WithUncertainty(const Orientation& nominal, std::span<const FitTrack> rows,
                                     const FitOptions& options, StatusOr<FitSummary> fit) {
  if (!fit.ok() || fit->uncertainty != UncertaintyMethod::kNone) return fit;  // the route's own
  if (fit->measurement_space) {
    fit->uncertainty = options.samples == SampleOrigin::kRaw ? UncertaintyMethod::kFisherInformation
                                                             : UncertaintyMethod::kNone;
    if (fit->uncertainty == UncertaintyMethod::kNone) internal::ApplyUncertainty({}, &fit.value());
    return fit;
  }
  const internal::Columns cols(fit->parameters);
  const internal::LossFunction loss{options.loss, fit->loss_scale};
  return Interruptible([&]() -> StatusOr<FitSummary> {
    internal::ApplyUncertainty(
        internal::PositionSpaceUncertainty(nominal, rows, cols, fit->value, options, loss),
        &fit.value());
    return std::move(fit);
  });
}

}  // namespace

Status FitOptions::Validate() const {
  if (Status s = CheckModel(*this); !s.ok()) return s;
  return CheckSolvers(*this);
}

bool FitOptions::IsPaperModel() const {
  const auto has = [this](Parameter p) {
    return std::find(parameters.begin(), parameters.end(), p) != parameters.end();
  };
  const bool angles = parameters.empty() || (parameters.size() == 3 && has(Parameter::kEpsilon) &&
                                             has(Parameter::kTau) && has(Parameter::kBetaA));
  return angles && loss == Loss::kSquared && !noise &&
         (solver == Solver::kNelderMead || solver == Solver::kClosedForm) && initial.isZero(0.0);
}

StatusOr<FitSummary> Fit(const Orientation& nominal, std::span<const FitTrack> tracks,
                         const FitOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (Status s = CheckStamps(tracks, options); !s.ok()) return s;
  if (options.IsPaperModel()) {
    return WithUncertainty(nominal, tracks, options, Interruptible([&] {
                             return internal::FitPaperRoute(nominal, tracks, options);
                           }));
  }
  const StatusOr<std::vector<Parameter>> parameters = CanonicalParameters(options.parameters);
  return WithUncertainty(nominal, tracks, options, Interruptible([&] {
                           return internal::FitExtendedRoute(
                               nominal, tracks, internal::Columns(*parameters), options);
                         }));
}

StatusOr<FitSummary> Fit(const Orientation& nominal, std::span<const FitTrackColumns> tracks,
                         const FitOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (options.IsPaperModel()) {
    if (Status s = CheckStamps(tracks, options); !s.ok()) return s;
    StatusOr<FitSummary> fit =
        Interruptible([&] { return internal::FitPaperRoute(nominal, tracks, options); });
    // Rows only for a declared smoother's propagation: the route makes the sandwich itself.
    if (!fit.ok() || !options.PropagatesSmootherNoise()) {
      return WithUncertainty(nominal, {}, options, std::move(fit));
    }
    const std::vector<FitTrack> rows = Rows(tracks);
    return WithUncertainty(nominal, rows, options, std::move(fit));
  }
  if (Status s = internal::CheckColumnLengths(tracks); !s.ok()) return s;
  const std::vector<FitTrack> rows = Rows(tracks);
  return Fit(nominal, std::span<const FitTrack>(rows), options);
}

}  // namespace radalign::core
