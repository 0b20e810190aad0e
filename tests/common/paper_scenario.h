// The paper's scenario in core's terms, for the Monte Carlo acceptance tests: ALIGNMENT.md's
// defaults (nominal, true bias, 100 s at 10 Hz, the spec's noise) and four targets drawn with
// seed 1, the paper preset's.
#pragma once

#include "radalign/core/scenario.h"

namespace radalign::testing {

inline core::Scenario PaperScenario() {
  core::Scenario s;
  s.nominal = {0.0, 0.0, 30 * core::kRadPerDeg, 15 * core::kRadPerDeg};
  s.true_bias = core::AngleBias(100.152, -50.565, -415.685) / core::kArcsecPerRad;
  s.duration_s = 100.0;
  s.rate_hz = 10.0;
  s.noise = core::MeasurementNoise{};
  s.targets = core::DrawTargets(4, s.nominal, s.duration_s, 1);
  return s;
}

}  // namespace radalign::testing
