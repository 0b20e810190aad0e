// The reported uncertainty of a position-space fit (uncertainty.h; fit.h "Uncertainty").
//
// Propagation through the declared smoother. The tracker (tracker.h) is an EKF; linearised about
// its trajectory, its error e_j = x^_j - x_j obeys
//   e_j = A_j e_{j-1} + K_j w_j - (I - K_j H) v_j,   A_j = (I - K_j H) F_j,
// with w_j the plot's noise (covariance R) and v_j the process noise (Q_j), and the RTS smoother's
//   e^s_j = (I - C_j F_{j+1}) e_j + C_j e^s_{j+1} + C_j v_{j+1}.
// The fit moves by y = sum_j L_j e^s_j (L_j = B_j H, B_j = w_j J_j^T dr_j/ds_j), so one forward
// sweep folds the smoother into coefficients E_j of the filter's errors, one backward (adjoint)
// sweep folds the filter into coefficients of w_j and v_j, and Cov(y) is their sum of squares:
// O(n) 6 x 6 products a track. The filter's gains are not on the wire; they are rebuilt by
// running the declared filter over the track itself (its covariance recursion depends on the data
// only through the Jacobians, evaluated here at the smoothed trajectory instead of at the
// filter's own estimates, a second-order difference), after a virtual plot one step before the
// first sample, which stands for the plot that the real filter's two-point start consumed.
#include "uncertainty.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <optional>
#include <string>
#include <vector>

#include "fit_report.h"
#include "interruption.h"
#include "radalign/core/tracker.h"

namespace radalign::core::internal {
namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Gain = Eigen::Matrix<double, 6, 3>;
using Influence = Eigen::Matrix<double, Eigen::Dynamic, 3, 0, kParameterCount, 3>;    // P x 3
using Coefficient = Eigen::Matrix<double, Eigen::Dynamic, 6, 0, kParameterCount, 6>;  // P x 6

// The boresight cosine's floor, as the tracker's (a track is never at the rim).
constexpr double kMinCosine = 1e-9;

// d(R' p(u, v))/d(R, u, v) with R' = (R - dR) / (1 + k): the antenna-frame point by the sample.
Mat3 AntennaBySample(const Biconic& b, double range_bias_m, double gain) {
  const Vec3 p = DirectionCosines(b.sin_phi_b, b.sin_phi_h);
  const double c = std::max(p[0], kMinCosine);
  const double range = (b.range_m - range_bias_m) / gain;
  Mat3 d;
  d.col(0) = p / gain;
  d.col(1) = range * Vec3(-b.sin_phi_b / c, 1.0, 0.0);
  d.col(2) = range * Vec3(-b.sin_phi_h / c, 0.0, 1.0);
  return d;
}

// dr/d(R, u, v) of the position residual r = A^T ((R - dR)/(1 + k)) p(u, v) + s - b(t - dt).
Mat3 ResidualBySample(const ModelPoint& m, const Biconic& b) {
  return m.a.transpose() * AntennaBySample(b, m.range_bias_m, m.gain);
}

// vec(M) row by row: entry 3p + q is M(p, q), so that vec(a x^T) = kron(a, x).
Eigen::Matrix<double, 9, 1> Vec(const Mat3& m) {
  Eigen::Matrix<double, 9, 1> v;
  for (int p = 0; p < 3; ++p) v.segment<3>(3 * p) = m.row(p).transpose();
  return v;
}

// One pass over track i at the estimate: H and the sandwich's meat grow by its samples, and with
// `influence` set each sample's B_k = w_k J_k^T dr_k/ds_k is kept.
void Linearise(const ModelPoint& m, const Columns& cols, const FitTrack& t,
               const LossFunction& loss, const StopRequested* stop, ParameterMatrix* h,
               ParameterMatrix* meat, std::vector<Influence>* influence) {
  const bool timed = cols.has(Parameter::kTimeBias) || m.time_bias_s != 0.0;
  std::vector<Vec3> velocity, acceleration;
  if (timed) ReferenceDerivatives(t.time_s, t.reference_m, &velocity, &acceleration);
  const Vec3 zero = Vec3::Zero();
  SampleJacobian jac(3, cols.count);
  for (std::size_t k = 0; k < t.radar.size(); ++k) {
    PollStop(stop, k);
    const Biconic& b = t.radar[k];
    const Vec3 r = PositionResidual(m, cols, DirectionCosines(b.sin_phi_b, b.sin_phi_h), b.range_m,
                                    t.reference_m[k], timed ? velocity[k] : zero,
                                    timed ? acceleration[k] : zero, &jac);
    const double w = loss.Weight(r.squaredNorm());
    h->noalias() += w * jac.transpose() * jac;
    if (influence != nullptr) {
      influence->push_back(w * jac.transpose() * ResidualBySample(m, b));
    } else {
      const ParameterVector score = w * jac.transpose() * r;
      meat->noalias() += score * score.transpose();
    }
  }
}

Coefficient OnState(const Influence& b) {
  Coefficient l = Coefficient::Zero(b.rows(), 6);
  l.col(0) = b.col(0);  // R
  l.col(2) = b.col(1);  // u
  l.col(4) = b.col(2);  // v
  return l;
}

// Cov(sum_j B_j ds_j) of one track through the declared smoother; none when the filter cannot be
// rebuilt on it (a sample so near the rim that the virtual plot leaves the domain).
std::optional<ParameterMatrix> Propagate(const FitTrack& t, const std::vector<Influence>& b,
                                         bool rts, const TrackerOptions& tracker) {
  const std::size_t n = t.radar.size();
  const Eigen::Vector3d sigma(tracker.noise.sigma_range_m, tracker.noise.sigma_sin_phi_b,
                              tracker.noise.sigma_sin_phi_h);
  const Eigen::Matrix3d r_meas = sigma.array().square().matrix().asDiagonal();
  // One sample is the two-point start's position: the plot itself.
  if (n == 1) return ParameterMatrix(b[0] * r_meas * b[0].transpose());

  std::vector<double> time(n + 1);
  std::vector<Biconic> plots(n + 1);
  std::copy(t.time_s.begin(), t.time_s.end(), time.begin() + 1);
  std::copy(t.radar.begin(), t.radar.end(), plots.begin() + 1);
  time[0] = 2.0 * time[1] - time[2];
  plots[0] = {.range_m = 2.0 * plots[1].range_m - plots[2].range_m,
              .sin_phi_b = 2.0 * plots[1].sin_phi_b - plots[2].sin_phi_b,
              .sin_phi_h = 2.0 * plots[1].sin_phi_h - plots[2].sin_phi_h};
  StatusOr<FilterPass> rebuilt = RunFilter(time, plots, tracker);
  if (!rebuilt.ok()) return std::nullopt;
  const FilterPass& pass = *rebuilt;

  Eigen::Matrix<double, 3, 6> h = Eigen::Matrix<double, 3, 6>::Zero();
  h(0, 0) = h(1, 2) = h(2, 4) = 1.0;
  std::vector<Gain> gain(n, Gain::Zero());
  std::vector<Mat6> transition(n, Mat6::Identity()), smoother_gain(n, Mat6::Zero());
  for (std::size_t j = 1; j < n; ++j) {
    const Mat6& p_pred = pass.predicted_cov[j];
    const Eigen::Matrix<double, 3, 6> hp = h * p_pred;
    gain[j] = (hp * h.transpose() + r_meas).ldlt().solve(hp).transpose();
    transition[j] = (Mat6::Identity() - gain[j] * h) * pass.transition[j];
    if (rts) {
      smoother_gain[j - 1] =
          p_pred.ldlt().solve(pass.transition[j] * pass.filtered_cov[j - 1]).transpose();
    }
  }

  // The smoother folded into the filter's errors: e_coeff[j] multiplies e_j.
  const int p = static_cast<int>(b[0].rows());
  std::vector<Coefficient> e_coeff(n), carried(n);  // carried: nu_j, on e^s_j
  for (std::size_t j = 0; j < n; ++j) {
    carried[j] = OnState(b[j]);
    if (rts && j > 0) carried[j] += carried[j - 1] * smoother_gain[j - 1];
    e_coeff[j] = carried[j];
    if (rts && j + 1 < n) {
      e_coeff[j] = carried[j] * (Mat6::Identity() - smoother_gain[j] * pass.transition[j + 1]);
    }
  }
  // The filter folded into the noises, backwards.
  ParameterMatrix cov = ParameterMatrix::Zero(p, p);
  Coefficient lambda = Coefficient::Zero(p, 6);
  for (std::size_t j = n; j-- > 0;) {
    lambda = j + 1 < n ? Coefficient(e_coeff[j] + lambda * transition[j + 1]) : e_coeff[j];
    if (j == 0) {
      cov.noalias() += lambda * pass.filtered_cov[0] * lambda.transpose();
      break;
    }
    const Eigen::Matrix<double, Eigen::Dynamic, 3, 0, kParameterCount, 3> on_plot =
        lambda * gain[j];
    cov.noalias() += on_plot * r_meas * on_plot.transpose();
    const Mat6 f_p_ft =
        pass.transition[j] * pass.filtered_cov[j - 1] * pass.transition[j].transpose();
    const Mat6 q = pass.predicted_cov[j] - f_p_ft;
    Coefficient on_process = -lambda * (Mat6::Identity() - gain[j] * h);
    if (rts) on_process += carried[j - 1] * smoother_gain[j - 1];
    cov.noalias() += on_process * q * on_process.transpose();
  }
  return cov;
}

}  // namespace

Status CheckSmootherStamps(std::span<const double> time_s, std::size_t samples, std::size_t track) {
  if (time_s.size() != samples || samples < 2) {
    return Status::InvalidSample({.track = track,
                                  .sample = std::nullopt,
                                  .field = SampleField::kTime,
                                  .fault = SampleFault::kTooFewStamps},
                                 "the declared smoother needs a stamp on every sample, >= 2 (" +
                                     std::to_string(time_s.size()) + " stamps, " +
                                     std::to_string(samples) + " samples)");
  }
  for (std::size_t k = 0; k < time_s.size(); ++k) {
    if (!std::isfinite(time_s[k])) {
      return Status::InvalidSample({.track = track,
                                    .sample = k,
                                    .field = SampleField::kTime,
                                    .fault = SampleFault::kNonFinite},
                                   "non-finite");
    }
    if (k > 0 && !(time_s[k] > time_s[k - 1])) {
      return Status::InvalidSample({.track = track,
                                    .sample = k,
                                    .field = SampleField::kTime,
                                    .fault = SampleFault::kNotIncreasing},
                                   "not after the previous stamp");
    }
  }
  return Status::Ok();
}

Uncertainty PositionSpaceUncertainty(const Orientation& nominal, std::span<const FitTrack> tracks,
                                     const Columns& cols, const FullBias& theta,
                                     const FitOptions& options, const LossFunction& loss) {
  const bool declared = options.samples == SampleOrigin::kForwardFilter ||
                        options.samples == SampleOrigin::kRtsSmoother;
  const bool propagate = declared && options.smoother_noise.has_value();
  if (options.samples != SampleOrigin::kRaw && !propagate) return {};
  const TrackerOptions tracker{.noise = options.smoother_noise.value_or(MeasurementNoise{}),
                               .process_noise_m2_per_s3 = options.smoother_process_noise_m2_per_s3};
  const ModelPoint m = MakeModelPoint(nominal, theta);
  const int p = cols.count;
  ParameterMatrix h = ParameterMatrix::Zero(p, p), meat = ParameterMatrix::Zero(p, p);
  double residuals = 0.0;
  for (const FitTrack& t : tracks) {
    PollStop(&options.stop_requested);
    residuals += 3.0 * static_cast<double>(t.radar.size());
    if (!propagate) {
      Linearise(m, cols, t, loss, &options.stop_requested, &h, &meat, nullptr);
      continue;
    }
    std::vector<Influence> influence;
    influence.reserve(t.radar.size());
    Linearise(m, cols, t, loss, &options.stop_requested, &h, nullptr, &influence);
    const std::optional<ParameterMatrix> c =
        Propagate(t, influence, options.samples == SampleOrigin::kRtsSmoother, tracker);
    if (!c) return {};
    meat += *c;
  }
  if (!propagate) {
    if (!(residuals > p)) return {};
    meat *= residuals / (residuals - p);
  }
  const ParameterMatrix h_inverse = h.ldlt().solve(ParameterMatrix::Identity(p, p));
  return {
      .method = propagate ? UncertaintyMethod::kSmootherPropagation : UncertaintyMethod::kSandwich,
      .covariance = h_inverse * meat * h_inverse};
}

void PaperUncertaintySums::AddRaw(const Biconic& z, const Vec3& reference_m) {
  const Vec3 a = BiconicToAntenna(z);
  Eigen::Matrix<double, 18, 1> u;
  u << Vec(a * a.transpose()), Vec(reference_m * a.transpose());
  raw_.selfadjointView<Eigen::Lower>().rankUpdate(u);
  residuals_ += 3.0;
}

void PaperUncertaintySums::AddFiltered(std::size_t i, const FilterPass& pass, std::size_t j,
                                       const MeasurementNoise& noise) {
  const TrackState& x = pass.filtered[j];
  const Biconic z{x[0], x[2], x[4]};
  const Vec3 a = BiconicToAntenna(z);
  const Mat3 d = AntennaBySample(z, 0.0, 1.0);
  Eigen::Matrix<double, 9, 6> lambda = Eigen::Matrix<double, 9, 6>::Zero();  // kron(a, D H)
  for (int p = 0; p < 3; ++p) {
    for (int c = 0; c < 3; ++c) lambda.block<3, 1>(3 * p, 2 * c) = a[p] * d.col(c);
  }
  const Mat6& cov = pass.filtered_cov[j];
  const Eigen::Matrix<double, 9, 6> lambda_p = lambda * cov;
  S& s = s_[i];
  if (j == 0) {
    v_.noalias() += lambda_p * lambda.transpose();
    s = lambda_p;
    return;
  }
  // A_j = (I - K H) F with the optimal gain K = P_j|j H^T R^-1.
  const Eigen::Vector3d variance(noise.sigma_range_m * noise.sigma_range_m,
                                 noise.sigma_sin_phi_b * noise.sigma_sin_phi_b,
                                 noise.sigma_sin_phi_h * noise.sigma_sin_phi_h);
  Mat6 i_kh = Mat6::Identity();
  for (int c = 0; c < 3; ++c) i_kh.col(2 * c) -= cov.col(2 * c) / variance[c];
  const S carried = s * (i_kh * pass.transition[j]).transpose();
  const Eigen::Matrix<double, 9, 9> cross = carried * lambda.transpose();
  v_.noalias() += cross + cross.transpose() + lambda_p * lambda.transpose();
  s = carried + lambda_p;
}

namespace {

// Row i: the coefficients g_i of score i on u (sandwich) or on vec Z (propagation, first 9).
Eigen::Matrix<double, 3, 18> ScoreCoefficients(const Orientation& nominal, const AngleBias& bias) {
  FullBias theta = FullBias::Zero();
  theta.head<3>() = bias;
  const ModelPoint m = MakeModelPoint(nominal, theta);
  const Mat3 w = m.a.transpose();
  Eigen::Matrix<double, 3, 18> g;
  for (int i = 0; i < 3; ++i) {
    const Mat3 dw = m.da[i].transpose();
    g.row(i) << Vec(dw.transpose() * w).transpose(), -Vec(dw).transpose();
  }
  return g;
}

Mat3 Sandwich(const Mat3& h, const Mat3& meat) {
  const Mat3 h_inverse = h.ldlt().solve(Mat3::Identity());
  return h_inverse * meat * h_inverse;
}

}  // namespace

Mat3 PaperUncertaintySums::SandwichCovariance(const Orientation& nominal, const AngleBias& bias,
                                              const Mat3& h) const {
  if (!(residuals_ > 3.0)) return Mat3::Zero();
  const Eigen::Matrix<double, 3, 18> g = ScoreCoefficients(nominal, bias);
  const Eigen::Matrix<double, 18, 18> u = raw_.selfadjointView<Eigen::Lower>();
  return Sandwich(h, g * u * g.transpose() * (residuals_ / (residuals_ - 3.0)));
}

Mat3 PaperUncertaintySums::PropagatedCovariance(const Orientation& nominal, const AngleBias& bias,
                                                const Mat3& h) const {
  const Eigen::Matrix<double, 3, 9> g = ScoreCoefficients(nominal, bias).leftCols<9>();
  return Sandwich(h, g * v_ * g.transpose());
}

void ApplyUncertainty(const Uncertainty& u, FitSummary* out) {
  out->uncertainty = u.method;
  const int p = static_cast<int>(out->parameters.size());
  out->stddev = FullBias::Zero();
  if (u.method == UncertaintyMethod::kNone) {
    out->covariance = ParameterMatrix::Zero(p, p);
    return;
  }
  out->covariance = u.covariance;
  for (int j = 0; j < p; ++j) {
    out->stddev[Index(out->parameters[j])] = std::sqrt(std::max(u.covariance(j, j), 0.0));
  }
  if (out->correlation.size() > 0) out->correlation = Correlation(out->covariance);
}

}  // namespace radalign::core::internal
