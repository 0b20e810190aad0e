// The fit of the extended bias model (ALIGNMENT.md "The extended bias model"; API.md "Extended
// model"; issue 4).
//
// theta is a FullBias (bias_model.h): the four angle biases, range bias dR and gain k, time bias dt
// and site offset s. Any subset is estimated; the others are held at options.initial. Two spaces:
//
// Position space (no noise model; smoothed or raw input), per sample k of a track
//   r_k(theta) = A^T(nominal + angles) ((R_k - dR) / (1 + k)) p(u_k, v_k) + s - b(t_k - dt)
// in metres, site frame [north, up, east].
//
// Measurement space (options.noise set: maximum likelihood for raw plots), per sample
//   y_k = b(t_k - dt) - s,  x_k = A(nominal + angles) y_k,
//   h_k = ((1 + k)|x_k| + dR, x_k[1] / |x_k|, x_k[2] / |x_k|),
//   e_k = diag(1/sigma_R, 1/sigma_u, 1/sigma_v) (z_k - h_k),   z_k = (R, u, v) measured,
// unitless. With Gaussian noise, minimising sum |e_k|^2 is maximum likelihood and reaches the
// extended CRLB (crlb.h) asymptotically.
//
// The reference as a function of time. The wire carries references sampled at the radar's stamps
// only, so b(t_k - dt) = b_k - dt bdot_k + dt^2/2 bddot_k, with bdot_k and bddot_k from the
// quadratic through sample k and its two neighbours (the first and last three samples at the ends).
// This is exact for the straight-line targets of the scenario at any dt, and second order in dt
// otherwise. It needs >= 3 samples per track with strictly increasing time_s whenever dt is
// estimated or held non-zero.
//
// Loss. Per sample on the squared residual norm q = |r_k|^2 (or |e_k|^2): squared q; Huber
// q <= c^2 ? q : 2c sqrt(q) - c^2; Cauchy c^2 log(1 + q/c^2). The weight of a sample is rho'(q):
// Huber min(1, c/|r|), Cauchy 1 / (1 + q/c^2). The scale c is in metres (position space) or in
// standard deviations (measurement space); loss_scale <= 0 picks it from the data: c = 2.5 x the
// median residual norm at the start, fitted, then re-estimated once at that estimate and refitted
// (for Gaussian residuals with sigma per component, the median of |r| is 1.54 sigma, so c = 3.8
// sigma: 0.2% of clean samples lie beyond it). A sample whose final weight is below
// outlier_weight (0.5: |r| > 2c for Huber, > c for Cauchy) is reported as an outlier. A track is
// flagged, by target id, when most of its samples are outliers: a different target, or the
// reference of another one. With the squared loss the same rule is applied for the report only,
// with the Cauchy weights at the automatic scale.
//
// Solvers (Solver in fit.h), all minimising the same cost:
// - kLevenbergMarquardt: analytic Jacobians, Marquardt's diagonal damping, normal equations by
//   LDLT. A robust loss is handled inside LM (IRLS weights in the Gauss-Newton matrix, exact
//   gradient of the robust cost).
// - kNelderMead: NLopt LN_NELDERMEAD over the parameters scaled so that a unit step moves the RMS
//   residual by about the starting RMS residual; restarted from its best point until it stops
//   improving.
// - kClosedForm: squared loss in position space only, for {EPSILON, TAU, BETA_A} (Wahba), plus
//   RANGE_GAIN (Umeyama's scale), plus all three SITE_* (Kabsch with centroids); held parameters
//   enter the moments. Other sets are refused with InvalidArgument.
//
// One pass. In position space with the squared loss, r_k = C(theta) z_k is linear in the
// per-sample vector z_k = [W0 a_k - b_k; a_k; p_k; bdot_k; bddot_k; 1] (16 entries, W0 the
// starting A^T), so the cost sum |r_k|^2 = tr(C Z C^T), its gradient and Gauss-Newton matrix
// follow from the 16 x 16 moments Z = sum z_k z_k^T: every parameter set reduces to one pass over
// the samples and O(1) per evaluation (the closed forms read the same moments). The reduction does
// NOT hold for a robust loss (the weights depend on the residuals) or in measurement space (the
// biconic map is nonlinear in the data): there every LM iteration and every Nelder-Mead evaluation
// walks the samples.
//
// The paper's fit (parameters empty or {EPSILON, TAU, BETA_A}, squared loss, no noise model,
// Nelder-Mead or closed form, initial zero) goes through FitAlignment (fit.h) and gives its
// results exactly; the observability thresholds (on its normal matrix at the estimate, column-
// normalised) and the outlier report (from its residuals) of this header apply to it as well.
//
// Observability. The Jacobian's columns are normalised to unit length (N~ = D N D with N = sum
// J^T J at the start and D = diag(N)^-1/2, so that units do not matter) and the condition number
// of N~ (the square of the scaled Jacobian's) decides: above refuse_condition (1e10) the set is
// refused with FailedPrecondition naming the parameters of the near-null directions (for example
// EPSILON_A with EPSILON, TAU and BETA_A: a fourth rotation); above warn_condition (1e4) it is
// fitted with a warning that gives the condition number and the most dependent parameters. A
// parameter with no effect at all (a zero column) is refused by name.
//
// Uncertainty. With a noise model: covariance = (sum w_k J_k^T J_k)^-1, the inverse Fisher
// information at the estimate (whitened residuals). Without: sigma^2 (sum w_k J_k^T J_k)^-1 with
// sigma^2 = sum w_k |r_k|^2 / (3 sum w_k - P), the Gauss-Newton covariance with the residual
// variance (w_k = 1 for the squared loss).
//
// Reentrant: no shared state; Monte Carlo workers may call FitExtended concurrently.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "radalign/core/bias_model.h"
#include "radalign/core/crlb.h"
#include "radalign/core/fit.h"
#include "radalign/core/frames.h"
#include "radalign/core/scenario.h"
#include "radalign/core/status.h"

namespace radalign::core {

enum class Loss { kSquared, kHuber, kCauchy };

struct ExtendedFitOptions {
  // The parameters to estimate, in any order; empty = the paper's EPSILON, TAU, BETA_A.
  std::vector<Parameter> parameters;
  Solver solver = Solver::kNelderMead;  // the paper's method
  Loss loss = Loss::kSquared;
  // Loss scale c: metres in position space, standard deviations in measurement space; <= 0 picks
  // it from the data (see the header comment).
  double loss_scale = 0.0;
  // Set: maximum likelihood in measurement space (R, u, v), residuals weighted by 1/sigma.
  std::optional<MeasurementNoise> noise;
  // Start of the estimated parameters and the value of the held ones (units of bias_model.h).
  FullBias initial = FullBias::Zero();

  // The paper's fit (the default route, see the header comment): its Nelder-Mead step and
  // tolerances. Its `solver` is ignored: `solver` above decides.
  FitOptions paper_fit;

  // Levenberg-Marquardt.
  int max_iterations = 100;
  // Converged when the step is small in scaled units: |D step| <= tol (|D theta| + tol), D =
  // sqrt(diag) of the Gauss-Newton matrix (each parameter in residual units) ...
  double parameter_tolerance = 1e-10;
  // ... or the Gauss-Newton model predicts a decrease (g^T H^-1 g) below this fraction of the
  // cost: the estimate is then within sqrt(3 n tol) standard deviations of the optimum.
  double function_tolerance = 1e-15;

  // Nelder-Mead (in the scaled units of the header comment).
  double initial_step = 1.0;
  double x_tolerance = 1e-11;      // absolute, scaled units
  double f_tolerance_rel = 1e-16;  // relative change of the cost
  int max_evaluations = 50000;     // over all restarts

  // Observability thresholds on the condition number of the column-normalised normal matrix.
  double refuse_condition = 1e10;
  double warn_condition = 1e4;

  // A sample with a final loss weight below this is reported as an outlier.
  double outlier_weight = 0.5;
  bool include_residuals = false;  // per-sample position residuals in the tracks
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

struct ExtendedFitSummary {
  std::vector<Parameter> parameters;   // estimated, in Parameter order
  FullBias value = FullBias::Zero();   // estimates; the held parameters at their held values
  FullBias stddev = FullBias::Zero();  // zero for the held parameters
  ParameterMatrix covariance;          // parameters x parameters, in `parameters` order
  ParameterMatrix correlation;         // likewise, unit diagonal
  Orientation corrected;               // nominal + the angle biases
  double condition_number = 0.0;       // of the column-normalised normal matrix at the estimate
  std::vector<std::string> warnings;

  Solver solver = Solver::kNelderMead;
  Loss loss = Loss::kSquared;
  double loss_scale = 0.0;  // the scale used (given or picked); 0 for the squared loss
  bool measurement_space = false;
  int evaluations = 0;      // cost evaluations (NM) or linearisations + trial costs (LM)
  int iterations = 0;       // LM iterations, NM restarts; 0 for the closed form
  std::string termination;  // CONVERGED_PARAMETER, CONVERGED_FUNCTION, NO_FURTHER_DECREASE,
                            // MAX_ITERATIONS, XTOL_REACHED, FTOL_REACHED, MAXEVAL_REACHED,
                            // ROUNDOFF_LIMITED, FORCED_STOP, CLOSED_FORM
  std::string message;      // one human-readable line

  double cost_before = 0.0;  // sum rho(q) at the start: m^2, or unitless in measurement space
  double cost_after = 0.0;   // ... at the estimate
  // Position-space residuals |r_k| (metres) at the start and at the estimate, whatever the space.
  double rms_before_m = 0.0;
  double rms_after_m = 0.0;
  // Measurement space only: sqrt(sum |e_k|^2 / 3n), 1 for a perfect noise model.
  double rms_normalised_before = 0.0;
  double rms_normalised_after = 0.0;
  std::int64_t samples = 0;
  std::vector<TrackResidual> tracks;  // per track; residual_m on request (position space)
  std::vector<Outlier> outliers;
  std::vector<FlaggedTrack> flagged_tracks;
  double time_s = 0.0;  // wall time of the call
};

// Validates the tracks (as FitAlignment, plus time_s when the time bias is in play) and the
// options, checks observability and fits.
StatusOr<ExtendedFitSummary> FitExtended(const Orientation& nominal,
                                         const std::vector<FitTrack>& tracks,
                                         const ExtendedFitOptions& options);

// The radar's noiseless measurement of a target under the full model: `position_site_m` is where
// the target was when the sample was taken (the stamp minus dt). biconic(A(nominal + angles)(r -
// s)) with R -> (1 + k) R + dR. For the simulation, so that it and the fit share one convention.
Biconic MeasureWithBias(const Orientation& nominal, const FullBias& bias,
                        const Vec3& position_site_m);

// One sample's residual and its analytic Jacobian over the whole FullBias (3 x kParameterCount),
// as the solvers use them: position space in metres, or measurement space whitened by `noise`.
// `velocity_mps` and `acceleration_mps2` are the reference's at the stamp.
struct SampleLinearisation {
  Vec3 residual = Vec3::Zero();
  Eigen::Matrix<double, 3, kParameterCount> jacobian =
      Eigen::Matrix<double, 3, kParameterCount>::Zero();
};
SampleLinearisation LinearisePosition(const Orientation& nominal, const FullBias& theta,
                                      const Biconic& measured, const Vec3& reference_site_m,
                                      const Vec3& velocity_mps, const Vec3& acceleration_mps2);
SampleLinearisation LineariseMeasurement(const Orientation& nominal, const FullBias& theta,
                                         const MeasurementNoise& noise, const Biconic& measured,
                                         const Vec3& reference_site_m, const Vec3& velocity_mps,
                                         const Vec3& acceleration_mps2);

}  // namespace radalign::core
