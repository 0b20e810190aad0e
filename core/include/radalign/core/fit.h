// The one fit of the radar's biases (ALIGNMENT.md "Alignment fit", "The extended bias model";
// API.md "Extended model"; paper 2.4, eq. 8; issues 4 and 10): core::Fit.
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
// Solvers (Solver in fit_options.h), all minimising the same cost, one implementation each:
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
// The paper's fit (FitOptions::IsPaperModel: parameters empty or {EPSILON, TAU, BETA_A}, squared
// loss, no noise model, Nelder-Mead or closed form, initial zero) runs on the 3 x 3 reduction
// (alignment_reduction.h) and gives its results exactly. With the parameters named, the
// observability thresholds (on its normal matrix at the estimate, column-normalised) and the
// outlier report (from its residuals) of this header apply to it as well; with them left empty,
// the summary is the paper's alone (FitOptions::ReportsExtended).
//
// Observability. The Jacobian's columns are normalised to unit length (N~ = D N D with N = sum
// J^T J at the start and D = diag(N)^-1/2, so that units do not matter) and the condition number
// of N~ (the square of the scaled Jacobian's) decides: above refuse_condition (1e10) the set is
// refused with FailedPrecondition naming the parameters of the near-null directions (for example
// EPSILON_A with EPSILON, TAU and BETA_A: a fourth rotation); above warn_condition (1e4) it is
// fitted with a warning that gives the condition number and the most dependent parameters. A
// parameter with no effect at all (a zero column) is refused by name.
//
// Uncertainty (FitSummary::uncertainty; issue 12). Every reported stddev is calibrated against
// the Monte Carlo (tests/core/uncertainty_test.cc) or absent, by options.samples:
// - Measurement space (a noise model, kRaw): the inverse Fisher information (sum w_k J_k^T J_k)^-1
//   at the estimate (kFisherInformation).
// - kRaw without a noise model: the sandwich H^-1 (sum_k w_k^2 J_k^T r_k r_k^T J_k) H^-1 x 3n / (3n
//   - P), H = sum w_k J_k^T J_k (kSandwich). The Gauss-Newton sigma^2 H^-1 with one isotropic
//   sigma^2 read 20% low: a rotation moves a point across its line of sight, where the noise is
//   R sigma_u (200 m at 100 km), while sigma^2 averages in the range noise (50 m).
// - kForwardFilter, kRtsSmoother with smoother_noise: the raw noise propagated through the
//   declared smoother and the fit (kSmootherPropagation, uncertainty.cc). A smoothed track's
//   errors are small and correlated along the whole track, so the residual scatter says nothing
//   of the estimate's error (it read 10 to 30 times too small).
// - kUnknownSmoother, or a declared smoother without its noise: none (kNone; stddev and
//   covariance zero, the correlation that of the Gauss-Newton matrix).
// The fit itself is the same whatever the origin: only the reported uncertainty differs.
//
// Interruption. options.stop_requested, when set, is polled at every track and every 16384
// samples of each pass over the samples (the per-sample cost and Jacobian in every solver step, the
// moments, the report); once it returns true, Fit returns kCancelled ("fit stopped ...") within
// about a millisecond of work. The one-pass reductions of the paper's route are polled between
// tracks: a pass over the largest request the API admits takes milliseconds.
//
// Reentrant: no shared state; Monte Carlo workers may call Fit concurrently.
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "radalign/core/alignment_reduction.h"
#include "radalign/core/bias_model.h"
#include "radalign/core/fit_options.h"
#include "radalign/core/fit_summary.h"
#include "radalign/core/frames.h"
#include "radalign/core/status.h"

namespace radalign::core {

// One reference target's samples.
struct FitTrack {
  std::string target_id;
  std::vector<double> time_s;     // stamps; may be empty unless the time bias is in play
  std::vector<Biconic> radar;     // smoothed (or raw) radar estimates in its antenna frame
  std::vector<Vec3> reference_m;  // true site-frame positions at the same instants
};

// The same samples as columns, as the API's messages carry them: a view of them, not a copy.
struct FitTrackColumns {
  std::string_view target_id;
  std::span<const double> time_s;                             // as FitTrack::time_s
  std::span<const double> range_m, sin_phi_b, sin_phi_h;      // radar, antenna frame
  std::span<const double> ref_north_m, ref_up_m, ref_east_m;  // reference, site frame
};

// Preconditions, checked cheaply (the paper's route in its one pass): the options Validate(); every
// sample finite with R > 0 and u^2 + v^2 <= 1; a track's columns of equal lengths; with the time
// bias in play, >= 3 strictly increasing finite stamps per track. A sample that breaks one gives
// kInvalidArgument with its SampleLocation (status.h) and a message without a path.
StatusOr<FitSummary> Fit(const Orientation& nominal, std::span<const FitTrack> tracks,
                         const FitOptions& options);
// The same fit of the same samples read in place: the same answer, bit for bit.
StatusOr<FitSummary> Fit(const Orientation& nominal, std::span<const FitTrackColumns> tracks,
                         const FitOptions& options);

}  // namespace radalign::core
