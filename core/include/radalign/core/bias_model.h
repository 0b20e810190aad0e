// The parameters of the extended bias model (ALIGNMENT.md "The extended bias model"; API.md
// "Extended model"). One vector holds every parameter, indexed by Parameter, in these units:
// angles radians (true = nominal + bias), range bias metres, range gain unitless with measured
// range (1 + k) R + dR, time bias seconds (a sample stamped t was taken at t - dt), site offset
// metres in the surveyed site frame (north, up, east). The paper's model is the first three.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string_view>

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

}  // namespace radalign::core
