// What steers the one fit (fit.h): the parameter set, the solver, the loss, the noise model and
// every solver setting, with the defaults the tests and the shared vectors were made with. Units:
// angles radians, lengths metres; the extended Nelder-Mead works in scaled units (fit.h
// "Solvers"). In the style of Ceres' Solver::Options: default member initialisers, one comment a
// field, and Validate() (Ceres' IsValid) naming the first bad field.
//
// The paper's route (IsPaperModel) and the extended model's use different Nelder-Mead settings for
// the same knobs, because they run in different variables (radians of three angles vs scaled units
// of any set): both are kept, the paper's in the fields named paper_*.
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include "radalign/core/bias_model.h"
#include "radalign/core/measurement_noise.h"
#include "radalign/core/status.h"

namespace radalign::core {

// kNelderMead: NLopt LN_NELDERMEAD (the paper's method). kClosedForm: Wahba/Kabsch/Umeyama from
// the moments. kLevenbergMarquardt: Gauss-Newton steps with Marquardt's diagonal damping.
enum class Solver { kNelderMead, kClosedForm, kLevenbergMarquardt };

enum class Loss { kSquared, kHuber, kCauchy };

// How the tracks' samples were made, which decides the reported uncertainty (fit.h
// "Uncertainty").
enum class SampleOrigin {
  kRaw,              // raw plots: independent errors
  kUnknownSmoother,  // smoothed by a filter that is not declared: no stddev
  kForwardFilter,    // tracker.h's forward EKF; each track starts at the filter's first estimate
  kRtsSmoother,      // tracker.h's RTS smoother over each track as given
};
// kForwardFilter or kRtsSmoother: the samples say which smoother made them.
inline bool DeclaresSmoother(SampleOrigin s) {
  return s == SampleOrigin::kForwardFilter || s == SampleOrigin::kRtsSmoother;
}

struct FitOptions {
  // The parameters to estimate, in any order; empty = the paper's EPSILON, TAU, BETA_A.
  std::vector<Parameter> parameters;
  Solver solver = Solver::kNelderMead;  // the paper's method
  Loss loss = Loss::kSquared;
  // Loss scale c: metres in position space, standard deviations in measurement space; <= 0 picks
  // it from the data (fit.h "Loss").
  double loss_scale = 0.0;
  // Set: maximum likelihood in measurement space (R, u, v), residuals weighted by 1/sigma.
  std::optional<MeasurementNoise> noise;
  SampleOrigin samples = SampleOrigin::kRaw;
  // kForwardFilter and kRtsSmoother: the raw plots' noise behind the tracks (without it no stddev
  // is reported) and the filter's white-noise acceleration q (tracker.h).
  std::optional<MeasurementNoise> smoother_noise;
  double smoother_process_noise_m2_per_s3 = 1e-6;
  // Start of the estimated parameters and the value of the held ones (units of bias_model.h).
  FullBias initial = FullBias::Zero();
  bool include_residuals = false;  // per-sample position residuals in the tracks
  // Polled between blocks of samples (fit.h "Interruption"): once it returns true the fit stops
  // with kCancelled. Empty: never polled. The service passes its call's deadline and cancellation.
  std::function<bool()> stop_requested;

  // --- the paper's route: Nelder-Mead over the three angles in radians, from zero ---
  double paper_initial_step_rad = 1e-3;  // initial simplex step, of the order of the bias
  double paper_x_tolerance_rad = 1e-11;  // stop when the simplex moves theta by less (abs)
  double paper_f_tolerance_rel = 1e-15;  // ... or J by less than this fraction of J
  int paper_max_evaluations = 20000;     // evaluation budget
  // Refuse as degenerate when lambda_min / lambda_max of the 3 x 3 normal matrix is smaller.
  double min_inverse_condition = 1e-12;

  // --- Levenberg-Marquardt (both routes) ---
  int max_iterations = 100;  // accepted steps
  // Converged when the step is small in scaled units: |D step| <= tol (|D theta| + tol), D =
  // sqrt(diag) of the Gauss-Newton matrix (each parameter in residual units) ...
  double parameter_tolerance = 1e-10;
  // ... or the Gauss-Newton model predicts a decrease (g^T H^-1 g) below this fraction of the
  // cost: the estimate is then within sqrt(3 n tol) standard deviations of the optimum.
  double function_tolerance = 1e-15;
  // Marquardt's damping lambda (H + lambda diag(H)): its start, unitless, small enough that the
  // first step is nearly Gauss-Newton's; divided by the factor after a success, multiplied after a
  // failure (Marquardt 1963: 10).
  double initial_damping = 1e-4;
  double damping_factor = 10.0;
  // The paper's route (SolveReduced) in place of function_tolerance: its cost is O(1), so LM runs
  // on to the step test (parameter_tolerance), as the paper's reduced LM always did; 0 = off.
  double paper_function_tolerance = 0.0;

  // --- Nelder-Mead of the extended model (in the scaled units of fit.h "Solvers") ---
  double initial_step = 1.0;
  double x_tolerance = 1e-11;      // absolute, scaled units
  double f_tolerance_rel = 1e-16;  // relative change of the cost
  int max_evaluations = 50000;     // over all restarts
  // Restarted from its best point (a collapsed simplex can stall off the optimum) at most this
  // many runs, each with the step shrunk by this factor (the optimum is nearer than at the start).
  int max_restarts = 6;
  double restart_step_shrink = 0.1;

  // --- observability, on the condition number of the column-normalised normal matrix ---
  double refuse_condition = 1e10;  // refused above, naming the near-null direction
  double warn_condition = 1e4;     // warned above
  // A parameter is "involved" in a weak direction when its eigenvector component is at least
  // this fraction of the largest (unit-free: the columns are normalised) ...
  double dependent_component = 0.1;
  // ... and is printed in the direction when at least this fraction.
  double direction_component = 0.05;

  // --- report ---
  // A sample with a final loss weight below this is reported as an outlier (0.5: |r| > 2c for
  // Huber, > c for Cauchy).
  double outlier_weight = 0.5;
  // A track is flagged when more than this fraction of its samples are outliers: most of them,
  // so a different target or the reference of another one.
  double flagged_track_fraction = 0.5;

  // Ok, or InvalidArgument naming the first bad field.
  Status Validate() const;
  // The paper's model and method: the three angles (parameters empty or exactly those), squared
  // loss, no noise model, Nelder-Mead or the closed form, a zero start. It runs on the 3 x 3
  // reduction (alignment_reduction.h), bit for bit the paper's fit.
  bool IsPaperModel() const;
  // The extended model's report (estimates, correlation, observability warnings, outliers) is
  // made unless this is the paper's fit with the parameters left empty.
  bool ReportsExtended() const { return !parameters.empty() || !IsPaperModel(); }
  // A declared smoother with its raw noise: the stddev is propagated through it (fit.h
  // "Uncertainty"), which needs every track stamped.
  bool PropagatesSmootherNoise() const {
    return DeclaresSmoother(samples) && smoother_noise.has_value();
  }
};

}  // namespace radalign::core
