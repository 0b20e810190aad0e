// The fit's solvers, one of each (fit.h "Solvers"): Levenberg-Marquardt on any cost model, the
// Nelder-Mead driver over NLopt (the paper's single run and the extended model's restarts), and
// Wahba/Kabsch/Umeyama (the paper's reduction and the extended moments).
#pragma once

#include <nlopt.hpp>
#include <string>
#include <vector>

#include "cost_models.h"

namespace radalign::core::internal {

struct Solution {
  FullBias theta = FullBias::Zero();
  double cost = 0.0;
  bool linearised = false;  // h holds the Gauss-Newton matrix at theta (LM)
  ParameterMatrix h;
  int evaluations = 0;
  int iterations = 0;
  Termination termination = Termination::kFailure;
};

// A cost model's value, g and H at one point.
struct Linearisation {
  double f = 0.0;
  ParameterVector g;
  ParameterMatrix h;
};

// Marquardt's damping on the model's Gauss-Newton matrix from `start`, with the LM settings of
// `options`; `at_start` is the model's linearisation at `start` when the caller has it already.
Solution LevenbergMarquardt(const CostModel& model, const Columns& cols, const FullBias& start,
                            const FitOptions& options, const Linearisation* at_start);

// One NLopt LN_NELDERMEAD run of f(x, data) from *x; *x and *f hold the best point found, also on
// ROUNDOFF_LIMITED and FORCED_STOP (then *f is not set: evaluate it). Other NLopt failures are
// kInternal.
struct NelderMeadSettings {
  double initial_step = 0.0;
  double x_tolerance = 0.0;      // absolute
  double f_tolerance_rel = 0.0;  // relative change of f
  int max_evaluations = 0;
};
StatusOr<Termination> RunNelderMead(nlopt::vfunc f, void* data, const NelderMeadSettings& settings,
                                    std::vector<double>* x, double* f_best);

// The extended model's Nelder-Mead: scaled variables theta = start + scale .* x, restarted from its
// best point until it stops improving (fit.h "Solvers").
StatusOr<Solution> SolveNelderMead(const CostModel& model, const Columns& cols,
                                   const FullBias& start, const ParameterVector& scale,
                                   const FitOptions& options);

// Wahba: the proper rotation W minimising sum |W a - b|^2 from the attitude profile matrix M = sum
// b a^T (Kabsch with centred sums). `signed_singular_sum`, if given, gets s1 + s2 + sign s3, the
// numerator of Umeyama's scale.
Mat3 WahbaRotation(const Mat3& m, double* signed_singular_sum = nullptr);
// The angle biases of the best A^T = W relative to `nominal` with eps_a at `epsilon_a_rad`,
// wrapped to (-pi, pi].
AngleBias BiasOfRotation(const Orientation& nominal, double epsilon_a_rad, const Mat3& w);

// The closed forms from the moments: rotation (Wahba), + gain (Umeyama's scale), + site (Kabsch
// with centroids). Held range bias, time bias, gain and site enter the moments linearly.
StatusOr<Solution> SolveClosedForm(const Orientation& nominal, const Columns& cols,
                                   const FullBias& start, const Moments& z, const Mat3& w0);
// InvalidArgument unless the closed form applies to the set and options.
Status ClosedFormApplies(const Columns& cols, const FitOptions& options);

std::string NameList(const std::vector<Parameter>& ps);

}  // namespace radalign::core::internal
