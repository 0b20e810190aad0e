// Cramer-Rao bound of the bias parameters for raw measurements (ALIGNMENT.md "Uncertainty", "The
// extended bias model").
//
// Each sample measures h_k(theta) = biconic(A(nominal + theta) b_k) with independent Gaussian noise
// diag(sigma_R^2, sigma_u^2, sigma_v^2); the Fisher information is I = sum_k J_k^T Sigma^-1 J_k
// with J_k = d(R, u, v)_k / d theta (R does not depend on the angles). The bound is I^-1.
//
// The extended bound (FisherInformation, ExtendedCrlb) does the same for any subset of FullBias
// with the measurement model of fit.h: h_k = ((1 + k)|x| + dR, x[1]/|x|, x[2]/|x|),
// x = A(nominal + angles)(b(t_k - dt) - s), evaluated at the true parameters.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "radalign/core/bias_model.h"
#include "radalign/core/fit.h"
#include "radalign/core/frames.h"
#include "radalign/core/measurement_noise.h"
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

// The parameters in Parameter order; empty gives the paper's three. Refuses duplicates and values
// outside the enum, naming them ("parameters[3]: EPSILON listed twice").
StatusOr<std::vector<Parameter>> CanonicalParameters(const std::vector<Parameter>& parameters);

// Standard deviations and correlations of a parameter set.
struct ParameterUncertainty {
  std::vector<Parameter> parameters;   // in Parameter order
  FullBias stddev = FullBias::Zero();  // zero for parameters outside the set
  ParameterMatrix covariance;          // in `parameters` order
  ParameterMatrix correlation;
};

// The Fisher information of a parameter set, added sample by sample (a Monte Carlo reads the
// bound at each report time).
class FisherInformation {
 public:
  // `parameters` as CanonicalParameters returns them; `truth` the true FullBias.
  FisherInformation(const Orientation& nominal, const FullBias& truth,
                    std::vector<Parameter> parameters, const MeasurementNoise& noise);
  // One sample: the reference position at the sample's stamp, and the reference's velocity and
  // acceleration there (they matter for the time bias only).
  void Add(const Vec3& reference_site_m, const Vec3& velocity_mps = Vec3::Zero(),
           const Vec3& acceleration_mps2 = Vec3::Zero());
  const ParameterMatrix& information() const { return information_; }
  // I^-1; FailedPrecondition naming the parameters when I is singular.
  StatusOr<ParameterUncertainty> Bound() const;

 private:
  Orientation nominal_;
  FullBias truth_;
  std::vector<Parameter> parameters_;
  Vec3 inverse_sigma_;
  ParameterMatrix information_;
  // A(truth), its derivatives and the Jacobian's columns, computed once.
  Mat3 a_;
  std::array<Mat3, 4> da_;
  std::array<int, kParameterCount> column_;
};

// The bound for whole tracks: their time_s and reference_m (the radar samples are not read), with
// the reference's velocity and acceleration taken as the fit takes them (fit.h).
StatusOr<ParameterUncertainty> ExtendedCrlb(const Orientation& nominal, const FullBias& truth,
                                            const std::vector<Parameter>& parameters,
                                            const std::vector<FitTrack>& tracks,
                                            const MeasurementNoise& noise);

}  // namespace radalign::core
