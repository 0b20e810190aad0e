// The fit's cost models, one per form of the data (fit.h "One pass"): the per-sample model (any
// loss, position or measurement space), the 16 x 16 moments (position space, squared loss) and
// the paper's 3 x 3 reduction (alignment_reduction.h) for the one LM. All minimise F(theta) =
// sum_k rho(|r_k|^2) with the residuals of bias_model_internal.h.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <vector>

#include "bias_model_internal.h"
#include "interruption.h"
#include "radalign/core/alignment_reduction.h"
#include "radalign/core/fit.h"

namespace radalign::core::internal {

inline constexpr double kInf = std::numeric_limits<double>::infinity();

// EPSILON, TAU, BETA_A: the paper's set.
const std::vector<Parameter>& PaperParameters();

// Per sample on the squared residual norm q (fit.h "Loss").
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

// The samples converted once: directions, and the reference's derivatives when timed.
struct Data {
  std::span<const FitTrack> tracks;
  std::vector<std::vector<Vec3>> direction;  // p(u, v) per sample
  bool timed = false;                        // the time bias is in play
  std::vector<std::vector<Vec3>> velocity, acceleration;
  std::int64_t samples = 0;
  double reference_rms_m = 0.0;         // sqrt(mean |b|^2), for rounding floors
  const StopRequested* stop = nullptr;  // polled by every pass over the samples

  const Vec3& Velocity(std::size_t i, std::size_t k) const {
    static const Vec3 kZero = Vec3::Zero();
    return timed ? velocity[i][k] : kZero;
  }
  const Vec3& Acceleration(std::size_t i, std::size_t k) const {
    static const Vec3 kZero = Vec3::Zero();
    return timed ? acceleration[i][k] : kZero;
  }
};

// The first broken precondition of sample k of track i (CheckBiconic's order, then the
// reference), with its SampleLocation.
Status CheckSample(const Biconic& b, const Vec3& reference_m, std::size_t i, std::size_t k);

// Checks the tracks (fit.h "Fit" preconditions; a bad sample gives its SampleLocation) and
// converts them.
StatusOr<Data> Prepare(std::span<const FitTrack> tracks, bool timed);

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
    const FitTrack& t = data_.tracks[i];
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
        PollStop(data_.stop, k);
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
        PollStop(data_.stop, k);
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
// The paper's reduction about W0 is its rotation block: S = Z[kA, kA], E = Z[kE, kA], J_W0 =
// tr Z[kE, kE] (alignment_reduction.h).
using Moments = Eigen::Matrix<double, 16, 16>;
using CMatrix = Eigen::Matrix<double, 3, 16>;
inline constexpr int kE = 0, kA = 3, kP = 6, kV = 9, kAcc = 12, kOne = 15;

// One track's moments.
Moments ReduceMoments(const Data& data, const Mat3& w0, std::size_t i);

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

// The paper's three angles on the 3 x 3 reduction about W0, for the one LM: with r = e0 + D a, D =
// A^T(theta) - W0, g_i = tr(dW_i^T (E0 + D S)) and H_ij = tr(dW_i^T dW_j S); O(1) per call.
class ReducedModel final : public CostModel {
 public:
  ReducedModel(const Orientation& nominal, const AlignmentReduction& about_w0, const Mat3& w0,
               const ReducedObjective& objective)
      : nominal_(nominal), about_w0_(about_w0), w0_(w0), objective_(objective) {}
  double Cost(const FullBias& theta) const override { return objective_(theta.head<3>()); }
  double Linearize(const FullBias& theta, ParameterVector* g, ParameterMatrix* h) const override;

 private:
  Orientation nominal_;
  AlignmentReduction about_w0_;
  Mat3 w0_;
  const ReducedObjective& objective_;
};

// The residual norm of every sample in the model's space, for the automatic loss scale.
std::vector<double> ResidualNorms(const SampleModel& model, const Orientation& nominal,
                                  const Data& data, const FullBias& theta);

}  // namespace radalign::core::internal
