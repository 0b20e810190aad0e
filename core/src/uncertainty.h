// The reported uncertainty of a position-space fit (fit.h "Uncertainty"): the sandwich for raw
// plots without a noise model, and the raw noise propagated through the declared smoother for
// smoothed tracks. Both linearise the estimate: theta^ solves sum_k w_k J_k^T r_k = 0, so an error
// d_k in sample k moves it by -H^-1 sum_k w_k J_k^T dr_k, H = sum_k w_k J_k^T J_k.
#pragma once

#include <span>

#include "bias_model_internal.h"
#include "cost_models.h"
#include "radalign/core/fit.h"

namespace radalign::core::internal {

struct Uncertainty {
  UncertaintyMethod method = UncertaintyMethod::kNone;
  ParameterMatrix covariance;  // zero-sized for kNone
};

// The declared smoother needs track `track` stamped on every sample, >= 2 samples, strictly
// increasing; the first break with its SampleLocation (status.h).
Status CheckSmootherStamps(std::span<const double> time_s, std::size_t samples, std::size_t track);

// At the estimate theta of a position-space fit with `loss` (the scale as used), the method
// options.samples calls for: kSandwich for kRaw (HC1: times 3n / (3n - P)), kSmootherPropagation
// for a declared smoother with its noise, kNone otherwise. Polls options.stop_requested.
Uncertainty PositionSpaceUncertainty(const Orientation& nominal, std::span<const FitTrack> tracks,
                                     const Columns& cols, const FullBias& theta,
                                     const FitOptions& options, const LossFunction& loss);

// Sets covariance, stddev and the method in *out; with kNone they are zero and the correlation is
// left as the route made it (from the Gauss-Newton matrix).
void ApplyUncertainty(const Uncertainty& u, FitSummary* out);

}  // namespace radalign::core::internal
