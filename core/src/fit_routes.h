// The two routes of core::Fit (fit.h): the paper's on the 3 x 3 reduction, the extended model's on
// the moments or the samples. Both return the one FitSummary.
#pragma once

#include <chrono>
#include <span>

#include "bias_model_internal.h"
#include "radalign/core/fit.h"
#include "reduction_internal.h"

namespace radalign::core::internal {

using FitClock = std::chrono::steady_clock;

// FitOptions::IsPaperModel(); the extended report when options.ReportsExtended().
StatusOr<FitSummary> FitPaperRoute(const Orientation& nominal, std::span<const FitTrack> tracks,
                                   const FitOptions& options);
StatusOr<FitSummary> FitPaperRoute(const Orientation& nominal,
                                   std::span<const FitTrackColumns> tracks,
                                   const FitOptions& options);

// InvalidArgument with the track's location when its columns differ in length.
Status CheckColumnLengths(std::span<const FitTrackColumns> tracks);

// Every other model; `cols` the canonical parameter set.
StatusOr<FitSummary> FitExtendedRoute(const Orientation& nominal, std::span<const FitTrack> tracks,
                                      const Columns& cols, const FitOptions& options);

}  // namespace radalign::core::internal
