#include "radalign/core/scenario.h"

#include <cmath>
#include <string>

namespace radalign::core {

int SampleCount(double duration_s, double rate_hz) {
  return static_cast<int>(std::llround(duration_s * rate_hz));
}

namespace {

// Field of view used when drawing targets: well inside the biconic domain, away from the rim where
// the sines lose resolution.
constexpr double kMaxSinSquared = 0.883;  // sin^2(70 deg)
constexpr int kMaxDraws = 10000;

bool StaysInView(const TargetMotion& t, const Mat3& a, double duration_s) {
  constexpr int kChecks = 21;
  for (int i = 0; i < kChecks; ++i) {
    const double time = duration_s * i / (kChecks - 1);
    const Vec3 r_a = a * (t.position_m + t.velocity_mps * time);
    if (!(r_a[0] > 0.0)) return false;
    const Biconic b = AntennaToBiconic(r_a);
    if (b.sin_phi_b * b.sin_phi_b + b.sin_phi_h * b.sin_phi_h > kMaxSinSquared) return false;
  }
  return true;
}

}  // namespace

std::vector<TargetMotion> DrawTargets(int count, const Orientation& nominal, double duration_s,
                                      std::uint64_t seed, const RandomTargetOptions& options) {
  Rng rng(seed);
  const Mat3 a = SiteToAntenna(nominal);
  std::vector<TargetMotion> targets;
  for (int draw = 0; static_cast<int>(targets.size()) < count && draw < kMaxDraws; ++draw) {
    const double range = rng.Uniform(options.min_range_m, options.max_range_m);
    const double azimuth = nominal.beta_a_rad + rng.Uniform(-options.azimuth_half_width_rad,
                                                            options.azimuth_half_width_rad);
    const double elevation = rng.Uniform(options.min_elevation_rad, options.max_elevation_rad);
    const double speed = rng.Uniform(options.min_speed_mps, options.max_speed_mps);
    const double heading = rng.Uniform(0.0, 2.0 * std::numbers::pi);
    TargetMotion t;
    // Azimuth from north towards east; site frame [north, up, east].
    t.position_m = range * Vec3(std::cos(elevation) * std::cos(azimuth), std::sin(elevation),
                                std::cos(elevation) * std::sin(azimuth));
    t.velocity_mps = speed * Vec3(std::cos(heading), 0.0, std::sin(heading));
    if (StaysInView(t, a, duration_s)) targets.push_back(t);
  }
  return targets;
}

FullBias TrueFullBias(const Scenario& scenario) {
  const SensorBias& b = scenario.sensor_bias;
  FullBias out = FullBias::Zero();
  out[Index(Parameter::kEpsilon)] = scenario.true_bias[0];
  out[Index(Parameter::kTau)] = scenario.true_bias[1];
  out[Index(Parameter::kBetaA)] = scenario.true_bias[2];
  out[Index(Parameter::kEpsilonA)] = b.epsilon_a_rad;
  out[Index(Parameter::kRangeBias)] = b.range_bias_m;
  out[Index(Parameter::kRangeGain)] = b.range_gain;
  out[Index(Parameter::kTimeBias)] = b.time_bias_s;
  out[Index(Parameter::kSiteNorth)] = b.site_offset_m[0];
  out[Index(Parameter::kSiteUp)] = b.site_offset_m[1];
  out[Index(Parameter::kSiteEast)] = b.site_offset_m[2];
  return out;
}

namespace {

Status CheckExtendedModel(const Scenario& scenario, const Rng* outlier_rng) {
  const SensorBias& b = scenario.sensor_bias;
  if (!std::isfinite(scenario.true_bias.sum()) || !std::isfinite(b.epsilon_a_rad)) {
    return Status::InvalidArgument("true bias: non-finite angle");
  }
  if (!std::isfinite(b.range_bias_m)) return Status::InvalidArgument("range_bias_m: not finite");
  if (!(b.range_gain > -1.0) || !std::isfinite(b.range_gain)) {
    return Status::InvalidArgument("range_gain: must be > -1 and finite");
  }
  if (!std::isfinite(b.time_bias_s)) return Status::InvalidArgument("time_bias_s: not finite");
  if (!b.site_offset_m.allFinite()) return Status::InvalidArgument("site_offset_m: not finite");
  const OutlierModel& o = scenario.outliers;
  if (!(o.fraction >= 0.0 && o.fraction < 1.0)) {
    return Status::InvalidArgument("outliers.fraction: must lie in [0, 1)");
  }
  if (!(o.scale_m >= 0.0) || !std::isfinite(o.scale_m)) {
    return Status::InvalidArgument("outliers.scale_m: must be >= 0 and finite");
  }
  if (o.fraction > 0.0 && outlier_rng == nullptr) {
    return Status::InvalidArgument("outliers.fraction: > 0 needs an outlier stream");
  }
  return Status::Ok();
}

// Uniform on the unit sphere: a normalised standard normal vector.
Vec3 RandomDirection(Rng& rng) {
  for (;;) {
    const Vec3 n(rng.Normal(), rng.Normal(), rng.Normal());
    const double norm = n.norm();
    if (norm > 1e-12) return n / norm;
  }
}

}  // namespace

StatusOr<std::vector<TargetSeries>> SimulateMeasurements(const Scenario& scenario, Rng* rng,
                                                         Rng* outlier_rng) {
  if (!(scenario.duration_s > 0.0) || !std::isfinite(scenario.duration_s)) {
    return Status::InvalidArgument("duration_s: must be > 0 and finite");
  }
  if (!(scenario.rate_hz > 0.0) || !std::isfinite(scenario.rate_hz)) {
    return Status::InvalidArgument("rate_hz: must be > 0 and finite");
  }
  if (const Status st = CheckExtendedModel(scenario, outlier_rng); !st.ok()) return st;
  const int n = SampleCount(scenario.duration_s, scenario.rate_hz);
  if (n < 1) return Status::InvalidArgument("duration_s * rate_hz: gives no sample");
  const SensorBias& bias = scenario.sensor_bias;
  Orientation true_orientation = WithBias(scenario.nominal, scenario.true_bias);
  true_orientation.epsilon_a_rad += bias.epsilon_a_rad;
  const Mat3 a = SiteToAntenna(true_orientation);
  const double gain = 1.0 + bias.range_gain;
  const MeasurementNoise& noise = scenario.noise;
  const OutlierModel& outliers = scenario.outliers;

  std::vector<TargetSeries> out(scenario.targets.size());
  for (std::size_t i = 0; i < scenario.targets.size(); ++i) {
    const TargetMotion& target = scenario.targets[i];
    if (!target.position_m.allFinite() || !target.velocity_mps.allFinite()) {
      return Status::InvalidArgument("targets[" + std::to_string(i) + "]: non-finite value");
    }
    TargetSeries& s = out[i];
    s.time_s.reserve(n);
    s.truth_site_m.reserve(n);
    s.reference_m.reserve(n);
    s.truth.reserve(n);
    s.truth_rates.reserve(n);
    s.measured.reserve(n);
    for (int k = 0; k < n; ++k) {
      const double t = k / scenario.rate_hz;
      const Vec3 r_m = target.position_m + target.velocity_mps * (t - bias.time_bias_s);
      // The antenna sees the target from its true phase centre.
      const Vec3 r_a = a * (r_m - bias.site_offset_m);
      if (!InBiconicDomain(r_a)) {
        return Status::InvalidArgument(
            "targets[" + std::to_string(i) +
            "]: behind the antenna (xa < 0) at t = " + std::to_string(t) + " s");
      }
      Biconic truth = AntennaToBiconic(r_a);
      truth.range_m = gain * truth.range_m + bias.range_bias_m;
      BiconicRates rates = SiteToBiconicRates(a, r_m - bias.site_offset_m, target.velocity_mps);
      rates.range_rate_mps *= gain;
      Biconic measured = truth;
      if (rng != nullptr) {
        measured.range_m += noise.sigma_range_m * rng->Normal();
        measured.sin_phi_b += noise.sigma_sin_phi_b * rng->Normal();
        measured.sin_phi_h += noise.sigma_sin_phi_h * rng->Normal();
      }
      if (const Status st = CheckBiconic(measured); !st.ok()) {
        return Status::InvalidArgument("targets[" + std::to_string(i) +
                                       "]: sample at t = " + std::to_string(t) +
                                       " s leaves the biconic domain (" + st.message() + ")");
      }
      Vec3 reference = target.position_m + target.velocity_mps * t;
      if (outliers.fraction > 0.0 && outlier_rng->Uniform() < outliers.fraction) {
        reference += outliers.scale_m * RandomDirection(*outlier_rng);
        s.outlier_samples.push_back(k);
      }
      s.time_s.push_back(t);
      s.truth_site_m.push_back(r_m);
      s.reference_m.push_back(reference);
      s.truth.push_back(truth);
      s.truth_rates.push_back(rates);
      s.measured.push_back(measured);
    }
  }
  return out;
}

}  // namespace radalign::core
