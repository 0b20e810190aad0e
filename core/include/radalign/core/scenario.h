// Scenario simulation (ALIGNMENT.md "Motion and measurement models", "The extended bias model";
// paper eqs. 2, 3).
//
// Targets fly straight lines in the surveyed site frame, r_m(t) = r_0 + v_m t. The radar samples
// them at a fixed rate from its TRUE orientation (nominal + bias) and adds independent Gaussian
// noise to R, u and v. Sample k is stamped t_k = k / rate_hz for k = 0 .. round(duration_s *
// rate_hz) - 1.
//
// The extended model's truth (SensorBias, all zero by default, which is the paper's sensor): the
// sample stamped t_k was taken at t_k - dt (time bias); the true phase centre lies at s in the
// surveyed frame, so the antenna sees b - s (site offset); the range reads (1 + k) R + dR. The
// reference source reports b(t_k) for the stamp t_k: noiseless, except for gross outliers (a wrong
// association) that move a sample's reference by a fixed distance in a random direction.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "radalign/core/bias_model.h"
#include "radalign/core/frames.h"
#include "radalign/core/measurement_noise.h"
#include "radalign/core/random.h"
#include "radalign/core/status.h"

namespace radalign::core {

struct TargetMotion {
  Vec3 position_m = Vec3::Zero();    // site frame [north, up, east] at t = 0
  Vec3 velocity_mps = Vec3::Zero();  // site frame, constant
};

// How random targets are drawn (spec defaults: 35-75 km, azimuth within +-40 deg of beta_a,
// elevation 2-25 deg, level flight at 150-250 m/s on a uniformly random heading).
struct RandomTargetOptions {
  double min_range_m = 35e3;
  double max_range_m = 75e3;
  double azimuth_half_width_rad = 40.0 * kRadPerDeg;  // about the nominal antenna azimuth
  double min_elevation_rad = 2.0 * kRadPerDeg;
  double max_elevation_rad = 25.0 * kRadPerDeg;
  double min_speed_mps = 150.0;
  double max_speed_mps = 250.0;
};

// The sensor's truth beyond the paper's three angles (ALIGNMENT.md "The extended bias model").
struct SensorBias {
  double epsilon_a_rad = 0.0;         // true eps_a = nominal + this
  double range_bias_m = 0.0;          // dR: measured range (1 + k) R + dR
  double range_gain = 0.0;            // k, > -1
  double time_bias_s = 0.0;           // dt: a sample stamped t was taken at t - dt
  Vec3 site_offset_m = Vec3::Zero();  // s: true phase centre in the surveyed frame [n, up, e]
};

// Gross reference errors: each sample, independently with probability `fraction`, has its
// reference position moved by `scale_m` in a uniformly random direction.
struct OutlierModel {
  double fraction = 0.0;  // in [0, 1)
  double scale_m = 5e3;   // a few km: another target's position
};

struct Scenario {
  Orientation nominal;                      // configured angles
  AngleBias true_bias = AngleBias::Zero();  // eps, tau, beta_a
  SensorBias sensor_bias;                   // the rest of the extended model
  std::vector<TargetMotion> targets;
  double duration_s = 100.0;
  double rate_hz = 10.0;
  MeasurementNoise noise;
  OutlierModel outliers;
};

// The scenario's truth as the extended model's parameter vector.
FullBias TrueFullBias(const Scenario& scenario);

// One target's samples. The paper's sensor (zero SensorBias, no outliers) has reference_m ==
// truth_site_m and truth the exact biconic coordinates of truth_site_m.
struct TargetSeries {
  std::vector<double> time_s;        // stamps t_k
  std::vector<Vec3> truth_site_m;    // the target when measured, at t_k - dt; surveyed frame
  std::vector<Vec3> reference_m;     // what the reference reports for t_k: b(t_k), or an outlier
  std::vector<int> outlier_samples;  // indices k whose reference is a gross outlier, increasing
  // The biased sensor's noiseless reading of truth_site_m (true orientation, site offset, range
  // bias and gain) and its rates with respect to the stamps.
  std::vector<Biconic> truth;
  std::vector<BiconicRates> truth_rates;
  std::vector<Biconic> measured;  // truth + noise
};

int SampleCount(double duration_s, double rate_hz);

// Draws `count` targets that stay inside the antenna's field of view (u^2 + v^2 <= sin^2 70 deg and
// xa > 0) for the whole duration; deterministic for a given seed. Gives up after 10,000 draws, so
// fewer than `count` come back when the duration is too long for the field of view: check the size.
std::vector<TargetMotion> DrawTargets(int count, const Orientation& nominal, double duration_s,
                                      std::uint64_t seed, const RandomTargetOptions& options = {});

// Checks the scenario (positive duration and rate, finite values, range gain > -1, outlier fraction
// in [0, 1) and scale >= 0, every target inside the biconic domain at every sample) and simulates.
// `rng` draws the measurement noise; nullptr gives measured == truth. `outlier_rng` draws the
// outliers, a stream of its own so that the noise is the same with and without them; it is
// required when outliers.fraction > 0.
StatusOr<std::vector<TargetSeries>> SimulateMeasurements(const Scenario& scenario, Rng* rng,
                                                         Rng* outlier_rng = nullptr);

}  // namespace radalign::core
