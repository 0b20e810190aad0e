#include "radalign/core/crlb.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <string>

#include "bias_model_internal.h"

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

namespace radalign::core {

StatusOr<std::vector<Parameter>> CanonicalParameters(const std::vector<Parameter>& parameters) {
  if (parameters.empty())
    return std::vector<Parameter>{Parameter::kEpsilon, Parameter::kTau, Parameter::kBetaA};
  std::array<int, kParameterCount> seen;
  seen.fill(-1);
  for (std::size_t i = 0; i < parameters.size(); ++i) {
    const int p = Index(parameters[i]);
    const std::string path = "parameters[" + std::to_string(i) + "]";
    if (p < 0 || p >= kParameterCount) {
      return Status::InvalidArgument(path + ": unknown parameter " + std::to_string(p));
    }
    if (seen[p] >= 0) {
      return Status::InvalidArgument(path + ": " + std::string(kParameterNames[p]) +
                                     " listed twice (also parameters[" + std::to_string(seen[p]) +
                                     "])");
    }
    seen[p] = static_cast<int>(i);
  }
  std::vector<Parameter> out;
  for (int p = 0; p < kParameterCount; ++p) {
    if (seen[p] >= 0) out.push_back(static_cast<Parameter>(p));
  }
  return out;
}

FisherInformation::FisherInformation(const Orientation& nominal, const FullBias& truth,
                                     std::vector<Parameter> parameters,
                                     const MeasurementNoise& noise)
    : nominal_(nominal),
      truth_(truth),
      parameters_(std::move(parameters)),
      inverse_sigma_(1.0 / noise.sigma_range_m, 1.0 / noise.sigma_sin_phi_b,
                     1.0 / noise.sigma_sin_phi_h),
      information_(ParameterMatrix::Zero(static_cast<int>(parameters_.size()),
                                         static_cast<int>(parameters_.size()))) {
  const internal::ModelPoint m = internal::MakeModelPoint(nominal_, truth_);
  a_ = m.a;
  da_ = m.da;
  column_ = internal::Columns(parameters_).column;
}

void FisherInformation::Add(const Vec3& reference_site_m, const Vec3& velocity_mps,
                            const Vec3& acceleration_mps2) {
  const internal::Columns cols(column_, static_cast<int>(parameters_.size()));
  internal::ModelPoint m;
  m.a = a_;
  m.da = da_;
  m.gain = 1.0 + truth_[Index(Parameter::kRangeGain)];
  m.range_bias_m = truth_[Index(Parameter::kRangeBias)];
  m.time_bias_s = truth_[Index(Parameter::kTimeBias)];
  m.site_m = truth_.segment<3>(Index(Parameter::kSiteNorth));
  internal::SampleJacobian j;
  internal::PredictMeasurement(m, cols, reference_site_m, velocity_mps, acceleration_mps2, &j);
  const internal::SampleJacobian whitened = inverse_sigma_.asDiagonal() * j;
  information_.noalias() += whitened.transpose() * whitened;
}

StatusOr<ParameterUncertainty> FisherInformation::Bound() const {
  const int n = static_cast<int>(parameters_.size());
  ParameterUncertainty out;
  out.parameters = parameters_;
  if (n == 0) return out;
  ParameterVector d(n);
  for (int i = 0; i < n; ++i) {
    if (!(information_(i, i) > 0.0)) {
      return Status::FailedPrecondition(
          "Fisher information is singular: " + std::string(ParameterName(parameters_[i])) +
          " does not change the measurements");
    }
    d[i] = 1.0 / std::sqrt(information_(i, i));
  }
  const ParameterMatrix normalised = d.asDiagonal() * information_ * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<ParameterMatrix> eig(normalised, Eigen::EigenvaluesOnly);
  if (!(eig.eigenvalues()[0] > 1e-12 * eig.eigenvalues()[n - 1])) {
    return Status::FailedPrecondition(
        "Fisher information is singular: the parameters are not jointly observable");
  }
  // Inverse of the normalised matrix, scaled back: better conditioned than inverting I itself.
  const ParameterMatrix inverse = normalised.ldlt().solve(ParameterMatrix::Identity(n, n));
  out.covariance = d.asDiagonal() * inverse * d.asDiagonal();
  out.correlation = out.covariance;
  for (int i = 0; i < n; ++i) {
    out.stddev[Index(parameters_[i])] = std::sqrt(out.covariance(i, i));
  }
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < n; ++k) {
      out.correlation(i, k) =
          out.covariance(i, k) / std::sqrt(out.covariance(i, i) * out.covariance(k, k));
    }
  }
  return out;
}

StatusOr<ParameterUncertainty> ExtendedCrlb(const Orientation& nominal, const FullBias& truth,
                                            const std::vector<Parameter>& parameters,
                                            const std::vector<FitTrack>& tracks,
                                            const MeasurementNoise& noise) {
  StatusOr<std::vector<Parameter>> params = CanonicalParameters(parameters);
  if (!params.ok()) return params.status();
  if (!(noise.sigma_range_m > 0.0) || !(noise.sigma_sin_phi_b > 0.0) ||
      !(noise.sigma_sin_phi_h > 0.0)) {
    return Status::InvalidArgument("noise: every sigma must be > 0");
  }
  FisherInformation fisher(nominal, truth, *params, noise);
  std::vector<Vec3> velocity, acceleration;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const FitTrack& t = tracks[i];
    const std::string track = "tracks[" + std::to_string(i) + "]";
    if (t.time_s.size() != t.reference_m.size()) {
      return Status::InvalidArgument(track + ": " + std::to_string(t.time_s.size()) +
                                     " times but " + std::to_string(t.reference_m.size()) +
                                     " reference positions");
    }
    internal::ReferenceDerivatives(t.time_s, t.reference_m, &velocity, &acceleration);
    for (std::size_t k = 0; k < t.reference_m.size(); ++k) {
      fisher.Add(t.reference_m[k], velocity[k], acceleration[k]);
    }
  }
  return fisher.Bound();
}

}  // namespace radalign::core
