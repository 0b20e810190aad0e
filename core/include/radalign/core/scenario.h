// Scenario simulation (ALIGNMENT.md "Motion and measurement models"; paper eqs. 2, 3).
//
// Targets fly straight lines in the site frame, r_m(t) = r_0 + v_m t. The radar samples them at a
// fixed rate from its TRUE orientation (nominal + bias) and adds independent Gaussian noise to R, u
// and v. Sample k is taken at t_k = k / rate_hz for k = 0 .. round(duration_s * rate_hz) - 1.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "radalign/core/frames.h"
#include "radalign/core/random.h"
#include "radalign/core/status.h"

namespace radalign::core {

struct TargetMotion {
  Vec3 position_m = Vec3::Zero();    // site frame [north, up, east] at t = 0
  Vec3 velocity_mps = Vec3::Zero();  // site frame, constant
};

struct MeasurementNoise {
  double sigma_range_m = 50.0;     // spec default
  double sigma_sin_phi_b = 0.002;  // spec default
  double sigma_sin_phi_h = 0.002;  // spec default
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

struct Scenario {
  Orientation nominal;  // configured angles
  AngleBias true_bias = AngleBias::Zero();
  std::vector<TargetMotion> targets;
  double duration_s = 100.0;
  double rate_hz = 10.0;
  MeasurementNoise noise;
};

// One target's samples: time, true site position, true and measured biconic coordinates (in the
// radar's true antenna frame) and the true biconic rates.
struct TargetSeries {
  std::vector<double> time_s;
  std::vector<Vec3> truth_site_m;
  std::vector<Biconic> truth;
  std::vector<BiconicRates> truth_rates;
  std::vector<Biconic> measured;
};

int SampleCount(double duration_s, double rate_hz);

// Draws `count` targets that stay inside the antenna's field of view (u^2 + v^2 <= sin^2 70 deg and
// xa > 0) for the whole duration; deterministic for a given seed. Gives up after 10,000 draws, so
// fewer than `count` come back when the duration is too long for the field of view: check the size.
std::vector<TargetMotion> DrawTargets(int count, const Orientation& nominal, double duration_s,
                                      std::uint64_t seed, const RandomTargetOptions& options = {});

// Checks the scenario (positive duration and rate, finite values, every target inside the biconic
// domain at every sample) and returns noiseless truth; `rng` == nullptr gives measured == truth.
StatusOr<std::vector<TargetSeries>> SimulateMeasurements(const Scenario& scenario, Rng* rng);

}  // namespace radalign::core
