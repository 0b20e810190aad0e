// Frames, orientation and biconic coordinates (ALIGNMENT.md "Frames", "Orientation"; paper eqs. 1,
// 4-7).
//
// Site frame: X north, Y up, Z east (right-handed), metres, origin at the antenna phase centre.
// Antenna frame: Xa the face normal (boresight), Ya in the antenna's vertical plane, Za completing
// the triple; defined for xa >= 0. Biconic coordinates of a point: R = |r_a|, u = sin(phi_B) = ya /
// R, v = sin(phi_H) = za / R, and back r_a = R p with p = [sqrt(1 - u^2 - v^2), u, v]. The
// orientation matrix A = A_eps_a * A_beta_a * A_tau * A_eps maps site to antenna: r_a = A r_m. All
// vectors are Eigen 3-vectors in the order of their frame's axes; angles are radians.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <numbers>

#include "radalign/core/status.h"

namespace radalign::core {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

inline constexpr double kArcsecPerRad = 648000.0 / std::numbers::pi;
inline constexpr double kRadPerDeg = std::numbers::pi / 180.0;

// The four orientation angles of the radar. Nominal values are what the radar is configured with.
struct Orientation {
  double epsilon_rad = 0.0;    // platform non-perpendicularity about Z
  double tau_rad = 0.0;        // platform non-perpendicularity about X
  double beta_a_rad = 0.0;     // antenna azimuth, from north towards east (about Y)
  double epsilon_a_rad = 0.0;  // antenna tilt: elevation of the face normal (about Z)
};

// The three fitted biases, in this order everywhere: (d_epsilon, d_tau, d_beta_a), radians.
// true = nominal + bias.
using AngleBias = Vec3;

Orientation WithBias(const Orientation& nominal, const AngleBias& bias);

// Elementary matrices (site -> rotated); the transposes of the active rotations.
Mat3 BetaMatrix(double beta_rad);        // about Y
Mat3 EpsilonMatrix(double epsilon_rad);  // about Z; the same form serves eps_a
Mat3 TauMatrix(double tau_rad);          // about X

// A_beta A_tau A_eps multiplied out: the platform part of A, which the fit rebuilds per evaluation.
Mat3 PlatformMatrix(double epsilon_rad, double tau_rad, double beta_rad);
// The same from each angle's cosine and sine.
Mat3 PlatformMatrix(const Eigen::Vector2d& epsilon_cs, const Eigen::Vector2d& tau_cs,
                    const Eigen::Vector2d& beta_cs);

// A(eps, tau, beta_a; eps_a) = A_eps_a A_beta_a A_tau A_eps: site -> antenna (paper eq. 4).
Mat3 SiteToAntenna(const Orientation& o);

// dA/d(eps), dA/d(tau), dA/d(beta_a) at o: the Jacobians that the fit and the CRLB need.
std::array<Mat3, 3> SiteToAntennaDerivatives(const Orientation& o);

struct Biconic {
  double range_m = 0.0;
  double sin_phi_b = 0.0;  // u
  double sin_phi_h = 0.0;  // v
};

struct BiconicRates {
  double range_rate_mps = 0.0;
  double sin_phi_b_rate_per_s = 0.0;
  double sin_phi_h_rate_per_s = 0.0;
};

// R > 0, u^2 + v^2 <= 1 and finite: the test for hot loops, inline so that it costs no call.
inline bool IsValidBiconic(const Biconic& b) {
  const double u = b.sin_phi_b, v = b.sin_phi_h;
  return std::isfinite(b.range_m) && std::isfinite(u) && std::isfinite(v) && b.range_m > 0.0 &&
         u * u + v * v <= 1.0;
}

// The same check with a message that names the violated rule.
Status CheckBiconic(const Biconic& b);

// p = [sqrt(1 - u^2 - v^2), u, v]. Requires u^2 + v^2 <= 1 (clamped at the rim against rounding).
// Inline, as the fit's per-sample loops call them.
inline Vec3 DirectionCosines(double sin_phi_b, double sin_phi_h) {
  const double c2 = 1.0 - sin_phi_b * sin_phi_b - sin_phi_h * sin_phi_h;
  return {std::sqrt(c2 > 0.0 ? c2 : 0.0), sin_phi_b, sin_phi_h};
}

inline Vec3 BiconicToAntenna(const Biconic& b) {
  return b.range_m * DirectionCosines(b.sin_phi_b, b.sin_phi_h);
}
// Requires r_a != 0 and xa >= 0 (the biconic domain); call InBiconicDomain first where unsure.
Biconic AntennaToBiconic(const Vec3& r_a);
bool InBiconicDomain(const Vec3& r_a);

// Positions, paper eq. 1: r_m = A^T R p.
Biconic SiteToBiconic(const Mat3& site_to_antenna, const Vec3& r_m);
Vec3 BiconicToSite(const Mat3& site_to_antenna, const Biconic& b);

// Velocities, paper eqs. 5-7 as corrected in the spec: v_m = A^T (Rdot p + R pdot),
// Rdot = r_m . v_m / R, pdot = (A v_m - Rdot p) / R.
BiconicRates SiteToBiconicRates(const Mat3& site_to_antenna, const Vec3& r_m, const Vec3& v_m);
Vec3 BiconicRatesToSite(const Mat3& site_to_antenna, const Biconic& b, const BiconicRates& rates);

}  // namespace radalign::core
