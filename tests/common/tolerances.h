// The tolerances that more than one suite holds a result to, named once. A tolerance that belongs
// to one test stays beside it, with the reason for its size.
#pragma once

namespace radalign::testing {

// ../shared/vectors/README.md: noiseless cases recover the true bias, noisy ones the optimum.
inline constexpr double kNoiselessTol_arcsec = 1e-3;
inline constexpr double kNoisyTol_arcsec = 1e-2;

}  // namespace radalign::testing
