#include "solvers.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

namespace radalign::core::internal {

namespace {

void AddStep(const Columns& cols, const ParameterVector& step, FullBias* theta) {
  for (int j = 0; j < cols.count; ++j) (*theta)[Index(cols.list[j])] += step[j];
}

Termination NloptTermination(nlopt::result r) {
  switch (r) {
    case nlopt::SUCCESS:
      return Termination::kSuccess;
    case nlopt::STOPVAL_REACHED:
      return Termination::kStopvalReached;
    case nlopt::FTOL_REACHED:
      return Termination::kFtolReached;
    case nlopt::XTOL_REACHED:
      return Termination::kXtolReached;
    case nlopt::MAXEVAL_REACHED:
      return Termination::kMaxevalReached;
    case nlopt::MAXTIME_REACHED:
      return Termination::kMaxtimeReached;
    default:
      return Termination::kFailure;
  }
}

struct NelderMeadData {
  const CostModel* model;
  const Columns* cols;
  const FullBias* origin;
  const ParameterVector* scale;
  int evaluations = 0;
  bool interrupted = false;  // a stop (interruption.h), carried across NLopt's C frames
};

double NelderMeadObjective(const std::vector<double>& x, std::vector<double>& /*grad*/,
                           void* data) {
  auto* d = static_cast<NelderMeadData*>(data);
  ++d->evaluations;
  FullBias theta = *d->origin;
  for (int j = 0; j < d->cols->count; ++j) {
    theta[Index(d->cols->list[j])] += x[j] * (*d->scale)[j];
  }
  try {
    return d->model->Cost(theta);
  } catch (const Interrupted&) {
    d->interrupted = true;
    throw nlopt::forced_stop();  // the one exception NLopt passes on as itself
  }
}

}  // namespace

std::string NameList(const std::vector<Parameter>& ps) {
  std::string s;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (i > 0) s += ", ";
    s += ParameterName(ps[i]);
  }
  return s;
}

Solution LevenbergMarquardt(const CostModel& model, const Columns& cols, const FullBias& start,
                            const FitOptions& options, const Linearisation* at_start) {
  Solution s;
  s.theta = start;
  ParameterVector g;
  ParameterMatrix h;
  double f = 0.0;
  if (at_start != nullptr) {
    f = at_start->f;
    g = at_start->g;
    h = at_start->h;
  } else {
    f = model.Linearize(s.theta, &g, &h);
    s.evaluations = 1;
  }
  double lambda = options.initial_damping;
  s.termination = Termination::kMaxIterations;
  bool fresh = true;  // g and h are new: test convergence on them
  for (s.iterations = 0; s.iterations < options.max_iterations;) {
    if (fresh) {
      // The Gauss-Newton model's best decrease, g^T H^-1 g (F = f + 2 g^T d + d^T H d).
      const double decrement = g.dot(h.ldlt().solve(g));
      if (std::isfinite(decrement) && decrement <= options.function_tolerance * f) {
        s.termination = Termination::kConvergedFunction;
        break;
      }
      fresh = false;
    }
    // Keep the damping positive on a near-flat column.
    const double d_floor = std::max(1e-15 * h.diagonal().maxCoeff(), 1e-300);
    const ParameterVector d = h.diagonal().cwiseMax(d_floor);
    ParameterMatrix damped = h;
    damped.diagonal() += lambda * d;
    const ParameterVector step = damped.ldlt().solve(-g);
    FullBias trial = s.theta;
    AddStep(cols, step, &trial);
    const double f_trial = step.allFinite() ? model.Cost(trial) : kInf;
    ++s.evaluations;
    // Scaled step against the scaled parameters: |D step| <= tol (|D theta| + tol).
    ParameterVector theta_est(cols.count);
    for (int j = 0; j < cols.count; ++j) theta_est[j] = trial[Index(cols.list[j])];
    const ParameterVector dsqrt = d.cwiseSqrt();
    const double scaled_step = dsqrt.cwiseProduct(step).norm();
    const double scaled_theta = dsqrt.cwiseProduct(theta_est).norm();
    const double tol = options.parameter_tolerance;
    if (f_trial < f) {
      ++s.iterations;
      s.theta = trial;
      f = model.Linearize(s.theta, &g, &h);
      ++s.evaluations;
      fresh = true;
      lambda = std::max(lambda / options.damping_factor, 1e-12);
      if (scaled_step <= tol * (scaled_theta + tol)) {
        s.termination = Termination::kConvergedParameter;
        break;
      }
    } else {
      // A tiny step that does not lower the cost: the cost is at its rounding floor.
      if (lambda <= 1e-2 && scaled_step <= 100.0 * tol * (scaled_theta + tol)) {
        s.termination = Termination::kConvergedParameter;
        break;
      }
      lambda *= options.damping_factor;
      if (lambda > 1e12) {
        s.termination = Termination::kNoFurtherDecrease;  // at the optimum to rounding
        break;
      }
    }
  }
  s.cost = f;
  s.linearised = true;
  s.h = h;
  return s;
}

StatusOr<Termination> RunNelderMead(nlopt::vfunc f, void* data, const NelderMeadSettings& settings,
                                    std::vector<double>* x, double* f_best) {
  nlopt::opt opt(nlopt::LN_NELDERMEAD, static_cast<unsigned>(x->size()));
  opt.set_min_objective(f, data);
  opt.set_initial_step(settings.initial_step);
  opt.set_xtol_abs(settings.x_tolerance);
  opt.set_ftol_rel(settings.f_tolerance_rel);
  opt.set_maxeval(settings.max_evaluations);
  try {
    return NloptTermination(opt.optimize(*x, *f_best));
  } catch (const nlopt::roundoff_limited&) {
    return Termination::kRoundoffLimited;
  } catch (const nlopt::forced_stop&) {
    return Termination::kForcedStop;
  } catch (const std::exception& e) {
    return Status::Internal(std::string("Nelder-Mead failed: ") + e.what());
  }
}

// moves the residual vector by the starting misfit sqrt(F0) (from the Gauss-Newton diagonal).
StatusOr<Solution> SolveNelderMead(const CostModel& model, const Columns& cols,
                                   const FullBias& start, const ParameterVector& scale,
                                   const FitOptions& options) {
  Solution s;
  s.theta = start;
  s.cost = model.Cost(start);
  s.evaluations = 1;
  const int n = cols.count;
  double step = options.initial_step;
  for (int restart = 0; restart < options.max_restarts; ++restart) {
    const int budget = options.max_evaluations - s.evaluations;
    if (budget <= 0) {
      s.termination = Termination::kMaxevalReached;
      break;
    }
    NelderMeadData data{&model, &cols, &s.theta, &scale};
    std::vector<double> x(n, 0.0);
    double f = s.cost;
    StatusOr<Termination> t = RunNelderMead(NelderMeadObjective, &data,
                                            {.initial_step = step,
                                             .x_tolerance = options.x_tolerance,
                                             .f_tolerance_rel = options.f_tolerance_rel,
                                             .max_evaluations = budget},
                                            &x, &f);
    if (data.interrupted) throw Interrupted{};
    if (!t.ok()) return t.status();
    s.termination = *t;
    if (*t == Termination::kRoundoffLimited || *t == Termination::kForcedStop) {
      f = NelderMeadObjective(x, x, &data);  // x holds the best point found
    }
    s.evaluations += data.evaluations;
    s.iterations = restart + 1;
    if (!(f < s.cost)) break;  // the restart found nothing better: done
    const double improvement = (s.cost - f) / std::max(s.cost, 1e-300);
    FullBias moved = s.theta;
    for (int j = 0; j < n; ++j) moved[Index(cols.list[j])] += x[j] * scale[j];
    s.theta = moved;
    s.cost = f;
    if (improvement < 1e-14 || s.termination == Termination::kMaxevalReached) break;
    step = std::max(step * options.restart_step_shrink, 1e3 * options.x_tolerance);
  }
  return s;
}

Mat3 WahbaRotation(const Mat3& m, double* signed_singular_sum) {
  const Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Mat3 u = svd.matrixU(), v = svd.matrixV();
  const double sign = (u * v.transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  if (signed_singular_sum != nullptr) {
    *signed_singular_sum = svd.singularValues().cwiseProduct(Vec3(1.0, 1.0, sign)).sum();
  }
  return u * Vec3(1.0, 1.0, sign).asDiagonal() * v.transpose();
}

AngleBias BiasOfRotation(const Orientation& nominal, double epsilon_a_rad, const Mat3& w) {
  const Mat3 g = EpsilonMatrix(epsilon_a_rad).transpose() * w.transpose();
  const Vec3 angles = PlatformAnglesFromMatrix(g);
  return {WrapAngle(angles[0] - nominal.epsilon_rad), WrapAngle(angles[1] - nominal.tau_rad),
          WrapAngle(angles[2] - nominal.beta_a_rad)};
}

// The closed forms from the moments: rotation (Wahba), + gain (Umeyama's scale), + site (Kabsch
// with centroids). Held range bias, time bias, gain and site enter the moments linearly.
StatusOr<Solution> SolveClosedForm(const Orientation& nominal, const Columns& cols,
                                   const FullBias& start, const Moments& z, const Mat3& w0) {
  const bool gain = cols.has(Parameter::kRangeGain);
  const bool site = cols.has(Parameter::kSiteNorth);
  const ModelPoint held = internal::MakeModelPoint(nominal, start);
  const double c_held = gain ? 1.0 : 1.0 / held.gain;
  // a'' = L_a z = c (a - dR p); b'' = L_b z = b(t - dt) - s = W0 a - e - dt v + dt^2/2 acc - s.
  CMatrix la = CMatrix::Zero(), lb = CMatrix::Zero();
  la.block<3, 3>(0, kA) = c_held * Mat3::Identity();
  la.block<3, 3>(0, kP) = -c_held * held.range_bias_m * Mat3::Identity();
  lb.block<3, 3>(0, kE) = -Mat3::Identity();
  lb.block<3, 3>(0, kA) = w0;
  lb.block<3, 3>(0, kV) = -held.time_bias_s * Mat3::Identity();
  lb.block<3, 3>(0, kAcc) = 0.5 * held.time_bias_s * held.time_bias_s * Mat3::Identity();
  if (!site) lb.col(kOne) = -held.site_m;
  const double n = z(kOne, kOne);
  Mat3 m = lb * z * la.transpose();  // sum b a^T
  Mat3 saa = la * z * la.transpose();
  const Vec3 sum_a = la * z.col(kOne), sum_b = lb * z.col(kOne);
  if (site) {
    m -= sum_b * sum_a.transpose() / n;
    saa -= sum_a * sum_a.transpose() / n;
  }
  double singular_sum = 0.0;
  const Mat3 w = WahbaRotation(m, &singular_sum);  // best A^T
  double scale = 1.0;
  if (gain) {
    const double denom = saa.trace();
    if (!(denom > 0.0)) return Status::FailedPrecondition("closed form: no spread in the samples");
    scale = singular_sum / denom;
  }
  Solution s;
  s.theta = start;
  s.theta.head<3>() =
      BiasOfRotation(nominal, nominal.epsilon_a_rad + start[Index(Parameter::kEpsilonA)], w);
  if (gain) s.theta[Index(Parameter::kRangeGain)] = 1.0 / scale - 1.0;
  if (site) {
    s.theta.segment<3>(Index(Parameter::kSiteNorth)) = (sum_b - scale * w * sum_a) / n;
  }
  s.termination = Termination::kClosedForm;
  return s;
}

Status ClosedFormApplies(const Columns& cols, const FitOptions& options) {
  const bool rotation =
      cols.has(Parameter::kEpsilon) && cols.has(Parameter::kTau) && cols.has(Parameter::kBetaA);
  const int site = cols.has(Parameter::kSiteNorth) + cols.has(Parameter::kSiteUp) +
                   cols.has(Parameter::kSiteEast);
  const bool others = cols.has(Parameter::kEpsilonA) || cols.has(Parameter::kRangeBias) ||
                      cols.has(Parameter::kTimeBias);
  if (!rotation || others || (site != 0 && site != 3)) {
    return Status::InvalidArgument(
        "solver: the closed form applies to EPSILON, TAU, BETA_A with optionally RANGE_GAIN and "
        "all three of SITE_NORTH, SITE_UP, SITE_EAST (not " +
        NameList(cols.list) + "); use LEVENBERG_MARQUARDT or NELDER_MEAD");
  }
  if (options.loss != Loss::kSquared || options.noise) {
    return Status::InvalidArgument(
        "solver: the closed form needs the squared loss and no noise model");
  }
  return Status::Ok();
}

}  // namespace radalign::core::internal
