// The paper's route: the one-pass 3 x 3 reduction (SSE2 lanes), its objective, the closed form and
// SolveReduced (alignment_reduction.h).
#include "radalign/core/alignment_reduction.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <optional>
#include <vector>

#include "cost_models.h"
#include "reduction_internal.h"
#include "solvers.h"

namespace radalign::core {
void AlignmentReduction::Add(const Vec3& antenna_m, const Vec3& reference_m,
                             const Mat3& reference_rotation, double weight) {
  const Vec3 e = reference_rotation * antenna_m - reference_m;
  const Vec3 wa = weight * antenna_m;
  scatter.noalias() += wa * antenna_m.transpose();
  cross_error.noalias() += e * wa.transpose();
  objective_m2 += weight * e.squaredNorm();
  ++samples;
}

namespace {

// The one-pass sums run two samples a step, one per lane of a GCC vector (an SSE2 register on
// baseline x86-64; four lanes there would be split and spilled), with the lanes added in a fixed
// order at the end: the same operations in the same order whatever the layout the samples come in,
// so both layouts give the same bits.
constexpr std::size_t kLanes = 2;
using Lane = double __attribute__((vector_size(kLanes * sizeof(double))));
using LaneMask = std::int64_t __attribute__((vector_size(kLanes * sizeof(double))));

// Samples k .. k + count - 1 (count <= kLanes) in lanes: antenna a, reference b, and which are
// valid. Lanes past count hold zeros, which add nothing, and are valid.
struct SampleLanes {
  Lane a[3] = {}, b[3] = {};
  LaneMask valid = {};
};

// a = R p(u, v) per lane, as BiconicToAntenna does it; valid as IsValidBiconic and a finite b.
[[gnu::always_inline]] inline void BiconicLanes(const Lane& range, const Lane& u, const Lane& v,
                                                std::size_t count, SampleLanes* out) {
  Lane c2 = 1.0 - u * u - v * v;
  c2 = c2 > Lane{} ? c2 : Lane{};
  Lane x;
  for (std::size_t l = 0; l < kLanes; ++l) x[l] = std::sqrt(c2[l]);
  out->a[0] = range * x;
  out->a[1] = range * u;
  out->a[2] = range * v;
  LaneMask padding;
  for (std::size_t l = 0; l < kLanes; ++l) padding[l] = l < count ? 0 : -1;
  // x - x is 0 for a finite x and NaN for the others.
  const Lane zero = {};
  out->valid =
      padding | ((range - range == zero) & (u - u == zero) & (v - v == zero) & (range > zero) &
                 (u * u + v * v <= 1.0) & (out->b[0] - out->b[0] == zero) &
                 (out->b[1] - out->b[1] == zero) & (out->b[2] - out->b[2] == zero));
}

// Adds S, E and J of samples 0 .. n-1 to `out`; `load(k, count, lanes)` fills the lanes with
// samples k .. k + count - 1. The result is whether all were valid (without a branch, so that the
// loop stays tight; with an invalid sample the sums are void).
template <class Load>
bool Accumulate(std::size_t n, const Mat3& reference_rotation, Load load, AlignmentReduction* out) {
  double w[3][3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) w[i][j] = reference_rotation(i, j);
  }
  Lane s_sum[6] = {}, j_sum = {}, e_sum[3][3] = {};
  LaneMask valid = ~LaneMask{};
  for (std::size_t k = 0; k < n; k += kLanes) {
    SampleLanes x;
    load(k, std::min(kLanes, n - k), &x);
    valid &= x.valid;
    const Lane* a = x.a;
    s_sum[0] += a[0] * a[0];
    s_sum[1] += a[0] * a[1];
    s_sum[2] += a[0] * a[2];
    s_sum[3] += a[1] * a[1];
    s_sum[4] += a[1] * a[2];
    s_sum[5] += a[2] * a[2];
    Lane e[3];
    for (int i = 0; i < 3; ++i) e[i] = w[i][0] * a[0] + w[i][1] * a[1] + w[i][2] * a[2] - x.b[i];
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) e_sum[i][j] += e[i] * a[j];
    }
    j_sum += e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
  }
  const auto total = [](const Lane& v) {
    double sum = v[0];
    for (std::size_t l = 1; l < kLanes; ++l) sum += v[l];
    return sum;
  };
  Mat3 s;
  s << total(s_sum[0]), total(s_sum[1]), total(s_sum[2]), 0.0, total(s_sum[3]), total(s_sum[4]),
      0.0, 0.0, total(s_sum[5]);
  s(1, 0) = s(0, 1);
  s(2, 0) = s(0, 2);
  s(2, 1) = s(1, 2);
  Mat3 e_total;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) e_total(i, j) = total(e_sum[i][j]);
  }
  out->scatter += s;
  out->cross_error += e_total;
  out->objective_m2 += total(j_sum);
  out->samples += static_cast<std::int64_t>(n);
  bool all_valid = true;
  for (std::size_t l = 0; l < kLanes; ++l) all_valid &= valid[l] != 0;
  return all_valid;
}

}  // namespace

void AlignmentReduction::Add(std::span<const Vec3> antenna_m, std::span<const Vec3> reference_m,
                             const Mat3& reference_rotation) {
  Accumulate(
      antenna_m.size(), reference_rotation,
      [&](std::size_t k, std::size_t count, SampleLanes* x) {
        for (std::size_t l = 0; l < count; ++l) {
          for (int i = 0; i < 3; ++i) {
            x->a[i][l] = antenna_m[k + l][i];
            x->b[i][l] = reference_m[k + l][i];
          }
        }
        x->valid = ~LaneMask{};  // not checked here
      },
      this);
}

void AlignmentReduction::Merge(const AlignmentReduction& other) {
  scatter += other.scatter;
  cross_error += other.cross_error;
  objective_m2 += other.objective_m2;
  samples += other.samples;
}

AlignmentReduction AlignmentReduction::About(const Mat3& from_rotation,
                                             const Mat3& to_rotation) const {
  // With D = W2 - W: e2 = e + D a, so E2 = E + D S and J2 = J + 2 tr(D^T E) + tr(D^T D S).
  const Mat3 d = to_rotation - from_rotation;
  AlignmentReduction out = *this;
  out.cross_error = cross_error + d * scatter;
  out.objective_m2 = objective_m2 + 2.0 * (d.cwiseProduct(cross_error)).sum() +
                     ((d * scatter).cwiseProduct(d)).sum();
  return out;
}

ReducedObjective::ReducedObjective(const Orientation& nominal, const AlignmentReduction& about_w0,
                                   const Mat3& w0)
    : nominal_(nominal),
      reduction_(about_w0),
      w0_(w0),
      tilt_transpose_(EpsilonMatrix(nominal.epsilon_a_rad).transpose()),
      nominal_cs_{Eigen::Vector2d(std::cos(nominal.epsilon_rad), std::sin(nominal.epsilon_rad)),
                  Eigen::Vector2d(std::cos(nominal.tau_rad), std::sin(nominal.tau_rad)),
                  Eigen::Vector2d(std::cos(nominal.beta_a_rad), std::sin(nominal.beta_a_rad))} {}

namespace {

// cos and sin of (n + x) from those of n. Biases are small, and for |x| <= 0.05 rad the Taylor
// series to x^10 and x^11 are exact in double precision (the next terms are below 1e-24), which
// costs a fraction of a libm sincos; Nelder-Mead evaluates this about 200 times per fit.
Eigen::Vector2d AddAngle(const Eigen::Vector2d& n_cs, double nominal_rad, double x) {
  if (!(std::abs(x) <= 0.05)) return {std::cos(nominal_rad + x), std::sin(nominal_rad + x)};
  // Horner in x^2 with the coefficients 1/n! folded at compile time (a division chain is slow).
  constexpr double c2 = 1.0 / 2, c4 = 1.0 / 24, c6 = 1.0 / 720, c8 = 1.0 / 40320,
                   c10 = 1.0 / 3628800;
  constexpr double s3 = 1.0 / 6, s5 = 1.0 / 120, s7 = 1.0 / 5040, s9 = 1.0 / 362880,
                   s11 = 1.0 / 39916800;
  const double x2 = x * x;
  const double cos_x = 1.0 - x2 * (c2 - x2 * (c4 - x2 * (c6 - x2 * (c8 - x2 * c10))));
  const double sin_x = x * (1.0 - x2 * (s3 - x2 * (s5 - x2 * (s7 - x2 * (s9 - x2 * s11)))));
  return {n_cs[0] * cos_x - n_cs[1] * sin_x, n_cs[1] * cos_x + n_cs[0] * sin_x};
}

}  // namespace

double ReducedObjective::operator()(const AngleBias& theta) const {
  const Mat3 platform = PlatformMatrix(AddAngle(nominal_cs_[0], nominal_.epsilon_rad, theta[0]),
                                       AddAngle(nominal_cs_[1], nominal_.tau_rad, theta[1]),
                                       AddAngle(nominal_cs_[2], nominal_.beta_a_rad, theta[2]));
  const Mat3 d = platform.transpose() * tilt_transpose_ - w0_;  // A^T - W0
  return reduction_.objective_m2 + 2.0 * (d.cwiseProduct(reduction_.cross_error)).sum() +
         ((d * reduction_.scatter).cwiseProduct(d)).sum();
}

double WrapAngle(double rad) {
  constexpr double kTwoPi = 2.0 * std::numbers::pi;
  double w = std::remainder(rad, kTwoPi);  // in [-pi, pi]
  if (w <= -std::numbers::pi) w += kTwoPi;
  return w;
}

Vec3 PlatformAnglesFromMatrix(const Mat3& g) {
  const double tau = std::asin(std::clamp(g(1, 2), -1.0, 1.0));
  const double epsilon = std::atan2(-g(1, 0), g(1, 1));
  const double beta = std::atan2(g(0, 2), g(2, 2));
  return {epsilon, tau, beta};
}

AngleBias ClosedFormBias(const Orientation& nominal, const AlignmentReduction& about_nominal) {
  const Mat3 w_nominal = SiteToAntenna(nominal).transpose();
  // E = W S - M about W, so the attitude profile matrix M = sum w b a^T follows without a data
  // pass.
  const Mat3 m = w_nominal * about_nominal.scatter - about_nominal.cross_error;
  return internal::BiasOfRotation(nominal, nominal.epsilon_a_rad, internal::WahbaRotation(m));
}

Mat3 NormalMatrix(const Orientation& nominal, const AngleBias& theta, const Mat3& scatter) {
  // Residual r = A^T a - b, so dr/dtheta_i = dA_i^T a and N_ij = sum a^T dA_i dA_j^T a.
  const std::array<Mat3, 3> da = SiteToAntennaDerivatives(WithBias(nominal, theta));
  Mat3 n;
  for (int i = 0; i < 3; ++i) {
    for (int j = i; j < 3; ++j) {
      n(i, j) = n(j, i) = (da[i] * da[j].transpose() * scatter).trace();
    }
  }
  return n;
}

namespace {

struct NelderMeadData {
  const ReducedObjective* objective;
  int evaluations = 0;
};

double NelderMeadObjective(const std::vector<double>& x, std::vector<double>& /*grad*/,
                           void* data) {
  auto* d = static_cast<NelderMeadData*>(data);
  ++d->evaluations;
  return (*d->objective)(AngleBias(x[0], x[1], x[2]));
}

}  // namespace

namespace internal {

Mat3 GaussNewtonCovariance(const Mat3& normal, double objective_m2, std::int64_t samples) {
  const double dof = 3.0 * static_cast<double>(samples) - 3.0;
  const double sigma2 = std::max(objective_m2, 0.0) / dof;
  return sigma2 * normal.ldlt().solve(Mat3::Identity());
}

}  // namespace internal

StatusOr<FitSolution> SolveReduced(const Orientation& nominal,
                                   const AlignmentReduction& about_nominal,
                                   const FitOptions& options) {
  if (about_nominal.samples == 0) return Status::InvalidArgument("no samples");
  if (about_nominal.samples < 3) {
    return Status::FailedPrecondition("fewer than 3 usable samples (" +
                                      std::to_string(about_nominal.samples) + ")");
  }
  if (!about_nominal.scatter.allFinite() || !about_nominal.cross_error.allFinite() ||
      !std::isfinite(about_nominal.objective_m2)) {
    return Status::InvalidArgument("non-finite values in the samples");
  }
  FitSolution out;
  const AngleBias closed_form = ClosedFormBias(nominal, about_nominal);

  const Mat3 normal = NormalMatrix(nominal, closed_form, about_nominal.scatter);
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(normal, Eigen::EigenvaluesOnly);
  const double lambda_min = eig.eigenvalues()[0], lambda_max = eig.eigenvalues()[2];
  if (!(lambda_min > options.min_inverse_condition * lambda_max)) {
    char buf[200];
    std::snprintf(
        buf, sizeof buf,
        "degenerate geometry: the normal matrix is singular (eigenvalues %.3g .. %.3g m^2); "
        "the samples do not fix all three angles (e.g. all along one line of sight)",
        lambda_min, lambda_max);
    return Status::FailedPrecondition(buf);
  }
  out.condition_number = lambda_max / lambda_min;

  const Mat3 w_nominal = SiteToAntenna(nominal).transpose();
  const Mat3 w0 = SiteToAntenna(WithBias(nominal, closed_form)).transpose();
  const ReducedObjective objective(nominal, about_nominal.About(w_nominal, w0), w0);

  if (options.solver == Solver::kClosedForm) {
    out.bias = closed_form;
    out.termination = Termination::kClosedForm;
  } else if (options.solver == Solver::kLevenbergMarquardt) {
    // The one LM, from theta = 0 as Nelder-Mead, on the same expansion about W0.
    const internal::Columns cols(internal::PaperParameters());
    const internal::ReducedModel model(nominal, about_nominal.About(w_nominal, w0), w0, objective);
    FitOptions lm = options;
    lm.function_tolerance = options.paper_function_tolerance;
    const internal::Solution s =
        internal::LevenbergMarquardt(model, cols, FullBias::Zero(), lm, nullptr);
    out.bias = s.theta.head<3>();
    out.evaluations = s.evaluations;
    out.termination = s.termination;
  } else {
    NelderMeadData data{&objective};
    std::vector<double> x(3, 0.0);  // start at the nominal angles, as the paper
    double f = 0.0;
    const internal::NelderMeadSettings settings{.initial_step = options.paper_initial_step_rad,
                                                .x_tolerance = options.paper_x_tolerance_rad,
                                                .f_tolerance_rel = options.paper_f_tolerance_rel,
                                                .max_evaluations = options.paper_max_evaluations};
    // On ROUNDOFF_LIMITED, x holds the best point found.
    StatusOr<Termination> t = internal::RunNelderMead(NelderMeadObjective, &data, settings, &x, &f);
    if (!t.ok()) return t.status();
    out.termination = *t;
    out.bias = AngleBias(x[0], x[1], x[2]);
    out.evaluations = data.evaluations;
  }
  out.objective_m2 = objective(out.bias);
  out.normal_matrix = NormalMatrix(nominal, out.bias, about_nominal.scatter);
  out.covariance =
      internal::GaussNewtonCovariance(out.normal_matrix, out.objective_m2, about_nominal.samples);
  return out;
}

namespace internal {

bool ReduceTrack(const FitTrack& t, const Mat3& reference_rotation, AlignmentReduction* out) {
  return Accumulate(
      Samples(t), reference_rotation,
      [&t](std::size_t k, std::size_t count, SampleLanes* x) {
        Lane range = {}, u = {}, v = {};
        for (std::size_t l = 0; l < count; ++l) {
          const Biconic& radar = t.radar[k + l];
          range[l] = radar.range_m;
          u[l] = radar.sin_phi_b;
          v[l] = radar.sin_phi_h;
          for (int i = 0; i < 3; ++i) x->b[i][l] = t.reference_m[k + l][i];
        }
        BiconicLanes(range, u, v, count, x);
      },
      out);
}

bool ReduceTrack(const FitTrackColumns& t, const Mat3& reference_rotation,
                 AlignmentReduction* out) {
  // A whole step is one unaligned load per column.
  const auto column = [](std::span<const double> c, std::size_t k, std::size_t count, Lane* x) {
    if (count == kLanes) {
      std::memcpy(x, c.data() + k, sizeof(Lane));
    } else {
      std::memcpy(x, c.data() + k, count * sizeof(double));
    }
  };
  return Accumulate(
      Samples(t), reference_rotation,
      [&](std::size_t k, std::size_t count, SampleLanes* x) {
        Lane range = {}, u = {}, v = {};
        column(t.range_m, k, count, &range);
        column(t.sin_phi_b, k, count, &u);
        column(t.sin_phi_h, k, count, &v);
        column(t.ref_north_m, k, count, &x->b[0]);
        column(t.ref_up_m, k, count, &x->b[1]);
        column(t.ref_east_m, k, count, &x->b[2]);
        BiconicLanes(range, u, v, count, x);
      },
      out);
}

// J about `to` from the moments about `from` (AlignmentReduction::About), without a pass over the
// samples, when that is accurate: with Q = tr(D^T D S) its terms are bounded by M = (sqrt(J) +
// sqrt(Q))^2 and its rounding error is some tens of ulp of M, so J2 >= kMinShare M keeps J2 to
// about 1e-9 (ten of the sixteen digits; an RMS is read to four). The load benchmark's filtered
// tracks, whose errors the bias dominates, have J2 = 5e-4 to 1e-3 M; a nearly exact fit (noiseless
// data) cancels far more, and gets std::nullopt.
std::optional<double> ObjectiveAbout(const AlignmentReduction& about_from, const Mat3& from,
                                     const Mat3& to) {
  constexpr double kMinShare = 1e-6;
  const Mat3 d = to - from;
  const double q = ((d * about_from.scatter).cwiseProduct(d)).sum();
  const double bound = std::pow(std::sqrt(about_from.objective_m2) + std::sqrt(q), 2);
  const double j2 = about_from.About(from, to).objective_m2;
  if (!(j2 >= kMinShare * bound)) return std::nullopt;
  return j2;
}

}  // namespace internal
}  // namespace radalign::core
