// EKF and RTS smoother in biconic coordinates (ALIGNMENT.md "Smoothing filter"; paper 2.3).
//
// The straight-line motion is exact in the antenna frame (the rotation to the site frame cancels),
// so the prediction goes x -> (r_a, v_a) -> (r_a + v_a dt, v_a) -> x', and its Jacobian is the
// chain J2(x') L(dt) J1(x) of the two coordinate maps and the linear motion, all in closed form.
#include "radalign/core/tracker.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <string>

namespace radalign::core {
namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat36 = Eigen::Matrix<double, 3, 6>;

// State indices.
constexpr int kR = 0, kRdot = 1, kU = 2, kUdot = 3, kV = 4, kVdot = 5;

// Floor on the boresight cosine c = sqrt(1 - u^2 - v^2): the Jacobians divide by it, and the rim
// (c = 0) is outside any field of view the filter is used in; this only keeps them finite there.
constexpr double kMinCosine = 1e-9;

double BoresightCosine(double u, double v) { return std::sqrt(std::max(0.0, 1.0 - u * u - v * v)); }

// J1 = d(r_a, v_a) / dx: rows 0-2 position, rows 3-5 velocity.
Mat6 AntennaJacobian(const TrackState& x) {
  const double range = x[kR], range_rate = x[kRdot];
  const double u = x[kU], u_rate = x[kUdot], v = x[kV], v_rate = x[kVdot];
  const double c = std::max(BoresightCosine(u, v), kMinCosine);
  const double s = u * u_rate + v * v_rate;  // c * dc/dt = -s
  const Vec3 p(c, u, v);
  const Vec3 pdot(-s / c, u_rate, v_rate);
  const Vec3 dp_du(-u / c, 1.0, 0.0);
  const Vec3 dp_dv(-v / c, 0.0, 1.0);
  // d(cdot)/du and d(cdot)/dv, with cdot = -s / c and dc/du = -u / c.
  const double dcdot_du = -u_rate / c - s * u / (c * c * c);
  const double dcdot_dv = -v_rate / c - s * v / (c * c * c);

  Mat6 j = Mat6::Zero();
  // r_a = R p.
  j.block<3, 1>(0, kR) = p;
  j.block<3, 1>(0, kU) = range * dp_du;
  j.block<3, 1>(0, kV) = range * dp_dv;
  // v_a = Rdot p + R pdot; pdot depends on (u, v) through c and on the rates linearly.
  j.block<3, 1>(3, kR) = pdot;
  j.block<3, 1>(3, kRdot) = p;
  j.block<3, 1>(3, kU) = range_rate * dp_du + range * Vec3(dcdot_du, 0.0, 0.0);
  j.block<3, 1>(3, kUdot) = range * dp_du;  // dpdot/dudot = dp/du
  j.block<3, 1>(3, kV) = range_rate * dp_dv + range * Vec3(dcdot_dv, 0.0, 0.0);
  j.block<3, 1>(3, kVdot) = range * dp_dv;
  return j;
}

// J2 = dx / d(r_a, v_a) at the point (r_a, v_a): columns 0-2 position, 3-5 velocity.
Mat6 StateJacobian(const Vec3& r_a, const Vec3& v_a) {
  const double range = r_a.norm();
  const Vec3 p = r_a / range;
  const double range_rate = p.dot(v_a);
  const Vec3 pdot = (v_a - range_rate * p) / range;
  // dp/dr = (I - p p^T) / R; its rows 1 and 2 are du/dr and dv/dr.
  const Mat3 dp_dr = (Mat3::Identity() - p * p.transpose()) / range;

  Mat6 j = Mat6::Zero();
  j.block<1, 3>(kR, 0) = p.transpose();
  // Rdot = p . v: d/dr = pdot^T, d/dv = p^T.
  j.block<1, 3>(kRdot, 0) = pdot.transpose();
  j.block<1, 3>(kRdot, 3) = p.transpose();
  for (int axis = 1; axis <= 2; ++axis) {
    const int pos = axis == 1 ? kU : kV;
    const int rate = axis == 1 ? kUdot : kVdot;
    const Eigen::RowVector3d dpos_dr = dp_dr.row(axis);
    j.block<1, 3>(pos, 0) = dpos_dr;
    // pdot_i = (v_i - Rdot p_i) / R, differentiated through Rdot, p_i and R.
    j.block<1, 3>(rate, 0) =
        (-p[axis] * pdot.transpose() - range_rate * dpos_dr - pdot[axis] * p.transpose()) / range;
    j.block<1, 3>(rate, 3) = dp_dr.row(axis);  // (e_i - p_i p)^T / R
  }
  return j;
}

// The predicted mean and F = J2(x') L(dt) J1(x) from one trip to the antenna frame.
Mat6 PredictWithJacobian(const TrackState& x, double dt_s, TrackState* x_pred) {
  Vec3 r_a, v_a;
  StateToAntenna(x, &r_a, &v_a);
  const Vec3 r_moved = r_a + v_a * dt_s;
  *x_pred = StateFromAntenna(r_moved, v_a);
  const Mat6 j1 = AntennaJacobian(x);
  // L(dt) = [I dt I; 0 I] applied to J1 without forming it.
  Mat6 moved = j1;
  moved.topRows<3>() += dt_s * j1.bottomRows<3>();
  return StateJacobian(r_moved, v_a) * moved;
}

// White-noise acceleration of intensity q on one (position, rate) pair over dt.
void AddWhiteNoiseAcceleration(double q, double dt, int pos, TrackCovariance* p) {
  const double dt2 = dt * dt;
  (*p)(pos, pos) += q * dt2 * dt / 3.0;
  (*p)(pos, pos + 1) += q * dt2 / 2.0;
  (*p)(pos + 1, pos) += q * dt2 / 2.0;
  (*p)(pos + 1, pos + 1) += q * dt;
}

void Symmetrize(TrackCovariance* p) { *p = 0.5 * (*p + p->transpose()).eval(); }

Eigen::Vector3d AsVector(const Biconic& b) { return {b.range_m, b.sin_phi_b, b.sin_phi_h}; }

Status CheckOptions(const TrackerOptions& options) {
  const auto positive = [](double x) { return std::isfinite(x) && x > 0.0; };
  if (!positive(options.noise.sigma_range_m)) {
    return Status::InvalidArgument("options.noise.sigma_range_m: must be finite and > 0");
  }
  if (!positive(options.noise.sigma_sin_phi_b)) {
    return Status::InvalidArgument("options.noise.sigma_sin_phi_b: must be finite and > 0");
  }
  if (!positive(options.noise.sigma_sin_phi_h)) {
    return Status::InvalidArgument("options.noise.sigma_sin_phi_h: must be finite and > 0");
  }
  if (!std::isfinite(options.process_noise_m2_per_s3) || options.process_noise_m2_per_s3 < 0.0) {
    return Status::InvalidArgument("options.process_noise_m2_per_s3: must be finite and >= 0");
  }
  return Status::Ok();
}

Status CheckSamples(const std::vector<double>& time_s, const std::vector<Biconic>& measured) {
  if (time_s.size() != measured.size()) {
    return Status::InvalidArgument("samples: " + std::to_string(time_s.size()) + " times but " +
                                   std::to_string(measured.size()) + " measurements");
  }
  if (measured.size() < 2) {
    return Status::InvalidArgument("samples: need at least 2 for two-point initialisation, got " +
                                   std::to_string(measured.size()));
  }
  for (std::size_t k = 0; k < measured.size(); ++k) {
    const std::string where = "samples[" + std::to_string(k) + "]";
    if (!std::isfinite(time_s[k])) return Status::InvalidArgument(where + ": time is not finite");
    if (k > 0 && !(time_s[k] > time_s[k - 1])) {
      return Status::InvalidArgument(where + ": time does not increase");
    }
    if (Status s = CheckBiconic(measured[k]); !s.ok()) {
      return Status::InvalidArgument(where + ": " + s.message());
    }
  }
  return Status::Ok();
}

}  // namespace

void StateToAntenna(const TrackState& x, Vec3* r_a, Vec3* v_a) {
  const double u = x[kU], v = x[kV];
  const double c = BoresightCosine(u, v);
  const Vec3 p(c, u, v);
  const double c_rate = -(u * x[kUdot] + v * x[kVdot]) / std::max(c, kMinCosine);
  *r_a = x[kR] * p;
  *v_a = x[kRdot] * p + x[kR] * Vec3(c_rate, x[kUdot], x[kVdot]);
}

TrackState StateFromAntenna(const Vec3& r_a, const Vec3& v_a) {
  const double range = r_a.norm();
  const Vec3 p = r_a / range;
  const double range_rate = p.dot(v_a);
  const Vec3 pdot = (v_a - range_rate * p) / range;
  TrackState x;
  x << range, range_rate, p[1], pdot[1], p[2], pdot[2];
  return x;
}

TrackState PredictState(const TrackState& x, double dt_s) {
  Vec3 r_a, v_a;
  StateToAntenna(x, &r_a, &v_a);
  return StateFromAntenna(r_a + v_a * dt_s, v_a);
}

Eigen::Matrix<double, 6, 6> PredictJacobian(const TrackState& x, double dt_s) {
  TrackState unused;
  return PredictWithJacobian(x, dt_s, &unused);
}

namespace {

// The forward pass, handing each step to `visit` (inlined for the pass that keeps them all).
template <class Visit>
Status FilterSteps(const std::vector<double>& time_s, const std::vector<Biconic>& measured,
                   const TrackerOptions& options, Visit&& visit) {
  if (Status s = CheckOptions(options); !s.ok()) return s;
  if (Status s = CheckSamples(time_s, measured); !s.ok()) return s;

  const double q = options.process_noise_m2_per_s3;
  const Eigen::Vector3d sigma(options.noise.sigma_range_m, options.noise.sigma_sin_phi_b,
                              options.noise.sigma_sin_phi_h);
  const Eigen::Matrix3d r_meas = sigma.array().square().matrix().asDiagonal();
  Mat36 h = Mat36::Zero();
  h(0, kR) = h(1, kU) = h(2, kV) = 1.0;

  // Two-point differencing at t1: position z1, rate (z1 - z0) / dt, with the covariance that the
  // differencing of two independent measurements implies.
  TrackState x;
  TrackCovariance p = TrackCovariance::Zero();
  {
    const double dt = time_s[1] - time_s[0];
    const Eigen::Vector3d z0 = AsVector(measured[0]), z1 = AsVector(measured[1]);
    for (int i = 0; i < 3; ++i) {
      const int pos = 2 * i;
      const double var = sigma[i] * sigma[i];
      x[pos] = z1[i];
      x[pos + 1] = (z1[i] - z0[i]) / dt;
      p(pos, pos) = var;
      p(pos, pos + 1) = p(pos + 1, pos) = var / dt;
      p(pos + 1, pos + 1) = 2.0 * var / (dt * dt);
    }
  }
  const TrackState no_state = TrackState::Zero();
  const TrackCovariance no_prediction = TrackCovariance::Zero();
  const Mat6 identity = Mat6::Identity();
  visit({.k = 0,
         .filtered = x,
         .filtered_cov = p,
         .predicted = no_state,
         .predicted_cov = no_prediction,
         .transition = identity});

  for (std::size_t k = 1; k + 1 < measured.size(); ++k) {
    const double dt = time_s[k + 1] - time_s[k];
    TrackState x_pred;
    const Mat6 f = PredictWithJacobian(x, dt, &x_pred);
    TrackCovariance p_pred = f * p * f.transpose();
    const double range = x_pred[kR];
    AddWhiteNoiseAcceleration(q, dt, kR, &p_pred);
    AddWhiteNoiseAcceleration(q / (range * range), dt, kU, &p_pred);
    AddWhiteNoiseAcceleration(q / (range * range), dt, kV, &p_pred);
    Symmetrize(&p_pred);

    // K = P H^T S^-1, computed as the solve S K^T = H P (S and P symmetric).
    const Mat36 hp = h * p_pred;
    const Eigen::Matrix3d s = hp * h.transpose() + r_meas;
    const Eigen::Matrix<double, 6, 3> gain = s.ldlt().solve(hp).transpose();
    const Eigen::Vector3d innovation = AsVector(measured[k + 1]) - h * x_pred;

    const Mat6 i_kh = Mat6::Identity() - gain * h;
    p = i_kh * p_pred * i_kh.transpose() + gain * r_meas * gain.transpose();
    Symmetrize(&p);
    x = x_pred + gain * innovation;
    visit({.k = k,
           .filtered = x,
           .filtered_cov = p,
           .predicted = x_pred,
           .predicted_cov = p_pred,
           .transition = f});
  }
  return Status::Ok();
}

}  // namespace

Status RunFilter(const std::vector<double>& time_s, const std::vector<Biconic>& measured,
                 const TrackerOptions& options,
                 const std::function<void(const FilterStep&)>& visit) {
  return FilterSteps(time_s, measured, options, visit);
}

StatusOr<FilterPass> RunFilter(const std::vector<double>& time_s,
                               const std::vector<Biconic>& measured,
                               const TrackerOptions& options) {
  FilterPass pass;
  const std::size_t steps = measured.size() > 0 ? measured.size() - 1 : 0;
  pass.filtered.reserve(steps);
  pass.filtered_cov.reserve(steps);
  pass.predicted.reserve(steps);
  pass.predicted_cov.reserve(steps);
  pass.transition.reserve(steps);
  const Status s = FilterSteps(time_s, measured, options, [&pass](const FilterStep& step) {
    pass.filtered.push_back(step.filtered);
    pass.filtered_cov.push_back(step.filtered_cov);
    pass.predicted.push_back(step.predicted);
    pass.predicted_cov.push_back(step.predicted_cov);
    pass.transition.push_back(step.transition);
  });
  if (!s.ok()) return s;
  pass.time_s.assign(time_s.begin() + 1, time_s.end());
  return pass;
}

SmoothedTrack Smooth(const FilterPass& pass, std::size_t count) {
  const std::size_t n = count == 0 ? pass.filtered.size() : std::min(count, pass.filtered.size());
  SmoothedTrack out;
  out.time_s.assign(pass.time_s.begin(), pass.time_s.begin() + n);
  out.state.assign(pass.filtered.begin(), pass.filtered.begin() + n);
  out.covariance.assign(pass.filtered_cov.begin(), pass.filtered_cov.begin() + n);
  if (n < 2) return out;

  for (std::size_t k = n - 1; k-- > 0;) {
    const Mat6& f = pass.transition[k + 1];
    // C = P_k|k F^T (P_k+1|k)^-1, computed as the solve P_k+1|k C^T = F P_k|k.
    const Mat6 gain = pass.predicted_cov[k + 1].ldlt().solve(f * pass.filtered_cov[k]).transpose();
    // The textbook correction C (x_s[k+1] - x_k+1|k) takes that difference at k+1, where early in
    // the track (filtered rates off by ~1 km/s) the curvature of the biconic motion puts metres per
    // second into it. We take it at k instead, through the exact inverse motion:
    // x_s[k+1] - x_k+1|k = F (f^-1(x_s[k+1]) - x_k|k) for linear dynamics, so this is the same
    // smoother there, and without process noise (C F = I) it is exact. The textbook form gave a
    // smoothed NEES of ~5e5 at the first step over Monte Carlo runs; this one stays at 6.
    const TrackState pulled_back =
        PredictState(out.state[k + 1], -(out.time_s[k + 1] - out.time_s[k]));
    out.state[k] += gain * (f * (pulled_back - pass.filtered[k]));
    out.covariance[k] +=
        gain * (out.covariance[k + 1] - pass.predicted_cov[k + 1]) * gain.transpose();
    Symmetrize(&out.covariance[k]);
  }
  return out;
}

}  // namespace radalign::core
