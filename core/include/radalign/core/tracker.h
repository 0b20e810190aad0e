// Smoothing filter in the radar's own biconic coordinates (ALIGNMENT.md "Smoothing filter";
// paper 2.3).
//
// State x = [R, Rdot, u, udot, v, vdot] (m, m/s, 1, 1/s, 1, 1/s); measurement z = [R, u, v].
// The mean is predicted exactly: x -> antenna-frame position and velocity (eqs. 1, 5), a straight
// line for dt, and back (eqs. 6, 7). The covariance is predicted with the Jacobian F of that map
// (an EKF), P- = F P F^T + Q, with a white-noise-acceleration Q of intensity q (m^2/s^3) for range
// and q / R^2 for u and v. Updates use the Joseph form. The filter starts from the first two
// measurements (two-point differencing), so its track begins at the second sample. A
// Rauch-Tung-Striebel fixed-interval smoother runs backwards over the same model.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <vector>

#include "radalign/core/frames.h"
#include "radalign/core/measurement_noise.h"
#include "radalign/core/status.h"

namespace radalign::core {

using TrackState = Eigen::Matrix<double, 6, 1>;
using TrackCovariance = Eigen::Matrix<double, 6, 6>;

struct TrackerOptions {
  MeasurementNoise noise;  // measurement covariance diag(sigma^2)
  // White-noise acceleration intensity q. The simulated targets fly exact straight lines, so the
  // matched q is 0; 1e-6 keeps P from collapsing on long tracks and measured NEES 5.99 (6 dof) over
  // 1000 runs, where 1e-2 gave 3.9 (tests/core/tracker_test.cc). Raise it for manoeuvring targets.
  double process_noise_m2_per_s3 = 1e-6;
};

// Exact mean prediction over dt and its Jacobian dx'/dx.
TrackState PredictState(const TrackState& x, double dt_s);
Eigen::Matrix<double, 6, 6> PredictJacobian(const TrackState& x, double dt_s);

// Biconic state <-> antenna-frame position and velocity.
TrackState StateFromAntenna(const Vec3& r_a, const Vec3& v_a);
void StateToAntenna(const TrackState& x, Vec3* r_a, Vec3* v_a);

// What a forward pass leaves for the smoother: for each step k >= 1 of the track, the predicted
// state and covariance and the transition Jacobian from step k-1.
struct FilterPass {
  std::vector<double> time_s;                  // the track's instants: measurement times 1 .. n-1
  std::vector<TrackState> filtered;            // x_k|k
  std::vector<TrackCovariance> filtered_cov;   // P_k|k
  std::vector<TrackState> predicted;           // x_k|k-1 (entry 0 unused)
  std::vector<TrackCovariance> predicted_cov;  // P_k|k-1 (entry 0 unused)
  std::vector<Eigen::Matrix<double, 6, 6>> transition;  // F from k-1 to k (entry 0 unused)
};

struct SmoothedTrack {
  std::vector<double> time_s;
  std::vector<TrackState> state;
  std::vector<TrackCovariance> covariance;
};

// Needs at least two measurements with strictly increasing times inside the biconic domain.
StatusOr<FilterPass> RunFilter(const std::vector<double>& time_s,
                               const std::vector<Biconic>& measured, const TrackerOptions& options);

// One step k of a forward pass as it is made, as FilterPass holds it (k = 0: the two-point start,
// with a zero prediction and an identity transition).
struct FilterStep {
  std::size_t k = 0;
  const TrackState& filtered;
  const TrackCovariance& filtered_cov;
  const TrackState& predicted;
  const TrackCovariance& predicted_cov;
  const Eigen::Matrix<double, 6, 6>& transition;
};
// The same pass without keeping it: `visit` sees every step in order, so that a caller that needs
// one sweep forwards holds O(1) of it.
Status RunFilter(const std::vector<double>& time_s, const std::vector<Biconic>& measured,
                 const TrackerOptions& options,
                 const std::function<void(const FilterStep&)>& visit);

// RTS smoother over the first `count` steps of a forward pass (count = 0: all of them), so that a
// smoothed track over [0, T] can be had for several T from one forward pass.
SmoothedTrack Smooth(const FilterPass& pass, std::size_t count = 0);

}  // namespace radalign::core
