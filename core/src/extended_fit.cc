#include "radalign/core/extended_fit.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <nlopt.hpp>
#include <string>

#include "bias_model_internal.h"
#include "nlopt_result.h"

namespace radalign::core {

using internal::Columns;
using internal::ModelPoint;
using internal::SampleJacobian;

Biconic MeasureWithBias(const Orientation& nominal, const FullBias& bias,
                        const Vec3& position_site_m) {
  const ModelPoint m = internal::MakeModelPoint(nominal, bias);
  const Vec3 x = m.a * (position_site_m - m.site_m);
  const double range = x.norm();
  return {m.gain * range + m.range_bias_m, x[1] / range, x[2] / range};
}

namespace {
const Columns& AllColumns() {
  static const Columns all([] {
    std::vector<Parameter> v;
    for (int p = 0; p < kParameterCount; ++p) v.push_back(static_cast<Parameter>(p));
    return v;
  }());
  return all;
}
}  // namespace

SampleLinearisation LinearisePosition(const Orientation& nominal, const FullBias& theta,
                                      const Biconic& measured, const Vec3& reference_site_m,
                                      const Vec3& velocity_mps, const Vec3& acceleration_mps2) {
  SampleJacobian j;
  SampleLinearisation out;
  out.residual = internal::PositionResidual(
      internal::MakeModelPoint(nominal, theta), AllColumns(),
      DirectionCosines(measured.sin_phi_b, measured.sin_phi_h), measured.range_m, reference_site_m,
      velocity_mps, acceleration_mps2, &j);
  out.jacobian = j;
  return out;
}

SampleLinearisation LineariseMeasurement(const Orientation& nominal, const FullBias& theta,
                                         const MeasurementNoise& noise, const Biconic& measured,
                                         const Vec3& reference_site_m, const Vec3& velocity_mps,
                                         const Vec3& acceleration_mps2) {
  SampleJacobian j;
  SampleLinearisation out;
  const Vec3 inverse_sigma(1.0 / noise.sigma_range_m, 1.0 / noise.sigma_sin_phi_b,
                           1.0 / noise.sigma_sin_phi_h);
  out.residual = internal::MeasurementResidual(
      internal::MakeModelPoint(nominal, theta), AllColumns(), inverse_sigma, measured,
      reference_site_m, velocity_mps, acceleration_mps2, &j);
  out.jacobian = j;
  return out;
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string Format(const char* fmt, double a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, a);
  return buf;
}

std::string NameList(const std::vector<Parameter>& ps) {
  std::string s;
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (i > 0) s += ", ";
    s += ParameterName(ps[i]);
  }
  return s;
}

// ---- loss ----

struct LossFunction {
  Loss kind = Loss::kSquared;
  double scale = 0.0;

  double Rho(double q) const {
    switch (kind) {
      case Loss::kHuber:
        return q <= scale * scale ? q : 2.0 * scale * std::sqrt(q) - scale * scale;
      case Loss::kCauchy:
        return scale * scale * std::log1p(q / (scale * scale));
      default:
        return q;
    }
  }
  // rho'(q): the IRLS weight of a sample.
  double Weight(double q) const {
    switch (kind) {
      case Loss::kHuber:
        return q <= scale * scale ? 1.0 : scale / std::sqrt(q);
      case Loss::kCauchy:
        return 1.0 / (1.0 + q / (scale * scale));
      default:
        return 1.0;
    }
  }
};

// ---- the data, converted once ----

struct Data {
  const std::vector<FitTrack>* tracks = nullptr;
  std::vector<std::vector<Vec3>> direction;  // p(u, v) per sample
  bool timed = false;                        // the time bias is in play
  std::vector<std::vector<Vec3>> velocity, acceleration;
  std::int64_t samples = 0;
  double reference_rms_m = 0.0;  // sqrt(mean |b|^2), for rounding floors

  const Vec3& Velocity(std::size_t i, std::size_t k) const {
    static const Vec3 kZero = Vec3::Zero();
    return timed ? velocity[i][k] : kZero;
  }
  const Vec3& Acceleration(std::size_t i, std::size_t k) const {
    static const Vec3 kZero = Vec3::Zero();
    return timed ? acceleration[i][k] : kZero;
  }
};

std::string SamplePath(std::size_t track, std::size_t sample) {
  return "tracks[" + std::to_string(track) + "].samples[" + std::to_string(sample) + "]";
}

StatusOr<Data> Prepare(const std::vector<FitTrack>& tracks, bool timed) {
  Data d;
  d.tracks = &tracks;
  d.timed = timed;
  d.direction.resize(tracks.size());
  if (timed) {
    d.velocity.resize(tracks.size());
    d.acceleration.resize(tracks.size());
  }
  double sum_b2 = 0.0;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const FitTrack& t = tracks[i];
    const std::string track = "tracks[" + std::to_string(i) + "]";
    if (t.reference_m.size() != t.radar.size()) {
      return Status::InvalidArgument(track + ": " + std::to_string(t.radar.size()) +
                                     " radar samples but " + std::to_string(t.reference_m.size()) +
                                     " reference positions");
    }
    if (!t.time_s.empty() && t.time_s.size() != t.radar.size()) {
      return Status::InvalidArgument(track + ": " + std::to_string(t.time_s.size()) +
                                     " times but " + std::to_string(t.radar.size()) + " samples");
    }
    d.direction[i].reserve(t.radar.size());
    for (std::size_t k = 0; k < t.radar.size(); ++k) {
      const Biconic& b = t.radar[k];
      if (!IsValidBiconic(b)) {
        return Status::InvalidArgument(SamplePath(i, k) + ": " + CheckBiconic(b).message());
      }
      if (!t.reference_m[k].allFinite()) {
        return Status::InvalidArgument(SamplePath(i, k) + ": non-finite reference position");
      }
      d.direction[i].push_back(DirectionCosines(b.sin_phi_b, b.sin_phi_h));
      sum_b2 += t.reference_m[k].squaredNorm();
    }
    d.samples += static_cast<std::int64_t>(t.radar.size());
    if (!timed || t.radar.empty()) continue;
    if (t.time_s.size() < 3) {
      return Status::InvalidArgument(
          track + ".time_s: the time bias needs >= 3 stamped samples per track (" +
          std::to_string(t.time_s.size()) + " given)");
    }
    for (std::size_t k = 0; k < t.time_s.size(); ++k) {
      if (!std::isfinite(t.time_s[k])) {
        return Status::InvalidArgument(track + ".time_s[" + std::to_string(k) + "]: non-finite");
      }
      if (k > 0 && !(t.time_s[k] > t.time_s[k - 1])) {
        return Status::InvalidArgument(track + ".time_s[" + std::to_string(k) +
                                       "]: not after the previous stamp");
      }
    }
    internal::ReferenceDerivatives(t.time_s, t.reference_m, &d.velocity[i], &d.acceleration[i]);
  }
  if (d.samples == 0) return Status::InvalidArgument("no samples");
  d.reference_rms_m = std::sqrt(sum_b2 / static_cast<double>(d.samples));
  return d;
}

// ---- cost models ----

// F(theta) = sum_k rho(|r_k|^2); Linearize gives g = sum w J^T r and H = sum w J^T J (w = rho'),
// so that grad F = 2 g and the Gauss-Newton matrix of F is 2 H.
class CostModel {
 public:
  virtual ~CostModel() = default;
  virtual double Cost(const FullBias& theta) const = 0;
  virtual double Linearize(const FullBias& theta, ParameterVector* g, ParameterMatrix* h) const = 0;
};

// Walks the samples: any loss, position or measurement space.
class SampleModel final : public CostModel {
 public:
  SampleModel(const Orientation& nominal, const Columns& cols, const Data& data,
              const std::optional<MeasurementNoise>& noise, LossFunction loss)
      : nominal_(nominal), cols_(cols), data_(data), loss_(loss), measurement_(noise.has_value()) {
    if (noise) {
      inverse_sigma_ = Vec3(1.0 / noise->sigma_range_m, 1.0 / noise->sigma_sin_phi_b,
                            1.0 / noise->sigma_sin_phi_h);
    }
  }

  Vec3 Residual(const ModelPoint& m, std::size_t i, std::size_t k, SampleJacobian* jac) const {
    const FitTrack& t = (*data_.tracks)[i];
    if (measurement_) {
      return internal::MeasurementResidual(m, cols_, inverse_sigma_, t.radar[k], t.reference_m[k],
                                           data_.Velocity(i, k), data_.Acceleration(i, k), jac);
    }
    return internal::PositionResidual(m, cols_, data_.direction[i][k], t.radar[k].range_m,
                                      t.reference_m[k], data_.Velocity(i, k),
                                      data_.Acceleration(i, k), jac);
  }

  double Cost(const FullBias& theta) const override {
    const ModelPoint m = internal::MakeModelPoint(nominal_, theta);
    double f = 0.0;
    for (std::size_t i = 0; i < data_.direction.size(); ++i) {
      for (std::size_t k = 0; k < data_.direction[i].size(); ++k) {
        f += loss_.Rho(Residual(m, i, k, nullptr).squaredNorm());
      }
    }
    return std::isfinite(f) ? f : kInf;
  }

  double Linearize(const FullBias& theta, ParameterVector* g, ParameterMatrix* h) const override {
    const ModelPoint m = internal::MakeModelPoint(nominal_, theta);
    const int n = cols_.count;
    *g = ParameterVector::Zero(n);
    *h = ParameterMatrix::Zero(n, n);
    // Rows sqrt(w) J_k and sqrt(w) r_k gathered by chunks, so that H and g grow by matrix products
    // (H by a symmetric rank update) rather than sample by sample.
    constexpr int kRows = 3 * 64;
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kRows, kParameterCount> rows(kRows, n);
    Eigen::Matrix<double, kRows, 1> residuals;
    int filled = 0;
    auto flush = [&] {
      if (filled == 0) return;
      h->selfadjointView<Eigen::Lower>().rankUpdate(rows.topRows(filled).transpose());
      g->noalias() += rows.topRows(filled).transpose() * residuals.head(filled);
      filled = 0;
    };
    SampleJacobian jac(3, n);
    double f = 0.0;
    for (std::size_t i = 0; i < data_.direction.size(); ++i) {
      for (std::size_t k = 0; k < data_.direction[i].size(); ++k) {
        const Vec3 r = Residual(m, i, k, &jac);
        const double q = r.squaredNorm();
        const double sqrt_w = std::sqrt(loss_.Weight(q));
        f += loss_.Rho(q);
        rows.middleRows<3>(filled) = sqrt_w * jac;
        residuals.segment<3>(filled) = sqrt_w * r;
        filled += 3;
        if (filled == kRows) flush();
      }
    }
    flush();
    h->triangularView<Eigen::StrictlyUpper>() = h->transpose();
    return std::isfinite(f) ? f : kInf;
  }

  const LossFunction& loss() const { return loss_; }
  void set_loss(LossFunction l) { loss_ = l; }
  bool measurement() const { return measurement_; }

 private:
  Orientation nominal_;
  const Columns& cols_;
  const Data& data_;
  LossFunction loss_;
  bool measurement_;
  Vec3 inverse_sigma_ = Vec3::Ones();
};

// Position space, squared loss: the 16 x 16 moments of z_k = [W0 a - b; a; p; bdot; bddot; 1].
using Moments = Eigen::Matrix<double, 16, 16>;
using CMatrix = Eigen::Matrix<double, 3, 16>;
constexpr int kE = 0, kA = 3, kP = 6, kV = 9, kAcc = 12, kOne = 15;

// One track's moments.
Moments ReduceMoments(const Data& data, const Mat3& w0, std::size_t i) {
  constexpr int kChunk = 64;
  Eigen::Matrix<double, 16, kChunk> x;
  Moments z = Moments::Zero();
  int filled = 0;
  auto flush = [&]() {
    if (filled == 0) return;
    z.selfadjointView<Eigen::Lower>().rankUpdate(x.leftCols(filled));
    filled = 0;
  };
  {
    const FitTrack& t = (*data.tracks)[i];
    for (std::size_t k = 0; k < data.direction[i].size(); ++k) {
      const Vec3& p = data.direction[i][k];
      const Vec3 a = t.radar[k].range_m * p;
      auto col = x.col(filled);
      col.segment<3>(kE) = w0 * a - t.reference_m[k];
      col.segment<3>(kA) = a;
      col.segment<3>(kP) = p;
      col.segment<3>(kV) = data.Velocity(i, k);
      col.segment<3>(kAcc) = data.Acceleration(i, k);
      col[kOne] = 1.0;
      if (++filled == kChunk) flush();
    }
  }
  flush();
  z.triangularView<Eigen::StrictlyUpper>() = z.transpose();
  return z;
}

class MomentModel final : public CostModel {
 public:
  MomentModel(const Orientation& nominal, const Columns& cols, const Mat3& w0, const Moments& z)
      : nominal_(nominal), cols_(cols), w0_(w0), z_(z) {}

  // r_k = C z_k with C = [I, cW - W0, -c dR W, dt I, -dt^2/2 I, s], W = A^T, c = 1/(1 + k).
  CMatrix C(const ModelPoint& m) const {
    const double c = 1.0 / m.gain;
    const Mat3 w = m.a.transpose();
    CMatrix out;
    out.block<3, 3>(0, kE).setIdentity();
    out.block<3, 3>(0, kA) = c * w - w0_;
    out.block<3, 3>(0, kP) = -c * m.range_bias_m * w;
    out.block<3, 3>(0, kV) = m.time_bias_s * Mat3::Identity();
    out.block<3, 3>(0, kAcc) = -0.5 * m.time_bias_s * m.time_bias_s * Mat3::Identity();
    out.col(kOne) = m.site_m;
    return out;
  }

  double Cost(const FullBias& theta) const override {
    const CMatrix c = C(internal::MakeModelPoint(nominal_, theta));
    const double f = ((c * z_).cwiseProduct(c)).sum();
    return std::isfinite(f) ? f : kInf;
  }

  double Linearize(const FullBias& theta, ParameterVector* g, ParameterMatrix* h) const override {
    const ModelPoint m = internal::MakeModelPoint(nominal_, theta);
    const CMatrix c = C(m);
    const int n = cols_.count;
    std::array<CMatrix, kParameterCount> dc;
    const double inv_gain = 1.0 / m.gain;
    const Mat3 w = m.a.transpose();
    for (int j = 0; j < n; ++j) {
      const Parameter p = cols_.list[j];
      CMatrix& d = dc[j];
      d.setZero();
      const int idx = Index(p);
      if (idx < 4) {
        const Mat3 dw = m.da[idx].transpose();
        d.block<3, 3>(0, kA) = inv_gain * dw;
        d.block<3, 3>(0, kP) = -inv_gain * m.range_bias_m * dw;
      } else if (p == Parameter::kRangeBias) {
        d.block<3, 3>(0, kP) = -inv_gain * w;
      } else if (p == Parameter::kRangeGain) {
        d.block<3, 3>(0, kA) = -inv_gain * inv_gain * w;
        d.block<3, 3>(0, kP) = inv_gain * inv_gain * m.range_bias_m * w;
      } else if (p == Parameter::kTimeBias) {
        d.block<3, 3>(0, kV).setIdentity();
        d.block<3, 3>(0, kAcc) = -m.time_bias_s * Mat3::Identity();
      } else {
        d(idx - Index(Parameter::kSiteNorth), kOne) = 1.0;
      }
    }
    *g = ParameterVector(n);
    *h = ParameterMatrix(n, n);
    for (int i = 0; i < n; ++i) {
      const CMatrix dz = dc[i] * z_;
      (*g)[i] = dz.cwiseProduct(c).sum();
      for (int j = 0; j <= i; ++j) (*h)(i, j) = (*h)(j, i) = dz.cwiseProduct(dc[j]).sum();
    }
    const double f = ((c * z_).cwiseProduct(c)).sum();
    return std::isfinite(f) ? f : kInf;
  }

  const Moments& moments() const { return z_; }

 private:
  Orientation nominal_;
  const Columns& cols_;
  Mat3 w0_;
  Moments z_;
};

// ---- solvers ----

struct Solution {
  FullBias theta = FullBias::Zero();
  double cost = 0.0;
  bool linearised = false;  // h holds the Gauss-Newton matrix at theta (LM)
  ParameterMatrix h;
  int evaluations = 0;
  int iterations = 0;
  std::string termination;
};

void AddStep(const Columns& cols, const ParameterVector& step, FullBias* theta) {
  for (int j = 0; j < cols.count; ++j) (*theta)[Index(cols.list[j])] += step[j];
}

// `at_start`: the model's linearisation at `start` when the caller has it already.
struct Linearisation {
  double f = 0.0;
  ParameterVector g;
  ParameterMatrix h;
};

Solution SolveLevenbergMarquardt(const CostModel& model, const Columns& cols, const FullBias& start,
                                 const ExtendedFitOptions& options, const Linearisation* at_start) {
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
  double lambda = 1e-4;
  s.termination = "MAX_ITERATIONS";
  bool fresh = true;  // g and h are new: test convergence on them
  for (s.iterations = 0; s.iterations < options.max_iterations;) {
    if (fresh) {
      // The Gauss-Newton model's best decrease, g^T H^-1 g (F = f + 2 g^T d + d^T H d).
      const double decrement = g.dot(h.ldlt().solve(g));
      if (std::isfinite(decrement) && decrement <= options.function_tolerance * f) {
        s.termination = "CONVERGED_FUNCTION";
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
      lambda = std::max(lambda / 10.0, 1e-12);
      if (scaled_step <= tol * (scaled_theta + tol)) {
        s.termination = "CONVERGED_PARAMETER";
        break;
      }
    } else {
      // A tiny step that does not lower the cost: the cost is at its rounding floor.
      if (lambda <= 1e-2 && scaled_step <= 100.0 * tol * (scaled_theta + tol)) {
        s.termination = "CONVERGED_PARAMETER";
        break;
      }
      lambda *= 10.0;
      if (lambda > 1e12) {
        s.termination = "NO_FURTHER_DECREASE";  // at the optimum to rounding
        break;
      }
    }
  }
  s.cost = f;
  s.linearised = true;
  s.h = h;
  return s;
}

struct NelderMeadData {
  const CostModel* model;
  const Columns* cols;
  const FullBias* origin;
  const ParameterVector* scale;
  int evaluations = 0;
};

double NelderMeadObjective(const std::vector<double>& x, std::vector<double>& /*grad*/,
                           void* data) {
  auto* d = static_cast<NelderMeadData*>(data);
  ++d->evaluations;
  FullBias theta = *d->origin;
  for (int j = 0; j < d->cols->count; ++j) {
    theta[Index(d->cols->list[j])] += x[j] * (*d->scale)[j];
  }
  return d->model->Cost(theta);
}

// Scaled variables: theta = origin + scale .* x, with scale_j the change of parameter j that alone
// moves the residual vector by the starting misfit sqrt(F0) (from the Gauss-Newton diagonal).
StatusOr<Solution> SolveNelderMead(const CostModel& model, const Columns& cols,
                                   const FullBias& start, const ParameterVector& scale,
                                   const ExtendedFitOptions& options) {
  Solution s;
  s.theta = start;
  s.cost = model.Cost(start);
  s.evaluations = 1;
  const int n = cols.count;
  double step = options.initial_step;
  for (int restart = 0; restart < 6; ++restart) {
    const int budget = options.max_evaluations - s.evaluations;
    if (budget <= 0) {
      s.termination = "MAXEVAL_REACHED";
      break;
    }
    nlopt::opt opt(nlopt::LN_NELDERMEAD, static_cast<unsigned>(n));
    NelderMeadData data{&model, &cols, &s.theta, &scale};
    opt.set_min_objective(NelderMeadObjective, &data);
    opt.set_initial_step(step);
    opt.set_xtol_abs(options.x_tolerance);
    opt.set_ftol_rel(options.f_tolerance_rel);
    opt.set_maxeval(budget);
    std::vector<double> x(n, 0.0);
    double f = s.cost;
    try {
      s.termination = NloptResultName(opt.optimize(x, f));
    } catch (const nlopt::roundoff_limited&) {
      s.termination = "ROUNDOFF_LIMITED";  // x holds the best point found
      f = NelderMeadObjective(x, x, &data);
    } catch (const nlopt::forced_stop&) {
      s.termination = "FORCED_STOP";
      f = NelderMeadObjective(x, x, &data);
    } catch (const std::exception& e) {
      return Status::Internal(std::string("Nelder-Mead failed: ") + e.what());
    }
    s.evaluations += data.evaluations;
    s.iterations = restart + 1;
    if (!(f < s.cost)) break;  // the restart found nothing better: done
    const double improvement = (s.cost - f) / std::max(s.cost, 1e-300);
    FullBias moved = s.theta;
    for (int j = 0; j < n; ++j) moved[Index(cols.list[j])] += x[j] * scale[j];
    s.theta = moved;
    s.cost = f;
    if (improvement < 1e-14 || s.termination == "MAXEVAL_REACHED") break;
    step = std::max(step * 0.1, 1e3 * options.x_tolerance);
  }
  return s;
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
  const Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Mat3 u = svd.matrixU(), v = svd.matrixV();
  const double sign = (u * v.transpose()).determinant() < 0.0 ? -1.0 : 1.0;
  const Mat3 w = u * Vec3(1.0, 1.0, sign).asDiagonal() * v.transpose();  // best A^T
  double scale = 1.0;
  if (gain) {
    const double denom = saa.trace();
    if (!(denom > 0.0)) return Status::FailedPrecondition("closed form: no spread in the samples");
    scale = svd.singularValues().cwiseProduct(Vec3(1.0, 1.0, sign)).sum() / denom;
  }
  Solution s;
  s.theta = start;
  const Mat3 g =
      EpsilonMatrix(nominal.epsilon_a_rad + start[Index(Parameter::kEpsilonA)]).transpose() *
      w.transpose();
  const Vec3 angles = PlatformAnglesFromMatrix(g);
  s.theta[Index(Parameter::kEpsilon)] = WrapAngle(angles[0] - nominal.epsilon_rad);
  s.theta[Index(Parameter::kTau)] = WrapAngle(angles[1] - nominal.tau_rad);
  s.theta[Index(Parameter::kBetaA)] = WrapAngle(angles[2] - nominal.beta_a_rad);
  if (gain) s.theta[Index(Parameter::kRangeGain)] = 1.0 / scale - 1.0;
  if (site) {
    s.theta.segment<3>(Index(Parameter::kSiteNorth)) = (sum_b - scale * w * sum_a) / n;
  }
  s.termination = "CLOSED_FORM";
  return s;
}

Status ClosedFormApplies(const Columns& cols, const ExtendedFitOptions& options) {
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

// ---- observability ----

struct Conditioning {
  double condition = 0.0;
  std::vector<Parameter> dependent;  // the most involved in the weakest direction(s)
  std::string direction;             // the weakest direction, for messages
};

// Column-normalised normal matrix N~ = D N D, D = diag(N)^-1/2.
StatusOr<Conditioning> Condition(const ParameterMatrix& h, const Columns& cols,
                                 double refuse_condition) {
  const int n = cols.count;
  Conditioning c;
  ParameterVector d(n);
  for (int j = 0; j < n; ++j) {
    if (!(h(j, j) > 0.0) || !std::isfinite(h(j, j))) {
      return Status::FailedPrecondition(
          std::string("parameters: ") + std::string(ParameterName(cols.list[j])) +
          " is not observable: it does not change the residuals (zero Jacobian column)");
    }
    d[j] = 1.0 / std::sqrt(h(j, j));
  }
  const ParameterMatrix normalised = d.asDiagonal() * h * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<ParameterMatrix> eig(normalised);
  const ParameterVector lambda = eig.eigenvalues();
  const double lambda_max = lambda[n - 1];
  c.condition = lambda[0] > 0.0 ? lambda_max / lambda[0] : kInf;
  // The weak directions: those refused, or the weakest one.
  std::array<bool, kParameterCount> involved{};
  for (int e = 0; e < n; ++e) {
    const bool weak = !(lambda[e] * refuse_condition > lambda_max);
    if (e > 0 && !weak) break;
    const ParameterVector v = eig.eigenvectors().col(e);
    const double v_max = v.cwiseAbs().maxCoeff();
    for (int j = 0; j < n; ++j) {
      if (std::abs(v[j]) >= 0.1 * v_max) involved[j] = true;
    }
    if (e == 0) {
      for (int j = 0; j < n; ++j) {
        if (std::abs(v[j]) < 0.05 * v_max) continue;
        char buf[64];
        std::snprintf(buf, sizeof buf, "%s%+.2f %s", c.direction.empty() ? "" : " ", v[j] / v_max,
                      std::string(ParameterName(cols.list[j])).c_str());
        c.direction += buf;
      }
    }
  }
  for (int j = 0; j < n; ++j) {
    if (involved[j]) c.dependent.push_back(cols.list[j]);
  }
  return c;
}

Status CheckObservability(const Conditioning& c, const ExtendedFitOptions& options,
                          std::vector<std::string>* warnings) {
  char buf[512];
  if (!(c.condition <= options.refuse_condition)) {
    std::snprintf(buf, sizeof buf,
                  "parameters %s are not jointly observable: condition number %.3g of the "
                  "column-normalised normal matrix (refused above %.3g); near-null direction %s",
                  NameList(c.dependent).c_str(), c.condition, options.refuse_condition,
                  c.direction.c_str());
    return Status::FailedPrecondition(buf);
  }
  if (c.condition > options.warn_condition) {
    std::snprintf(buf, sizeof buf,
                  "weakly observable: condition number %.3g of the column-normalised normal "
                  "matrix (warned above %.3g); weakest direction %s, involving %s",
                  c.condition, options.warn_condition, c.direction.c_str(),
                  NameList(c.dependent).c_str());
    warnings->push_back(buf);
  }
  return Status::Ok();
}

// ---- report ----

double Rms(double sum_squares, double count) {
  return count > 0 ? std::sqrt(sum_squares / count) : 0.0;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

Status CheckOptions(const ExtendedFitOptions& o) {
  if (!o.initial.allFinite()) return Status::InvalidArgument("initial: non-finite value");
  if (!(o.initial[Index(Parameter::kRangeGain)] > -1.0)) {
    return Status::InvalidArgument("initial: RANGE_GAIN must be > -1");
  }
  if (o.loss != Loss::kSquared && !std::isfinite(o.loss_scale)) {
    return Status::InvalidArgument("loss_scale: non-finite");
  }
  if (o.noise) {
    const MeasurementNoise& n = *o.noise;
    for (const auto& [name, v] : {std::pair{"sigma_range_m", n.sigma_range_m},
                                  std::pair{"sigma_sin_phi_b", n.sigma_sin_phi_b},
                                  std::pair{"sigma_sin_phi_h", n.sigma_sin_phi_h}}) {
      if (!(v > 0.0) || !std::isfinite(v)) {
        return Status::InvalidArgument(std::string("noise.") + name + ": must be > 0 and finite");
      }
    }
  }
  if (!(o.max_iterations > 0) || !(o.max_evaluations > 0)) {
    return Status::InvalidArgument("max_iterations, max_evaluations: must be > 0");
  }
  if (!(o.initial_step > 0.0) || !(o.x_tolerance > 0.0) || !(o.parameter_tolerance > 0.0)) {
    return Status::InvalidArgument("initial_step, x_tolerance, parameter_tolerance: must be > 0");
  }
  if (!(o.outlier_weight > 0.0 && o.outlier_weight < 1.0)) {
    return Status::InvalidArgument("outlier_weight: must be in (0, 1)");
  }
  return Status::Ok();
}

const char* SolverName(Solver s) {
  switch (s) {
    case Solver::kClosedForm:
      return "closed form";
    case Solver::kLevenbergMarquardt:
      return "Levenberg-Marquardt";
    default:
      return "Nelder-Mead";
  }
}

const char* LossName(Loss l) {
  switch (l) {
    case Loss::kHuber:
      return "Huber";
    case Loss::kCauchy:
      return "Cauchy";
    default:
      return "squared";
  }
}

bool IsPaperDefault(const Columns& cols, const ExtendedFitOptions& o) {
  return cols.count == 3 && cols.has(Parameter::kEpsilon) && cols.has(Parameter::kTau) &&
         cols.has(Parameter::kBetaA) && o.loss == Loss::kSquared && !o.noise &&
         (o.solver == Solver::kNelderMead || o.solver == Solver::kClosedForm) &&
         o.initial.isZero(0.0);
}

// The residual norm of every sample in the model's space, for the automatic loss scale.
std::vector<double> ResidualNorms(const SampleModel& model, const Orientation& nominal,
                                  const Data& data, const FullBias& theta) {
  const ModelPoint m = internal::MakeModelPoint(nominal, theta);
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(data.samples));
  for (std::size_t i = 0; i < data.direction.size(); ++i) {
    for (std::size_t k = 0; k < data.direction[i].size(); ++k) {
      out.push_back(model.Residual(m, i, k, nullptr).norm());
    }
  }
  return out;
}

// 2.5 x the median residual norm, floored where the residuals vanish (noiseless data): 1e-3
// standard deviations, or 1e-6 of the references' RMS distance.
double ScaleFloor(bool measurement, double reference_rms_m) {
  return measurement ? 1e-3 : 1e-6 * reference_rms_m;
}
double AutomaticScale(const std::vector<double>& norms, double floor) {
  return std::max(2.5 * Median(norms), floor);
}

// Outliers and flagged tracks from the residual norms at the estimate (all tracks' samples in
// order); out->tracks must hold rms_after_m.
void ReportOutliers(const std::vector<FitTrack>& tracks, const std::vector<double>& norms,
                    const LossFunction& report, double outlier_weight, ExtendedFitSummary* out) {
  std::size_t flat = 0;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    std::int64_t track_outliers = 0;
    for (std::size_t k = 0; k < tracks[i].radar.size(); ++k, ++flat) {
      const double w = report.Weight(norms[flat] * norms[flat]);
      if (w < outlier_weight) {
        out->outliers.push_back({static_cast<int>(i), static_cast<std::int64_t>(k), w});
        ++track_outliers;
      }
    }
    if (tracks[i].radar.empty()) continue;
    const double fraction =
        static_cast<double>(track_outliers) / static_cast<double>(tracks[i].radar.size());
    if (fraction > 0.5) {
      out->flagged_tracks.push_back(
          {static_cast<int>(i), tracks[i].target_id, fraction, out->tracks[i].rms_after_m});
    }
  }
}

ParameterMatrix Correlation(const ParameterMatrix& cov) {
  const ParameterVector sd = cov.diagonal().cwiseMax(0.0).cwiseSqrt();
  ParameterMatrix out = cov;
  for (int i = 0; i < cov.rows(); ++i) {
    for (int j = 0; j < cov.cols(); ++j) {
      const double d = sd[i] * sd[j];
      out(i, j) = i == j ? 1.0 : (d > 0.0 ? cov(i, j) / d : 0.0);
    }
  }
  return out;
}

// The paper's fit through FitAlignment, with the extended report around it.
StatusOr<ExtendedFitSummary> FitPaper(const Orientation& nominal,
                                      const std::vector<FitTrack>& tracks, const Columns& cols,
                                      const ExtendedFitOptions& options) {
  FitOptions fo = options.paper_fit;
  fo.solver = options.solver;
  // Its residuals serve the outlier report; they are dropped after unless asked for.
  StatusOr<FitSummary> paper = FitAlignment(nominal, tracks, fo, true);
  if (!paper.ok()) return paper.status();
  ExtendedFitSummary out;
  out.parameters = cols.list;
  out.solver = options.solver;
  out.samples = paper->samples;
  out.value.head<3>() = paper->solution.bias;
  out.stddev.head<3>() = paper->bias_stddev;
  out.covariance = paper->solution.covariance;
  out.correlation = Correlation(out.covariance);
  out.corrected = paper->corrected;
  out.evaluations = paper->solution.evaluations;
  out.termination = paper->solution.termination;
  out.message = paper->message;
  out.rms_before_m = paper->rms_before_m;
  out.rms_after_m = paper->rms_after_m;
  const double n = static_cast<double>(paper->samples);
  out.cost_before = paper->rms_before_m * paper->rms_before_m * n;
  out.cost_after = paper->solution.objective_m2;
  StatusOr<Conditioning> c =
      Condition(paper->solution.normal_matrix, cols, options.refuse_condition);
  if (!c.ok()) return c.status();
  if (const Status s = CheckObservability(*c, options, &out.warnings); !s.ok()) return s;
  out.condition_number = c->condition;

  std::vector<double> norms;
  norms.reserve(static_cast<std::size_t>(paper->samples));
  double sum_b2 = 0.0;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    for (std::size_t k = 0; k < tracks[i].reference_m.size(); ++k) {
      norms.push_back(paper->tracks[i].residual_m[k].norm());
      sum_b2 += tracks[i].reference_m[k].squaredNorm();
    }
  }
  out.tracks = std::move(paper->tracks);
  const LossFunction report{Loss::kCauchy,
                            AutomaticScale(norms, ScaleFloor(false, std::sqrt(sum_b2 / n)))};
  ReportOutliers(tracks, norms, report, options.outlier_weight, &out);
  if (!options.include_residuals) {
    for (TrackResidual& t : out.tracks) t.residual_m = {};
  }
  return out;
}

}  // namespace

StatusOr<ExtendedFitSummary> FitExtended(const Orientation& nominal,
                                         const std::vector<FitTrack>& tracks,
                                         const ExtendedFitOptions& options) {
  const auto start_time = std::chrono::steady_clock::now();
  auto elapsed_s = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  };
  StatusOr<std::vector<Parameter>> params = CanonicalParameters(options.parameters);
  if (!params.ok()) return params.status();
  if (const Status s = CheckOptions(options); !s.ok()) return s;
  const Columns cols(*params);
  if (IsPaperDefault(cols, options)) {
    StatusOr<ExtendedFitSummary> paper = FitPaper(nominal, tracks, cols, options);
    if (paper.ok()) paper->time_s = elapsed_s();
    return paper;
  }
  if (options.solver == Solver::kClosedForm) {
    if (const Status s = ClosedFormApplies(cols, options); !s.ok()) return s;
  }
  const bool timed =
      cols.has(Parameter::kTimeBias) || options.initial[Index(Parameter::kTimeBias)] != 0.0;
  StatusOr<Data> prepared = Prepare(tracks, timed);
  if (!prepared.ok()) return prepared.status();
  const Data& data = *prepared;
  if (3 * data.samples <= cols.count) {
    return Status::FailedPrecondition("fewer residuals (" + std::to_string(3 * data.samples) +
                                      ") than parameters (" + std::to_string(cols.count) + ")");
  }
  const bool measurement = options.noise.has_value();

  ExtendedFitSummary out;
  out.parameters = cols.list;
  out.solver = options.solver;
  out.loss = options.loss;
  out.measurement_space = measurement;
  out.samples = data.samples;

  // One pass for the moments (position space), track by track: they serve the squared loss's
  // solvers, the observability test and the RMS before; the sample model serves the rest.
  const Mat3 w0 = SiteToAntenna(internal::AnglesOf(nominal, options.initial)).transpose();
  std::vector<Moments> track_moments;
  std::unique_ptr<MomentModel> moments;
  if (!measurement) {
    Moments total = Moments::Zero();
    for (std::size_t i = 0; i < tracks.size(); ++i) {
      track_moments.push_back(ReduceMoments(data, w0, i));
      total += track_moments.back();
    }
    moments = std::make_unique<MomentModel>(nominal, cols, w0, total);
  }
  SampleModel samples(nominal, cols, data, options.noise, LossFunction{});
  const CostModel& squared_model =
      moments ? static_cast<const CostModel&>(*moments) : static_cast<const CostModel&>(samples);

  // Observability at the start, with unit weights.
  Linearisation start;
  start.f = squared_model.Linearize(options.initial, &start.g, &start.h);
  const ParameterMatrix& h0 = start.h;
  const double squared_cost0 = start.f;
  {
    StatusOr<Conditioning> c = Condition(h0, cols, options.refuse_condition);
    if (!c.ok()) return c.status();
    if (cols.has(Parameter::kEpsilon) && cols.has(Parameter::kTau) && cols.has(Parameter::kBetaA) &&
        cols.has(Parameter::kEpsilonA)) {
      char buf[512];
      std::snprintf(buf, sizeof buf,
                    "parameters EPSILON, TAU, BETA_A, EPSILON_A are not jointly observable: "
                    "EPSILON_A with EPSILON, TAU and BETA_A is a fourth rotation (three "
                    "independent angles span every rotation); condition number %.3g, near-null "
                    "direction %s",
                    c->condition, c->direction.c_str());
      return Status::FailedPrecondition(buf);
    }
    if (const Status s = CheckObservability(*c, options, &out.warnings); !s.ok()) return s;
  }

  // Solve; with an automatic scale, twice (the scale from the start, then from that estimate).
  LossFunction loss{options.loss, options.loss_scale};
  const bool use_moments = moments && options.loss == Loss::kSquared;
  const CostModel& model = use_moments ? static_cast<const CostModel&>(*moments)
                                       : static_cast<const CostModel&>(samples);
  const double scale_floor = ScaleFloor(measurement, data.reference_rms_m);
  const bool automatic = options.loss != Loss::kSquared && !(options.loss_scale > 0.0);
  FullBias theta = options.initial;
  Solution solved;
  for (int round = 0; round < (automatic ? 2 : 1); ++round) {
    if (automatic) {
      loss.scale = AutomaticScale(ResidualNorms(samples, nominal, data, theta), scale_floor);
    }
    samples.set_loss(loss);
    StatusOr<Solution> s = Status::Internal("no solver ran");
    if (options.solver == Solver::kClosedForm) {
      s = SolveClosedForm(nominal, cols, theta, moments->moments(), w0);
    } else if (options.solver == Solver::kLevenbergMarquardt) {
      s = SolveLevenbergMarquardt(model, cols, theta, options,
                                  round == 0 && options.loss == Loss::kSquared ? &start : nullptr);
    } else {
      // Scaled variables from the Gauss-Newton diagonal at the start (see SolveNelderMead),
      // floored at 1 mm (or 1e-3 standard deviations) per sample for a start at the optimum.
      const double f_start =
          round == 0 && options.loss == Loss::kSquared ? squared_cost0 : model.Cost(theta);
      const double misfit = std::sqrt(std::max(f_start, 1e-6 * static_cast<double>(data.samples)));
      ParameterVector scale(cols.count);
      for (int j = 0; j < cols.count; ++j) scale[j] = misfit / std::sqrt(h0(j, j));
      s = SolveNelderMead(model, cols, theta, scale, options);
    }
    if (!s.ok()) return s.status();
    solved = std::move(s).value();
    theta = solved.theta;
    out.evaluations += solved.evaluations;
    out.iterations += solved.iterations;
    out.termination = solved.termination;
  }
  if (!theta.allFinite()) return Status::Internal("the solver returned a non-finite estimate");
  out.value = theta;
  out.corrected = internal::AnglesOf(nominal, theta);
  out.loss_scale = options.loss == Loss::kSquared ? 0.0 : loss.scale;

  // Sample by sample at the estimate (and at the start, where no moments give it): position
  // residuals always, whitened ones in measurement space, and the norms that the weights read.
  const ModelPoint m_before = internal::MakeModelPoint(nominal, options.initial);
  const ModelPoint m_after = internal::MakeModelPoint(nominal, theta);
  out.tracks.resize(tracks.size());
  std::vector<double> norms;
  norms.reserve(static_cast<std::size_t>(data.samples));
  double before_m2 = 0.0, after_m2 = 0.0, before_n = 0.0, after_n = 0.0, cost_before = 0.0;
  const CMatrix c_before = moments ? moments->C(m_before) : CMatrix::Zero();
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const FitTrack& t = tracks[i];
    TrackResidual& tr = out.tracks[i];
    double track_before = 0.0, track_after = 0.0;
    if (options.include_residuals) tr.residual_m.reserve(t.radar.size());
    if (moments) track_before = ((c_before * track_moments[i]).cwiseProduct(c_before)).sum();
    for (std::size_t k = 0; k < t.radar.size(); ++k) {
      const Vec3& p = data.direction[i][k];
      const Vec3& v = data.Velocity(i, k);
      const Vec3& acc = data.Acceleration(i, k);
      const Vec3 r1 = internal::PositionResidual(m_after, cols, p, t.radar[k].range_m,
                                                 t.reference_m[k], v, acc, nullptr);
      track_after += r1.squaredNorm();
      if (options.include_residuals) tr.residual_m.push_back(r1);
      if (measurement) {
        track_before += internal::PositionResidual(m_before, cols, p, t.radar[k].range_m,
                                                   t.reference_m[k], v, acc, nullptr)
                            .squaredNorm();
        const double e0 = samples.Residual(m_before, i, k, nullptr).squaredNorm();
        const double e1 = samples.Residual(m_after, i, k, nullptr).squaredNorm();
        before_n += e0;
        after_n += e1;
        cost_before += loss.Rho(e0);
        norms.push_back(std::sqrt(e1));
      } else {
        norms.push_back(r1.norm());
      }
    }
    tr.target_id = t.target_id;
    tr.samples = static_cast<std::int64_t>(t.radar.size());
    tr.rms_before_m = Rms(std::max(track_before, 0.0), static_cast<double>(tr.samples));
    tr.rms_after_m = Rms(track_after, static_cast<double>(tr.samples));
    before_m2 += track_before;
    after_m2 += track_after;
  }
  const double n_samples = static_cast<double>(data.samples);
  out.rms_before_m = Rms(std::max(before_m2, 0.0), n_samples);
  out.rms_after_m = Rms(after_m2, n_samples);
  if (measurement) {
    out.rms_normalised_before = Rms(before_n, 3.0 * n_samples);
    out.rms_normalised_after = Rms(after_n, 3.0 * n_samples);
  }

  // Weights: the fit's loss, or for the squared loss the Cauchy weights at the automatic scale
  // (for the report only).
  const LossFunction report = options.loss == Loss::kSquared
                                  ? LossFunction{Loss::kCauchy, AutomaticScale(norms, scale_floor)}
                                  : loss;
  ReportOutliers(tracks, norms, report, options.outlier_weight, &out);
  double sum_w = 0.0, sum_wq = 0.0;
  for (const double r : norms) {
    const double w = loss.Weight(r * r);
    sum_w += w;
    sum_wq += w * r * r;
  }

  // Uncertainty and conditioning at the estimate: LM's last linearisation is there already.
  ParameterVector g;
  ParameterMatrix h;
  if (solved.linearised) {
    h = solved.h;
    out.cost_after = solved.cost;
  } else {
    out.cost_after = model.Linearize(theta, &g, &h);
  }
  out.cost_before = measurement ? cost_before : model.Cost(options.initial);
  if (StatusOr<Conditioning> c = Condition(h, cols, options.refuse_condition); c.ok()) {
    out.condition_number = c->condition;
  } else {
    out.condition_number = kInf;
  }
  const ParameterMatrix inverse = h.ldlt().solve(ParameterMatrix::Identity(cols.count, cols.count));
  if (measurement) {
    out.covariance = inverse;
  } else {
    const double dof = 3.0 * sum_w - cols.count;
    out.covariance = (dof > 0.0 ? sum_wq / dof : 0.0) * inverse;
  }
  out.correlation = Correlation(out.covariance);
  for (int j = 0; j < cols.count; ++j) {
    out.stddev[Index(cols.list[j])] = std::sqrt(std::max(out.covariance(j, j), 0.0));
  }

  char buf[512];
  std::snprintf(buf, sizeof buf,
                "%s (%s space, %s loss%s): %s after %d iterations, %d evaluations; RMS %.3f m "
                "-> %.3f m over %lld samples; condition %.3g; %zu outliers, %zu tracks flagged",
                SolverName(options.solver), measurement ? "measurement" : "position",
                LossName(options.loss),
                options.loss == Loss::kSquared ? "" : Format(", scale %.4g", loss.scale).c_str(),
                out.termination.c_str(), out.iterations, out.evaluations, out.rms_before_m,
                out.rms_after_m, static_cast<long long>(out.samples), out.condition_number,
                out.outliers.size(), out.flagged_tracks.size());
  out.message = buf;
  out.time_s = elapsed_s();
  return out;
}

}  // namespace radalign::core
