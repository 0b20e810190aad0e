#include "radalign/core/frames.h"

#include <cmath>
#include <string>

namespace radalign::core {

Orientation WithBias(const Orientation& nominal, const AngleBias& bias) {
  Orientation o = nominal;
  o.epsilon_rad += bias[0];
  o.tau_rad += bias[1];
  o.beta_a_rad += bias[2];
  return o;
}

Mat3 BetaMatrix(double beta_rad) {
  const double c = std::cos(beta_rad), s = std::sin(beta_rad);
  Mat3 m;
  m << c, 0, s, 0, 1, 0, -s, 0, c;
  return m;
}

Mat3 EpsilonMatrix(double epsilon_rad) {
  const double c = std::cos(epsilon_rad), s = std::sin(epsilon_rad);
  Mat3 m;
  m << c, s, 0, -s, c, 0, 0, 0, 1;
  return m;
}

Mat3 TauMatrix(double tau_rad) {
  const double c = std::cos(tau_rad), s = std::sin(tau_rad);
  Mat3 m;
  m << 1, 0, 0, 0, c, s, 0, -s, c;
  return m;
}

Mat3 PlatformMatrix(double epsilon_rad, double tau_rad, double beta_rad) {
  return PlatformMatrix({std::cos(epsilon_rad), std::sin(epsilon_rad)},
                        {std::cos(tau_rad), std::sin(tau_rad)},
                        {std::cos(beta_rad), std::sin(beta_rad)});
}

Mat3 PlatformMatrix(const Eigen::Vector2d& epsilon_cs, const Eigen::Vector2d& tau_cs,
                    const Eigen::Vector2d& beta_cs) {
  const double ce = epsilon_cs[0], se = epsilon_cs[1];
  const double ct = tau_cs[0], st = tau_cs[1];
  const double cb = beta_cs[0], sb = beta_cs[1];
  // A_tau A_eps = [ce se 0; -ct se ct ce st; st se -st ce ct], then rows 0 and 2 mix by A_beta.
  Mat3 m;
  m << cb * ce + sb * st * se, cb * se - sb * st * ce, sb * ct,  //
      -ct * se, ct * ce, st,                                     //
      -sb * ce + cb * st * se, -sb * se - cb * st * ce, cb * ct;
  return m;
}

Mat3 SiteToAntenna(const Orientation& o) {
  return EpsilonMatrix(o.epsilon_a_rad) * PlatformMatrix(o.epsilon_rad, o.tau_rad, o.beta_a_rad);
}

namespace {
// Derivatives of the elementary matrices with respect to their angle.
Mat3 BetaMatrixDerivative(double beta_rad) {
  const double c = std::cos(beta_rad), s = std::sin(beta_rad);
  Mat3 m;
  m << -s, 0, c, 0, 0, 0, -c, 0, -s;
  return m;
}
Mat3 EpsilonMatrixDerivative(double epsilon_rad) {
  const double c = std::cos(epsilon_rad), s = std::sin(epsilon_rad);
  Mat3 m;
  m << -s, c, 0, -c, -s, 0, 0, 0, 0;
  return m;
}
Mat3 TauMatrixDerivative(double tau_rad) {
  const double c = std::cos(tau_rad), s = std::sin(tau_rad);
  Mat3 m;
  m << 0, 0, 0, 0, -s, c, 0, -c, -s;
  return m;
}
}  // namespace

std::array<Mat3, 3> SiteToAntennaDerivatives(const Orientation& o) {
  const Mat3 ea = EpsilonMatrix(o.epsilon_a_rad);
  const Mat3 b = BetaMatrix(o.beta_a_rad);
  const Mat3 t = TauMatrix(o.tau_rad);
  const Mat3 e = EpsilonMatrix(o.epsilon_rad);
  return {ea * b * t * EpsilonMatrixDerivative(o.epsilon_rad),
          ea * b * TauMatrixDerivative(o.tau_rad) * e,
          ea * BetaMatrixDerivative(o.beta_a_rad) * t * e};
}

Status CheckBiconic(const Biconic& b) {
  if (IsValidBiconic(b)) return Status::Ok();
  if (!std::isfinite(b.range_m) || !std::isfinite(b.sin_phi_b) || !std::isfinite(b.sin_phi_h)) {
    return Status::InvalidArgument("non-finite value");
  }
  if (b.range_m <= 0.0) return Status::InvalidArgument("range_m must be > 0");
  return Status::InvalidArgument("sin_phi_b^2 + sin_phi_h^2 > 1");  // the only rule left
}

Biconic AntennaToBiconic(const Vec3& r_a) {
  const double range = r_a.norm();
  return {range, r_a[1] / range, r_a[2] / range};
}

bool InBiconicDomain(const Vec3& r_a) { return r_a[0] >= 0.0 && r_a.squaredNorm() > 0.0; }

Biconic SiteToBiconic(const Mat3& site_to_antenna, const Vec3& r_m) {
  return AntennaToBiconic(site_to_antenna * r_m);
}

Vec3 BiconicToSite(const Mat3& site_to_antenna, const Biconic& b) {
  return site_to_antenna.transpose() * BiconicToAntenna(b);
}

BiconicRates SiteToBiconicRates(const Mat3& site_to_antenna, const Vec3& r_m, const Vec3& v_m) {
  const double range = r_m.norm();
  const double range_rate = r_m.dot(v_m) / range;
  const Vec3 p = site_to_antenna * r_m / range;
  const Vec3 p_dot = (site_to_antenna * v_m - range_rate * p) / range;
  return {range_rate, p_dot[1], p_dot[2]};
}

Vec3 BiconicRatesToSite(const Mat3& site_to_antenna, const Biconic& b, const BiconicRates& rates) {
  const Vec3 p = DirectionCosines(b.sin_phi_b, b.sin_phi_h);
  // p[0] = sqrt(1 - u^2 - v^2), so its rate follows from u, v and their rates.
  const double p0_dot =
      -(b.sin_phi_b * rates.sin_phi_b_rate_per_s + b.sin_phi_h * rates.sin_phi_h_rate_per_s) / p[0];
  const Vec3 p_dot(p0_dot, rates.sin_phi_b_rate_per_s, rates.sin_phi_h_rate_per_s);
  return site_to_antenna.transpose() * (rates.range_rate_mps * p + b.range_m * p_dot);
}

}  // namespace radalign::core
