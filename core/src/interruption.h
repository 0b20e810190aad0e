// Fit's cancellation points (fit.h "Interruption"). A pass over the samples polls the caller's
// FitOptions::stop_requested once every kPollSamples samples and at every track; a stop unwinds
// with Interrupted, which core::Fit alone catches and returns as kCancelled, so no exception
// leaves core. Unwinding rather than a status through every cost evaluation keeps the solvers'
// interfaces what they are; across NLopt's C frames it travels as nlopt::forced_stop (solvers.cc).
#pragma once

#include <cstddef>
#include <functional>

namespace radalign::core::internal {

struct Interrupted {};

using StopRequested = std::function<bool()>;

// Every 16384 samples: about a millisecond of the per-sample models, so that a stop is seen
// within milliseconds while polling costs nothing measurable.
inline constexpr std::size_t kPollSamples = 16384;

inline void PollStop(const StopRequested* stop) {
  if (stop != nullptr && *stop && (*stop)()) throw Interrupted{};
}

// At sample k of a pass: polls on the first sample of each block.
inline void PollStop(const StopRequested* stop, std::size_t k) {
  if (k % kPollSamples == 0) PollStop(stop);
}

}  // namespace radalign::core::internal
