// The paper's fit of (d_eps, d_tau, d_beta_a) on reduced statistics (ALIGNMENT.md "Alignment fit";
// paper 2.4, eq. 8): the cost model of the paper's route of the one fit (fit.h).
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
//
// The reduction is the rotation block of the extended model's 16 x 16 moments (fit.h "One pass"):
// with z = [W a - b; a; ...], S = Z[a, a], E = Z[W a - b, a] and J_W = tr Z[W a - b, W a - b].
// It is kept on its own 3 x 3 form for the paper's hot path.
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "radalign/core/fit_options.h"
#include "radalign/core/fit_summary.h"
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

// The estimate from reduced statistics alone (what a Monte Carlo needs at each report time).
struct FitSolution {
  AngleBias bias = AngleBias::Zero();
  Mat3 covariance = Mat3::Zero();     // Gauss-Newton: sigma^2 N^-1, sigma^2 = J / (3n - 3)
  Mat3 normal_matrix = Mat3::Zero();  // N at the estimate, m^2 / rad^2
  double condition_number = 0.0;      // of the Gauss-Newton normal matrix N
  double objective_m2 = 0.0;          // J at the estimate
  int evaluations = 0;                // objective evaluations (0 for the closed form)
  Termination termination = Termination::kFailure;
};

// Needs >= 3 samples and a non-degenerate geometry; the reduction is about A^T(nominal). Reads the
// solver, the paper_* Nelder-Mead settings, min_inverse_condition and the LM settings of
// `options`; its parameter set, loss and noise are the paper's whatever they say.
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

}  // namespace radalign::core
