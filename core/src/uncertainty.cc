// The reported uncertainty of a position-space fit (uncertainty.h; fit.h "Uncertainty").
//
// Propagation through the declared smoother. The tracker (tracker.h) is an EKF; linearised about
// its trajectory, its error e_j = x^_j - x_j obeys
//   e_j = A_j e_{j-1} + K_j w_j - (I - K_j H) v_j,   A_j = (I - K_j H) F_j,
// with w_j the plot's noise (covariance R) and v_j the process noise (Q_j), and the RTS smoother's
//   e^s_j = (I - C_j F_{j+1}) e_j + C_j e^s_{j+1} + C_j v_{j+1}.
// The fit moves by y = sum_j L_j e^s_j (L_j = B_j H, B_j = w_j J_j^T dr_j/ds_j). For the forward
// filter (e^s = e) one sweep forwards carries Var(y) and Cov(y, e_j) (PropagateForward); for the
// smoother one sweep forwards folds it into coefficients E_j of the filter's errors, one backward
// (adjoint) sweep folds the filter into coefficients of w_j and v_j, and Cov(y) is their sum of
// squares (RtsPropagation). Both are O(n) 6 x 6 products a track. The filter's gains are not on the
// wire; they are rebuilt by running the declared filter over the track itself (its covariance
// recursion depends on the data only through the Jacobians, evaluated here at the smoothed
// trajectory instead of at the filter's own estimates, a second-order difference), after a virtual
// plot one step before the first sample, which stands for the plot that the real filter's two-point
// start consumed.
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

// The fit's linearisation at the estimate, sample by sample: H = sum w J^T J grows, and each
// sample gives its score w J^T r and its influence B = w J^T dr/ds.
class SampleLinearisation {
 public:
  SampleLinearisation(const ModelPoint& m, const Columns& cols, const FitTrack& t,
                      const LossFunction& loss)
      : m_(m), cols_(cols), t_(t), loss_(loss), jac_(3, cols.count) {
    timed_ = cols.has(Parameter::kTimeBias) || m.time_bias_s != 0.0;
    if (timed_) ReferenceDerivatives(t.time_s, t.reference_m, &velocity_, &acceleration_);
  }

  ParameterVector Add(std::size_t k, ParameterMatrix* h, Influence* influence) {
    const Biconic& b = t_.radar[k];
    const Vec3 zero = Vec3::Zero();
    const Vec3 r = PositionResidual(m_, cols_, DirectionCosines(b.sin_phi_b, b.sin_phi_h),
                                    b.range_m, t_.reference_m[k], timed_ ? velocity_[k] : zero,
                                    timed_ ? acceleration_[k] : zero, &jac_);
    const double w = loss_.Weight(r.squaredNorm());
    h->noalias() += w * jac_.transpose() * jac_;
    if (influence != nullptr) *influence = w * jac_.transpose() * ResidualBySample(m_, b);
    return w * jac_.transpose() * r;
  }

 private:
  const ModelPoint& m_;
  const Columns& cols_;
  const FitTrack& t_;
  LossFunction loss_;
  SampleJacobian jac_;
  bool timed_ = false;
  std::vector<Vec3> velocity_, acceleration_;
};

Coefficient OnState(const Influence& b) {
  Coefficient l = Coefficient::Zero(b.rows(), 6);
  l.col(0) = b.col(0);  // R
  l.col(2) = b.col(1);  // u
  l.col(4) = b.col(2);  // v
  return l;
}

Eigen::Matrix3d PlotCovariance(const MeasurementNoise& noise) {
  const Eigen::Vector3d sigma(noise.sigma_range_m, noise.sigma_sin_phi_b, noise.sigma_sin_phi_h);
  return sigma.array().square().matrix().asDiagonal();
}

// The optimal gain from the updated covariance, K = P_j|j H^T R^-1 (H picks R, u, v).
Gain OptimalGain(const Mat6& filtered_cov, const Eigen::Matrix3d& plot_covariance) {
  Gain k;
  for (int c = 0; c < 3; ++c) k.col(c) = filtered_cov.col(2 * c) / plot_covariance(c, c);
  return k;
}

// I - K H: what the update leaves of the predicted error.
Mat6 UpdateRest(const Gain& k) {
  Mat6 i_kh = Mat6::Identity();
  for (int c = 0; c < 3; ++c) i_kh.col(2 * c) -= k.col(c);
  return i_kh;
}

// The plots the declared filter is rebuilt on: the track's samples after a virtual plot one step
// before the first (>= 2 samples).
void RebuildPlots(const FitTrack& t, std::vector<double>* time, std::vector<Biconic>* plots) {
  const std::size_t n = t.radar.size();
  time->resize(n + 1);
  plots->resize(n + 1);
  std::copy(t.time_s.begin(), t.time_s.end(), time->begin() + 1);
  std::copy(t.radar.begin(), t.radar.end(), plots->begin() + 1);
  const Biconic& first = t.radar[0];
  const Biconic& second = t.radar[1];
  (*time)[0] = 2.0 * t.time_s[0] - t.time_s[1];
  (*plots)[0] = {.range_m = 2.0 * first.range_m - second.range_m,
                 .sin_phi_b = 2.0 * first.sin_phi_b - second.sin_phi_b,
                 .sin_phi_h = 2.0 * first.sin_phi_h - second.sin_phi_h};
}

// The forward filter in one sweep forwards, holding O(1) of it: y = sum_j L_j e_j grows by
//   X = S A_j^T, Var(y) += X L_j^T + L_j X^T + L_j P_j L_j^T, S = X + L_j P_j,
// with S = Cov(y, e_j) and P_j = Var(e_j) the filter's own P_j|j (the Joseph form with the optimal
// gain K = P_j|j H^T R^-1 is exact for the linearised errors under the declared noise). Also grows
// H. Returns Var(y), or none when the filter cannot be rebuilt (a virtual plot off the domain).
std::optional<ParameterMatrix> PropagateForward(SampleLinearisation* lin, const FitTrack& t,
                                                const TrackerOptions& tracker, int p,
                                                const StopRequested* stop, ParameterMatrix* h) {
  Influence b(p, 3);
  const Eigen::Matrix3d r_meas = PlotCovariance(tracker.noise);
  if (t.radar.size() == 1) {  // the two-point start's position: the plot itself
    lin->Add(0, h, &b);
    return ParameterMatrix(b * r_meas * b.transpose());
  }
  std::vector<double> time;
  std::vector<Biconic> plots;
  RebuildPlots(t, &time, &plots);
  ParameterMatrix var = ParameterMatrix::Zero(p, p);
  Coefficient s = Coefficient::Zero(p, 6);
  const Status rebuilt = RunFilter(time, plots, tracker, [&](const FilterStep& step) {
    PollStop(stop, step.k);
    lin->Add(step.k, h, &b);
    const Coefficient l = OnState(b);
    const Coefficient l_p = l * step.filtered_cov;
    if (step.k == 0) {
      var.noalias() += l_p * l.transpose();
      s = l_p;
      return;
    }
    const Mat6 i_kh = UpdateRest(OptimalGain(step.filtered_cov, r_meas));
    const Coefficient x = s * (i_kh * step.transition).transpose();
    const ParameterMatrix cross = x * l.transpose();
    var.noalias() += cross + cross.transpose() + l_p * l.transpose();
    s = x + l_p;
  });
  if (!rebuilt.ok()) return std::nullopt;
  return var;
}

// Rebuilds the declared filter's pass on the track's samples; none when it cannot be rebuilt.
std::optional<FilterPass> RebuildPass(const FitTrack& t, const TrackerOptions& tracker) {
  std::vector<double> time;
  std::vector<Biconic> plots;
  RebuildPlots(t, &time, &plots);
  StatusOr<FilterPass> pass = RunFilter(time, plots, tracker);
  if (!pass.ok()) return std::nullopt;
  return std::move(pass).value();
}

}  // namespace

RtsPropagation::RtsPropagation(const FilterPass& pass, const MeasurementNoise& noise)
    : plot_covariance_(PlotCovariance(noise)), first_covariance_(pass.filtered_cov[0]) {
  const std::size_t n = pass.filtered.size();
  Eigen::Matrix<double, 3, 6> h = Eigen::Matrix<double, 3, 6>::Zero();
  h(0, 0) = h(1, 2) = h(2, 4) = 1.0;
  gain_.assign(n, Gain::Zero());
  transition_.assign(n, Mat6::Identity());
  smoother_gain_.assign(n, Mat6::Zero());
  smoother_rest_.assign(n, Mat6::Identity());
  process_.assign(n, Mat6::Zero());
  for (std::size_t j = 1; j < n; ++j) {
    const Mat6& p_pred = pass.predicted_cov[j];
    const Mat6& f = pass.transition[j];
    const Eigen::Matrix<double, 3, 6> hp = h * p_pred;
    gain_[j] = (hp * h.transpose() + plot_covariance_).ldlt().solve(hp).transpose();
    transition_[j] = UpdateRest(gain_[j]) * f;
    // C_{j-1} = P_{j-1|j-1} F_j^T P_{j|j-1}^-1, and what the smoother leaves of e_{j-1}.
    smoother_gain_[j - 1] = p_pred.ldlt().solve(f * pass.filtered_cov[j - 1]).transpose();
    smoother_rest_[j - 1] = Mat6::Identity() - smoother_gain_[j - 1] * f;
    process_[j] = p_pred - f * pass.filtered_cov[j - 1] * f.transpose();
  }
}

// The smoother folded into the filter's errors in a sweep forwards (E_j), the filter into the
// noises in a sweep backwards (uncertainty.cc header).
ParameterMatrix RtsPropagation::Covariance(std::span<const Influence> b) const {
  const std::size_t n = b.size();
  const int p = static_cast<int>(b[0].rows());
  if (n == 1) return b[0] * plot_covariance_ * b[0].transpose();
  // on_e[j] = E_j, the coefficient of the filter's e_j; carried[j] = nu_j C_j (nu_j that of
  // e^s_j once the later samples are folded in), which the process noise v_{j+1} also meets.
  std::vector<Coefficient> on_e(n), carried(n);
  Coefficient nu = OnState(b[0]);
  for (std::size_t j = 0; j + 1 < n; ++j) {
    on_e[j] = nu * smoother_rest_[j];
    carried[j] = nu * smoother_gain_[j];
    nu = OnState(b[j + 1]) + carried[j];
  }
  on_e[n - 1] = nu;
  ParameterMatrix cov = ParameterMatrix::Zero(p, p);
  Coefficient lambda = on_e[n - 1];
  for (std::size_t j = n - 1;; --j) {
    if (j + 1 < n) lambda = on_e[j] + lambda * transition_[j + 1];
    if (j == 0) {
      cov.noalias() += lambda * first_covariance_ * lambda.transpose();
      return cov;
    }
    const Eigen::Matrix<double, Eigen::Dynamic, 3, 0, kParameterCount, 3> on_plot =
        lambda * gain_[j];
    cov.noalias() += on_plot * plot_covariance_ * on_plot.transpose();
    const Coefficient on_process = carried[j - 1] - lambda * UpdateRest(gain_[j]);
    cov.noalias() += on_process * process_[j] * on_process.transpose();
  }
}

namespace {

// Every sample's influence, H growing by them.
std::vector<Influence> Influences(SampleLinearisation* lin, std::size_t n, int p,
                                  const StopRequested* stop, ParameterMatrix* h) {
  std::vector<Influence> b(n, Influence(p, 3));
  for (std::size_t k = 0; k < n; ++k) {
    PollStop(stop, k);
    lin->Add(k, h, &b[k]);
  }
  return b;
}

Uncertainty Sandwiched(UncertaintyMethod method, const ParameterMatrix& h,
                       const ParameterMatrix& meat) {
  const ParameterMatrix h_inverse = h.ldlt().solve(ParameterMatrix::Identity(h.rows(), h.cols()));
  return {.method = method, .covariance = h_inverse * meat * h_inverse};
}

// Cov(sum_j B_j ds_j) through a smoother of the tracks' own rebuilt pass.
std::optional<ParameterMatrix> PropagateRts(const FitTrack& t, const std::vector<Influence>& b,
                                            const TrackerOptions& tracker) {
  if (t.radar.size() == 1)
    return ParameterMatrix(b[0] * PlotCovariance(tracker.noise) * b[0].transpose());
  const std::optional<FilterPass> pass = RebuildPass(t, tracker);
  if (!pass) return std::nullopt;
  return RtsPropagation(*pass, tracker.noise).Covariance(b);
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
      return Status::InvalidSample(
          {.track = track,
           .sample = k,
           .field = SampleField::kTime,
           .fault = SampleFault::kNotIncreasing},
          "not after the previous stamp (the declared smoother runs in time order)");
    }
  }
  return Status::Ok();
}

Uncertainty PositionSpaceUncertainty(const Orientation& nominal, std::span<const FitTrack> tracks,
                                     const Columns& cols, const FullBias& theta,
                                     const FitOptions& options, const LossFunction& loss) {
  const bool propagate = options.PropagatesSmootherNoise();
  if (options.samples != SampleOrigin::kRaw && !propagate) return {};
  const TrackerOptions tracker{.noise = options.smoother_noise.value_or(MeasurementNoise{}),
                               .process_noise_m2_per_s3 = options.smoother_process_noise_m2_per_s3};
  const ModelPoint m = MakeModelPoint(nominal, theta);
  const int p = cols.count;
  ParameterMatrix h = ParameterMatrix::Zero(p, p), meat = ParameterMatrix::Zero(p, p);
  double residuals = 0.0;
  const bool rts = options.samples == SampleOrigin::kRtsSmoother;
  for (const FitTrack& t : tracks) {
    PollStop(&options.stop_requested);
    residuals += 3.0 * static_cast<double>(t.radar.size());
    SampleLinearisation lin(m, cols, t, loss);
    if (!propagate) {
      for (std::size_t k = 0; k < t.radar.size(); ++k) {
        PollStop(&options.stop_requested, k);
        const ParameterVector score = lin.Add(k, &h, nullptr);
        meat.noalias() += score * score.transpose();
      }
      continue;
    }
    std::optional<ParameterMatrix> c;
    if (rts) {
      c = PropagateRts(t, Influences(&lin, t.radar.size(), p, &options.stop_requested, &h),
                       tracker);
    } else {
      c = PropagateForward(&lin, t, tracker, p, &options.stop_requested, &h);
    }
    if (!c) return {};
    meat += *c;
  }
  if (!propagate) {
    if (!(residuals > p)) return {};
    meat *= residuals / (residuals - p);
  }
  return Sandwiched(
      propagate ? UncertaintyMethod::kSmootherPropagation : UncertaintyMethod::kSandwich, h, meat);
}

Uncertainty RtsUncertainty(const Orientation& nominal, std::span<const FitTrack> tracks,
                           std::span<const RtsPropagation* const> propagation, const Columns& cols,
                           const FullBias& theta, const LossFunction& loss) {
  const ModelPoint m = MakeModelPoint(nominal, theta);
  const int p = cols.count;
  ParameterMatrix h = ParameterMatrix::Zero(p, p), meat = ParameterMatrix::Zero(p, p);
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    SampleLinearisation lin(m, cols, tracks[i], loss);
    meat += propagation[i]->Covariance(Influences(&lin, tracks[i].radar.size(), p, nullptr, &h));
  }
  return Sandwiched(UncertaintyMethod::kSmootherPropagation, h, meat);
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
  // Lambda = kron(a, D H) touches only the positions (states 0, 2, 4): kept as kron(a, D), 9 x 3.
  Eigen::Matrix<double, 9, 3> lambda;
  for (int p = 0; p < 3; ++p) lambda.middleRows<3>(3 * p) = a[p] * d;
  const Mat6& cov = pass.filtered_cov[j];
  Eigen::Matrix<double, 3, 6> cov_rows;  // P's position rows
  for (int c = 0; c < 3; ++c) cov_rows.row(c) = cov.row(2 * c);
  const Eigen::Matrix<double, 9, 6> lambda_p = lambda * cov_rows;  // Lambda P
  Eigen::Matrix<double, 9, 3> lambda_p_pos;                        // Lambda P H^T
  for (int c = 0; c < 3; ++c) lambda_p_pos.col(c) = lambda_p.col(2 * c);
  S& s = s_[i];
  if (j == 0) {
    v_.noalias() += lambda_p_pos * lambda.transpose();
    s = lambda_p;
    return;
  }
  // A_j = (I - K H) F.
  const Mat6 i_kh = UpdateRest(OptimalGain(cov, PlotCovariance(noise)));
  const S carried = s * (i_kh * pass.transition[j]).transpose();
  Eigen::Matrix<double, 9, 3> carried_pos;
  for (int c = 0; c < 3; ++c) carried_pos.col(c) = carried.col(2 * c);
  const Eigen::Matrix<double, 9, 9> cross = carried_pos * lambda.transpose();
  v_.noalias() += cross + cross.transpose() + lambda_p_pos * lambda.transpose();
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
