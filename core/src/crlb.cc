#include "radalign/core/crlb.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace radalign::core {

Mat3 BiconicAngleJacobian(const Mat3& a, const std::array<Mat3, 3>& da,
                          const Vec3& reference_site_m) {
  const Vec3 r_a = a * reference_site_m;
  const double range = r_a.norm();
  const Vec3 p = r_a / range;
  // dR/dr = p^T, du/dr = (e_y - u p)^T / R, dv/dr = (e_z - v p)^T / R.
  Mat3 d_biconic_d_r;
  d_biconic_d_r.row(0) = p.transpose();
  d_biconic_d_r.row(1) = (Vec3::UnitY() - p[1] * p).transpose() / range;
  d_biconic_d_r.row(2) = (Vec3::UnitZ() - p[2] * p).transpose() / range;
  Mat3 d_r_d_theta;
  for (int i = 0; i < 3; ++i) d_r_d_theta.col(i) = da[i] * reference_site_m;
  return d_biconic_d_r * d_r_d_theta;
}

AngleFisherInformation::AngleFisherInformation(const Orientation& true_orientation,
                                               const MeasurementNoise& noise)
    : a_(SiteToAntenna(true_orientation)),
      da_(SiteToAntennaDerivatives(true_orientation)),
      noise_(noise) {}

void AngleFisherInformation::Add(const Vec3& reference_site_m) {
  const Mat3 j = BiconicAngleJacobian(a_, da_, reference_site_m);
  const Vec3 inverse_variance(1.0 / (noise_.sigma_range_m * noise_.sigma_range_m),
                              1.0 / (noise_.sigma_sin_phi_b * noise_.sigma_sin_phi_b),
                              1.0 / (noise_.sigma_sin_phi_h * noise_.sigma_sin_phi_h));
  information_.noalias() += j.transpose() * inverse_variance.asDiagonal() * j;
}

StatusOr<AngleBias> AngleFisherInformation::Stddev() const {
  const Eigen::SelfAdjointEigenSolver<Mat3> eig(information_, Eigen::EigenvaluesOnly);
  if (!(eig.eigenvalues()[0] > 1e-12 * eig.eigenvalues()[2])) {
    return Status::FailedPrecondition(
        "Fisher information is singular: the angles are not observable");
  }
  const Mat3 covariance = information_.ldlt().solve(Mat3::Identity());
  return AngleBias(covariance.diagonal().cwiseSqrt());
}

}  // namespace radalign::core
