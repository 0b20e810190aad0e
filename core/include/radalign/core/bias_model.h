// The parameters of the extended bias model (ALIGNMENT.md "The extended bias model"; API.md
// "Extended model"). One vector holds every parameter, indexed by Parameter, in these units:
// angles radians (true = nominal + bias), range bias metres, range gain unitless with measured
// range (1 + k) R + dR, time bias seconds (a sample stamped t was taken at t - dt), site offset
// metres in the surveyed site frame (north, up, east). The paper's model is the first three.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string_view>

#include "radalign/core/frames.h"
#include "radalign/core/measurement_noise.h"

namespace radalign::core {

enum class Parameter : int {
  kEpsilon = 0,
  kTau = 1,
  kBetaA = 2,
  kEpsilonA = 3,
  kRangeBias = 4,
  kRangeGain = 5,
  kTimeBias = 6,
  kSiteNorth = 7,
  kSiteUp = 8,
  kSiteEast = 9,
};
inline constexpr int kParameterCount = 10;

// Every parameter of the model, indexed by Parameter; zero is the paper's unbiased sensor.
using FullBias = Eigen::Matrix<double, kParameterCount, 1>;

inline constexpr int Index(Parameter p) { return static_cast<int>(p); }

// The schema's enum value names ("EPSILON", "RANGE_GAIN", ...), for messages.
inline constexpr std::array<std::string_view, kParameterCount> kParameterNames = {
    "EPSILON",    "TAU",       "BETA_A",     "EPSILON_A", "RANGE_BIAS",
    "RANGE_GAIN", "TIME_BIAS", "SITE_NORTH", "SITE_UP",   "SITE_EAST"};

inline constexpr std::string_view ParameterName(Parameter p) { return kParameterNames[Index(p)]; }

// A matrix over estimated parameters: at most kParameterCount square, no heap.
using ParameterMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kParameterCount, kParameterCount>;
using ParameterVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kParameterCount, 1>;

// The radar's noiseless measurement of a target under the full model: `position_site_m` is where
// the target was when the sample was taken (the stamp minus dt). biconic(A(nominal + angles)(r -
// s)) with R -> (1 + k) R + dR. For the simulation, so that it and the fit share one convention.
Biconic MeasureWithBias(const Orientation& nominal, const FullBias& bias,
                        const Vec3& position_site_m);

// One sample's residual and its analytic Jacobian over the whole FullBias (3 x kParameterCount),
// as the fit's solvers use them (fit.h): position space in metres, or measurement space whitened
// by `noise`. `velocity_mps` and `acceleration_mps2` are the reference's at the stamp.
struct SampleLinearisation {
  Vec3 residual = Vec3::Zero();
  Eigen::Matrix<double, 3, kParameterCount> jacobian =
      Eigen::Matrix<double, 3, kParameterCount>::Zero();
};
SampleLinearisation LinearisePosition(const Orientation& nominal, const FullBias& theta,
                                      const Biconic& measured, const Vec3& reference_site_m,
                                      const Vec3& velocity_mps, const Vec3& acceleration_mps2);
SampleLinearisation LineariseMeasurement(const Orientation& nominal, const FullBias& theta,
                                         const MeasurementNoise& noise, const Biconic& measured,
                                         const Vec3& reference_site_m, const Vec3& velocity_mps,
                                         const Vec3& acceleration_mps2);

}  // namespace radalign::core
