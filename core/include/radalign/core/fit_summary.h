// What the one fit (fit.h) returns, in the style of Ceres' Solver::Summary: the estimates and their
// uncertainty, the residuals per track, the termination reason, costs, evaluations, time and one
// human-readable message. Units: angles radians, lengths metres, the parameters as bias_model.h.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "radalign/core/bias_model.h"
#include "radalign/core/fit_options.h"
#include "radalign/core/frames.h"

namespace radalign::core {

// Why a solver stopped. LM's own reasons, NLopt's result codes for Nelder-Mead, and CLOSED_FORM.
enum class Termination {
  kConvergedParameter,  // LM: the scaled step is below parameter_tolerance
  kConvergedFunction,   // LM: the predicted decrease is below function_tolerance
  kNoFurtherDecrease,   // LM: the damping ran away; at the optimum to rounding
  kMaxIterations,       // LM: max_iterations accepted steps
  kSuccess,             // NLopt's codes
  kStopvalReached,
  kFtolReached,
  kXtolReached,
  kMaxevalReached,
  kMaxtimeReached,
  kRoundoffLimited,
  kForcedStop,
  kFailure,
  kClosedForm,
};
// The names on the wire: "CONVERGED_PARAMETER", "XTOL_REACHED", "CLOSED_FORM", ...
std::string_view TerminationName(Termination t);

struct TrackResidual {
  std::string target_id;
  std::int64_t samples = 0;
  double rms_before_m = 0.0;     // RMS of |r| at the start (A^T(nominal) a - b for the paper's)
  double rms_after_m = 0.0;      // ... at the estimate
  std::vector<Vec3> residual_m;  // per sample at the estimate [north, up, east]; on request
};

// A down-weighted sample: where it is and its final weight rho'(q) in (0, 1) (with the squared
// loss, the Cauchy weight at the automatic scale, for the report only).
struct Outlier {
  int track = 0;
  std::int64_t sample = 0;
  double weight = 0.0;
};

// A track whose samples are mostly outliers: not the same target as its reference.
struct FlaggedTrack {
  int track = 0;
  std::string target_id;
  double outlier_fraction = 0.0;
  double rms_after_m = 0.0;
};

// What gave the covariance and stddev (fit.h "Uncertainty").
enum class UncertaintyMethod {
  kNone,                 // not known: covariance and stddev are zero
  kFisherInformation,    // measurement space: the inverse Fisher information at the estimate
  kSandwich,             // raw plots without a noise model: H^-1 (sum J^T r r^T J) H^-1
  kSmootherPropagation,  // the raw noise propagated through the declared smoother and the fit
};
std::string_view UncertaintyMethodName(UncertaintyMethod m);  // "SANDWICH", ...

struct FitSummary {
  std::vector<Parameter> parameters;   // estimated, in Parameter order
  FullBias value = FullBias::Zero();   // estimates; the held parameters at their held values
  FullBias stddev = FullBias::Zero();  // zero for the held parameters
  ParameterMatrix covariance;          // parameters x parameters, in `parameters` order
  ParameterMatrix correlation;         // likewise, unit diagonal; with the extended report only
  UncertaintyMethod uncertainty = UncertaintyMethod::kNone;
  Orientation corrected;  // nominal + the angle biases
  // Of the Gauss-Newton normal matrix (the paper's fit without the extended report) or of the
  // column-normalised one (the extended report) at the estimate.
  double condition_number = 0.0;
  std::vector<std::string> warnings;

  // The paper's 3 x 3 Gauss-Newton normal matrix N at the estimate, m^2 / rad^2 (paper's route).
  Mat3 normal_matrix = Mat3::Zero();
  bool extended_report = false;  // FitOptions::ReportsExtended(): the extended fields are set

  Solver solver = Solver::kNelderMead;
  Loss loss = Loss::kSquared;
  double loss_scale = 0.0;  // the scale used (given or picked); 0 for the squared loss
  bool measurement_space = false;
  int evaluations = 0;  // cost evaluations (NM) or linearisations + trial costs (LM)
  int iterations = 0;   // LM iterations, NM restarts; 0 for the closed form and the paper's NM
  Termination termination = Termination::kFailure;
  std::string message;  // one human-readable line

  double cost_before = 0.0;  // sum rho(q) at the start: m^2, or unitless in measurement space
  double cost_after = 0.0;   // ... at the estimate (the paper's J at the estimate, m^2)
  // Position-space residuals |r_k| (metres) at the start and at the estimate, whatever the space.
  double rms_before_m = 0.0;
  double rms_after_m = 0.0;
  // Measurement space only: sqrt(sum |e_k|^2 / 3n), 1 for a perfect noise model.
  double rms_normalised_before = 0.0;
  double rms_normalised_after = 0.0;
  std::int64_t samples = 0;
  std::vector<TrackResidual> tracks;  // per track; residual_m on request (position space)
  std::vector<Outlier> outliers;      // with the extended report
  std::vector<FlaggedTrack> flagged_tracks;
  double time_s = 0.0;  // wall time of the call

  AngleBias bias() const { return value.head<3>(); }
  AngleBias bias_stddev() const { return stddev.head<3>(); }
  // The estimate may be used: finite, and not from a solver that failed or was stopped (FAILURE,
  // FORCED_STOP); ROUNDOFF_LIMITED keeps the best point found and is usable.
  bool usable() const;
};

}  // namespace radalign::core
