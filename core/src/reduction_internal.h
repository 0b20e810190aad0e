// The paper's route inside core: both track layouts sample by sample, the one-pass reduction of a
// track (alignment_reduction.cc) and the moments' re-expansion guard. Conventions in
// alignment_reduction.h.
#pragma once

#include <cstdint>
#include <optional>

#include "radalign/core/alignment_reduction.h"
#include "radalign/core/fit.h"

namespace radalign::core::internal {

// Both layouts of a track, sample by sample.
inline std::size_t Samples(const FitTrack& t) { return t.radar.size(); }
inline Biconic RadarAt(const FitTrack& t, std::size_t k) { return t.radar[k]; }
inline Vec3 ReferenceAt(const FitTrack& t, std::size_t k) { return t.reference_m[k]; }

inline std::size_t Samples(const FitTrackColumns& t) { return t.range_m.size(); }
inline Biconic RadarAt(const FitTrackColumns& t, std::size_t k) {
  return {.range_m = t.range_m[k], .sin_phi_b = t.sin_phi_b[k], .sin_phi_h = t.sin_phi_h[k]};
}
inline Vec3 ReferenceAt(const FitTrackColumns& t, std::size_t k) {
  return {t.ref_north_m[k], t.ref_up_m[k], t.ref_east_m[k]};
}

// S, E and J of a track about w, in one pass that also checks every sample (branch-free); false
// if one is outside the domain (the sums are then void).
bool ReduceTrack(const FitTrack& t, const Mat3& reference_rotation, AlignmentReduction* out);
bool ReduceTrack(const FitTrackColumns& t, const Mat3& reference_rotation, AlignmentReduction* out);

// J about `to` from the reduction about `from`, or std::nullopt when the re-expansion would lose
// too many digits (see its definition).
std::optional<double> ObjectiveAbout(const AlignmentReduction& about_from, const Mat3& from,
                                     const Mat3& to);

// sigma^2 N^-1 with sigma^2 = J / (3n - 3): three residual components a sample, three parameters.
Mat3 GaussNewtonCovariance(const Mat3& normal, double objective_m2, std::int64_t samples);

}  // namespace radalign::core::internal
