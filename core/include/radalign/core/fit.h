// The alignment fit of (d_eps, d_tau, d_beta_a) (ALIGNMENT.md "Alignment fit"; paper 2.4, eq. 8).
//
// Given radar samples (R, u, v)_k in the radar's antenna frame and the reference site-frame
// positions b_k at the same instants, minimise J(theta) = sum_k w_k |A^T(nominal + theta) a_k -
// b_k|^2 with a_k = R_k p(u_k, v_k). eps_a is held at its nominal value.
//
// One pass: the data enter only through S = sum w a a^T, E = sum w (W a - b) a^T and J_W = sum w |W
// a - b|^2 about a reference rotation W. Expanding about W0 with D = A^T(theta) - W0 gives J = J0 +
// 2 tr(D^T E0) + tr(D^T D S): O(1) per evaluation and free of the catastrophic cancellation of the
// raw expansion. The data are reduced about the nominal A^T; the solvers re-expand about the
// closed-form optimum.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "radalign/core/frames.h"
#include "radalign/core/status.h"

namespace radalign::core {

// Sufficient statistics of the samples about a reference rotation W (site <- antenna).
struct AlignmentReduction {
  Mat3 scatter = Mat3::Zero();      // S = sum w a a^T, m^2
  Mat3 cross_error = Mat3::Zero();  // E = sum w (W a - b) a^T, m^2
  double objective_m2 = 0.0;        // J_W = sum w |W a - b|^2
  std::int64_t samples = 0;

  void Add(const Vec3& antenna_m, const Vec3& reference_m, const Mat3& reference_rotation,
           double weight = 1.0);
  // The same for whole arrays (equal sizes, unit weights); cheaper per sample, since the sums
  // stay in registers.
  void Add(std::span<const Vec3> antenna_m, std::span<const Vec3> reference_m,
           const Mat3& reference_rotation);
  void Merge(const AlignmentReduction& other);  // both about the same W
  // The same statistics about another rotation W2: E2 = E + (W2 - W) S, J2 likewise; no data pass.
  AlignmentReduction About(const Mat3& from_rotation, const Mat3& to_rotation) const;
};

// J(theta) from a reduction about W0 (see the header comment).
class ReducedObjective {
 public:
  ReducedObjective(const Orientation& nominal, const AlignmentReduction& about_w0, const Mat3& w0);
  double operator()(const AngleBias& theta) const;

 private:
  Orientation nominal_;
  AlignmentReduction reduction_;
  Mat3 w0_;
  Mat3 tilt_transpose_;  // A_eps_a^T: eps_a is not fitted
  // cos and sin of the nominal eps, tau, beta_a, to add the angles of theta to.
  std::array<Eigen::Vector2d, 3> nominal_cs_;
};

// kLevenbergMarquardt: Gauss-Newton steps with Marquardt's damping from the reduced statistics
// (gradient 2 tr(dW_i^T (E + D S)), normal matrix tr(dW_i^T dW_j S)); also O(1) per iteration.
enum class Solver { kNelderMead, kClosedForm, kLevenbergMarquardt };

struct FitOptions {
  Solver solver = Solver::kNelderMead;  // the paper's method
  double initial_step_rad = 1e-3;  // Nelder-Mead initial simplex step, of the order of the bias
  double x_tolerance_rad = 1e-11;  // Nelder-Mead stops when the simplex moves theta by less (abs)
  double f_tolerance_rel = 1e-15;  // ... or J by less than this fraction of J
  int max_evaluations = 20000;     // Nelder-Mead evaluation budget
  double min_inverse_condition =
      1e-12;  // refuse as degenerate when lambda_min / lambda_max is smaller
};

// The estimate from reduced statistics alone (what a Monte Carlo needs at each report time).
struct FitSolution {
  AngleBias bias = AngleBias::Zero();
  Mat3 covariance = Mat3::Zero();     // Gauss-Newton: sigma^2 N^-1, sigma^2 = J / (3n - 3)
  Mat3 normal_matrix = Mat3::Zero();  // N at the estimate, m^2 / rad^2
  double condition_number = 0.0;      // of the Gauss-Newton normal matrix N
  double objective_m2 = 0.0;          // J at the estimate
  int evaluations = 0;                // objective evaluations (0 for the closed form)
  std::string termination;  // XTOL_REACHED, FTOL_REACHED, MAXEVAL_REACHED, CLOSED_FORM, ...
};

// Needs >= 3 samples and a non-degenerate geometry; the reduction is about A^T(nominal).
StatusOr<FitSolution> SolveReduced(const Orientation& nominal,
                                   const AlignmentReduction& about_nominal,
                                   const FitOptions& options);

// Wahba/SVD optimum of the rotation, as the biases relative to `nominal` wrapped to (-pi, pi].
AngleBias ClosedFormBias(const Orientation& nominal, const AlignmentReduction& about_nominal);

// Gauss-Newton normal matrix N_ij = tr(dA_i dA_j^T S) at nominal + theta.
Mat3 NormalMatrix(const Orientation& nominal, const AngleBias& theta, const Mat3& scatter);

// Angles (eps, tau, beta_a) whose A_beta A_tau A_eps equals G (spec's extraction formulas).
Vec3 PlatformAnglesFromMatrix(const Mat3& g);
double WrapAngle(double rad);  // to (-pi, pi]

// One reference target's samples.
struct FitTrack {
  std::string target_id;
  std::vector<double> time_s;
  std::vector<Biconic> radar;     // smoothed (or raw) radar estimates in its antenna frame
  std::vector<Vec3> reference_m;  // true site-frame positions at the same instants
};

// The same samples as columns, as the API's messages carry them: a view of them, not a copy.
struct FitTrackColumns {
  std::string_view target_id;
  std::span<const double> range_m, sin_phi_b, sin_phi_h;      // radar, antenna frame
  std::span<const double> ref_north_m, ref_up_m, ref_east_m;  // reference, site frame
};

struct TrackResidual {
  std::string target_id;
  std::int64_t samples = 0;
  double rms_before_m = 0.0;     // RMS of |A^T(nominal) a - b|
  double rms_after_m = 0.0;      // RMS of |A^T(nominal + bias) a - b|
  std::vector<Vec3> residual_m;  // per sample at the estimate [north, up, east]; on request
};

struct FitSummary {
  FitSolution solution;
  AngleBias bias_stddev = AngleBias::Zero();  // sqrt(diag(covariance))
  Orientation corrected;                      // nominal + bias
  double rms_before_m = 0.0;
  double rms_after_m = 0.0;
  std::int64_t samples = 0;
  std::vector<TrackResidual> tracks;
  std::string message;  // one human-readable line
};

// Validates the samples (finite, R > 0, u^2 + v^2 <= 1, equal lengths) and fits.
StatusOr<FitSummary> FitAlignment(const Orientation& nominal, const std::vector<FitTrack>& tracks,
                                  const FitOptions& options, bool include_residuals);
// The same fit of the same samples read in place: the same answer, bit for bit.
StatusOr<FitSummary> FitAlignment(const Orientation& nominal,
                                  std::span<const FitTrackColumns> tracks,
                                  const FitOptions& options, bool include_residuals);

}  // namespace radalign::core
