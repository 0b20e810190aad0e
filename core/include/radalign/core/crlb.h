// Cramer-Rao bound of the three angle biases for raw measurements (ALIGNMENT.md "Uncertainty").
//
// Each sample measures h_k(theta) = biconic(A(nominal + theta) b_k) with independent Gaussian noise
// diag(sigma_R^2, sigma_u^2, sigma_v^2); the Fisher information is I = sum_k J_k^T Sigma^-1 J_k
// with J_k = d(R, u, v)_k / d theta (R does not depend on the angles). The bound is I^-1.
#pragma once

#include <vector>

#include "radalign/core/frames.h"
#include "radalign/core/scenario.h"
#include "radalign/core/status.h"

namespace radalign::core {

// Adds samples one at a time, so a Monte Carlo can read the bound at each report time.
class AngleFisherInformation {
 public:
  AngleFisherInformation(const Orientation& true_orientation, const MeasurementNoise& noise);
  void Add(const Vec3& reference_site_m);
  const Mat3& information() const { return information_; }
  // sqrt(diag(I^-1)); fails when I is singular.
  StatusOr<AngleBias> Stddev() const;

 private:
  Mat3 a_;
  std::array<Mat3, 3> da_;
  MeasurementNoise noise_;
  Mat3 information_ = Mat3::Zero();
};

// d(R, u, v)/d theta for one reference point: rows R, u, v; columns d_eps, d_tau, d_beta_a.
Mat3 BiconicAngleJacobian(const Mat3& a, const std::array<Mat3, 3>& da,
                          const Vec3& reference_site_m);

}  // namespace radalign::core
