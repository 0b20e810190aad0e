// The radar's measurement noise: independent Gaussian errors of R, u = sin phi_b and v = sin phi_h
// (ALIGNMENT.md "Motion and measurement models"; paper eq. 3). Shared by the simulation, the
// tracker's measurement covariance, the bounds and the fit's measurement space.
#pragma once

namespace radalign::core {

struct MeasurementNoise {
  double sigma_range_m = 50.0;     // spec default
  double sigma_sin_phi_b = 0.002;  // spec default
  double sigma_sin_phi_h = 0.002;  // spec default
};

}  // namespace radalign::core
