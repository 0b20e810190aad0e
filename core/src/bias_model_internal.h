// The extended bias model's residuals and analytic Jacobians, shared by the fit (extended_fit.cc)
// and the bound (crlb.cc). Conventions in fit.h.
#pragma once

#include <array>
#include <cmath>
#include <vector>

#include "radalign/core/bias_model.h"
#include "radalign/core/crlb.h"
#include "radalign/core/frames.h"

namespace radalign::core::internal {

// Which columns of the Jacobian the estimated parameters occupy.
struct Columns {
  std::array<int, kParameterCount> column;  // -1 when held
  std::vector<Parameter> list;              // in Parameter order
  int count = 0;

  explicit Columns(const std::vector<Parameter>& parameters) : list(parameters) {
    column.fill(-1);
    for (const Parameter p : parameters) column[Index(p)] = count++;
  }
  // Without the list, for hot loops that only need the columns.
  Columns(const std::array<int, kParameterCount>& columns, int columns_used)
      : column(columns), count(columns_used) {}
  bool has(Parameter p) const { return column[Index(p)] >= 0; }
};

// 3 x P with P <= kParameterCount, on the stack.
using SampleJacobian = Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kParameterCount>;

// Everything that depends on theta alone.
struct ModelPoint {
  Mat3 a;                  // A(nominal + angles): site -> antenna
  std::array<Mat3, 4> da;  // dA/d(eps, tau, beta_a, eps_a)
  double gain = 1.0;       // 1 + k
  double range_bias_m = 0.0;
  double time_bias_s = 0.0;
  Vec3 site_m = Vec3::Zero();
};

inline Orientation AnglesOf(const Orientation& nominal, const FullBias& theta) {
  return {nominal.epsilon_rad + theta[Index(Parameter::kEpsilon)],
          nominal.tau_rad + theta[Index(Parameter::kTau)],
          nominal.beta_a_rad + theta[Index(Parameter::kBetaA)],
          nominal.epsilon_a_rad + theta[Index(Parameter::kEpsilonA)]};
}

inline ModelPoint MakeModelPoint(const Orientation& nominal, const FullBias& theta) {
  const Orientation o = AnglesOf(nominal, theta);
  ModelPoint m;
  m.a = SiteToAntenna(o);
  const std::array<Mat3, 3> d = SiteToAntennaDerivatives(o);
  m.da = {d[0], d[1], d[2], Mat3::Zero()};
  const double c = std::cos(o.epsilon_a_rad), s = std::sin(o.epsilon_a_rad);
  Mat3 d_tilt;
  d_tilt << -s, c, 0, -c, -s, 0, 0, 0, 0;
  m.da[3] = d_tilt * PlatformMatrix(o.epsilon_rad, o.tau_rad, o.beta_a_rad);
  m.gain = 1.0 + theta[Index(Parameter::kRangeGain)];
  m.range_bias_m = theta[Index(Parameter::kRangeBias)];
  m.time_bias_s = theta[Index(Parameter::kTimeBias)];
  m.site_m = theta.segment<3>(Index(Parameter::kSiteNorth));
  return m;
}

// b(t - dt) from the reference at the stamp and its derivatives there.
inline Vec3 ReferenceAt(const ModelPoint& m, const Vec3& b, const Vec3& velocity,
                        const Vec3& acceleration) {
  const double dt = m.time_bias_s;
  return b - dt * velocity + 0.5 * dt * dt * acceleration;
}

// Position residual r = A^T ((R - dR)/(1 + k)) p + s - b(t - dt), metres; J = dr/dtheta.
inline Vec3 PositionResidual(const ModelPoint& m, const Columns& cols, const Vec3& p,
                             double range_m, const Vec3& b, const Vec3& velocity,
                             const Vec3& acceleration, SampleJacobian* jac) {
  const double corrected_range = (range_m - m.range_bias_m) / m.gain;
  const Vec3 x_a = corrected_range * p;
  const Vec3 r = m.a.transpose() * x_a + m.site_m - ReferenceAt(m, b, velocity, acceleration);
  if (jac == nullptr) return r;
  jac->resize(3, cols.count);
  for (int i = 0; i < 4; ++i) {
    if (const int c = cols.column[i]; c >= 0) jac->col(c) = m.da[i].transpose() * x_a;
  }
  const int c_bias = cols.column[Index(Parameter::kRangeBias)];
  const int c_gain = cols.column[Index(Parameter::kRangeGain)];
  if (c_bias >= 0 || c_gain >= 0) {
    const Vec3 wp = m.a.transpose() * p;
    if (c_bias >= 0) jac->col(c_bias) = -wp / m.gain;
    if (c_gain >= 0) jac->col(c_gain) = -wp * (corrected_range / m.gain);
  }
  if (const int c = cols.column[Index(Parameter::kTimeBias)]; c >= 0) {
    jac->col(c) = velocity - m.time_bias_s * acceleration;
  }
  for (int j = 0; j < 3; ++j) {
    if (const int c = cols.column[Index(Parameter::kSiteNorth) + j]; c >= 0) {
      jac->col(c) = Vec3::Unit(j);
    }
  }
  return r;
}

// Predicted measurement h = ((1 + k)|x| + dR, x[1]/|x|, x[2]/|x|), x = A (b(t - dt) - s), and
// dh/dtheta. Requires x != 0.
inline Vec3 PredictMeasurement(const ModelPoint& m, const Columns& cols, const Vec3& b,
                               const Vec3& velocity, const Vec3& acceleration,
                               SampleJacobian* jac) {
  const Vec3 y = ReferenceAt(m, b, velocity, acceleration) - m.site_m;
  const Vec3 x = m.a * y;
  const double range = x.norm();
  const Vec3 q = x / range;
  const Vec3 h(m.gain * range + m.range_bias_m, q[1], q[2]);
  if (jac == nullptr) return h;
  // dh/dx: rows (1 + k) q^T, (e_y - u q)^T / R, (e_z - v q)^T / R.
  Mat3 dh_dx;
  dh_dx.row(0) = m.gain * q.transpose();
  dh_dx.row(1) = (Vec3::UnitY() - q[1] * q).transpose() / range;
  dh_dx.row(2) = (Vec3::UnitZ() - q[2] * q).transpose() / range;
  jac->resize(3, cols.count);
  for (int i = 0; i < 4; ++i) {
    if (const int c = cols.column[i]; c >= 0) jac->col(c) = dh_dx * (m.da[i] * y);
  }
  if (const int c = cols.column[Index(Parameter::kRangeBias)]; c >= 0) {
    jac->col(c) = Vec3::UnitX();
  }
  if (const int c = cols.column[Index(Parameter::kRangeGain)]; c >= 0) {
    jac->col(c) = Vec3(range, 0.0, 0.0);
  }
  if (const int c = cols.column[Index(Parameter::kTimeBias)]; c >= 0) {
    jac->col(c) = dh_dx * (m.a * (m.time_bias_s * acceleration - velocity));
  }
  bool any_site = false;
  for (int j = 0; j < 3; ++j) any_site |= cols.column[Index(Parameter::kSiteNorth) + j] >= 0;
  if (any_site) {
    const Mat3 dh_ds = -dh_dx * m.a;
    for (int j = 0; j < 3; ++j) {
      if (const int c = cols.column[Index(Parameter::kSiteNorth) + j]; c >= 0) {
        jac->col(c) = dh_ds.col(j);
      }
    }
  }
  return h;
}

// Whitened measurement residual e = diag(inverse_sigma)(z - h); J = de/dtheta.
inline Vec3 MeasurementResidual(const ModelPoint& m, const Columns& cols, const Vec3& inverse_sigma,
                                const Biconic& z, const Vec3& b, const Vec3& velocity,
                                const Vec3& acceleration, SampleJacobian* jac) {
  const Vec3 h = PredictMeasurement(m, cols, b, velocity, acceleration, jac);
  if (jac != nullptr) *jac = -(inverse_sigma.asDiagonal() * (*jac));
  return inverse_sigma.cwiseProduct(Vec3(z.range_m, z.sin_phi_b, z.sin_phi_h) - h);
}

// The reference's velocity and acceleration at each stamp, from the quadratic through the sample
// and its neighbours (the first or last three at the ends). Needs >= 3 samples with increasing
// times; times are taken relative to each stamp, so epoch seconds lose nothing.
inline void ReferenceDerivatives(const std::vector<double>& time_s,
                                 const std::vector<Vec3>& reference_m, std::vector<Vec3>* velocity,
                                 std::vector<Vec3>* acceleration) {
  const std::size_t n = reference_m.size();
  velocity->assign(n, Vec3::Zero());
  acceleration->assign(n, Vec3::Zero());
  if (n < 3) return;
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t j = k == 0 ? 1 : (k == n - 1 ? n - 2 : k);  // middle node
    // Nodes relative to t_k.
    const double x0 = time_s[j - 1] - time_s[k], x1 = time_s[j] - time_s[k],
                 x2 = time_s[j + 1] - time_s[k];
    const double d0 = (x0 - x1) * (x0 - x2), d2 = (x2 - x0) * (x2 - x1);
    // Lagrange basis derivatives at 0: L_i'(0) = -(sum of the other nodes) / d_i, L_i'' = 2/d_i
    // with d_i the product of (x_i - x_other). They sum to zero, so they act on differences from
    // the middle node: a reference at rest gives exactly zero.
    const Vec3 before = reference_m[j - 1] - reference_m[j];
    const Vec3 after = reference_m[j + 1] - reference_m[j];
    (*velocity)[k] = (-(x1 + x2) / d0) * before + (-(x0 + x1) / d2) * after;
    (*acceleration)[k] = (2.0 / d0) * before + (2.0 / d2) * after;
  }
}

}  // namespace radalign::core::internal
