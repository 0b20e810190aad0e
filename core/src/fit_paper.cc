// The paper's route of core::Fit: one pass checks, converts and reduces each sample (SSE2 lanes),
// SolveReduced, then the RMS after from each track's moments (or sample by sample), and with the
// parameters named the extended report around it (fit.h).
#include <Eigen/Cholesky>
#include <array>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "cost_models.h"
#include "fit_report.h"
#include "fit_routes.h"
#include "observability.h"
#include "reduction_internal.h"

namespace radalign::core::internal {
namespace {

SampleLocation TrackLengths(std::size_t i) {
  return {.track = i,
          .sample = std::nullopt,
          .field = SampleField::kLengths,
          .fault = SampleFault::kLengthMismatch};
}

Status CheckLengths(std::span<const FitTrack> tracks) {
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const FitTrack& t = tracks[i];
    if (t.reference_m.size() != t.radar.size()) {
      return Status::InvalidSample(
          TrackLengths(i), std::to_string(t.radar.size()) + " radar samples but " +
                               std::to_string(t.reference_m.size()) + " reference positions");
    }
    if (!t.time_s.empty() && t.time_s.size() != t.radar.size()) {
      return Status::InvalidSample(TrackLengths(i),
                                   std::to_string(t.time_s.size()) + " times but " +
                                       std::to_string(t.radar.size()) + " samples");
    }
  }
  return Status::Ok();
}

}  // namespace

Status CheckColumnLengths(std::span<const FitTrackColumns> tracks) {
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const FitTrackColumns& t = tracks[i];
    const std::size_t n = t.range_m.size();
    for (const std::size_t size : {t.sin_phi_b.size(), t.sin_phi_h.size(), t.ref_north_m.size(),
                                   t.ref_up_m.size(), t.ref_east_m.size()}) {
      if (size != n) {
        return Status::InvalidSample(TrackLengths(i), "columns of " + std::to_string(n) + " and " +
                                                          std::to_string(size) + " samples");
      }
    }
    if (!t.time_s.empty() && t.time_s.size() != n) {
      return Status::InvalidSample(
          TrackLengths(i),
          std::to_string(t.time_s.size()) + " times but " + std::to_string(n) + " samples");
    }
  }
  return Status::Ok();
}

namespace {

Status CheckLengths(std::span<const FitTrackColumns> tracks) { return CheckColumnLengths(tracks); }

// Sample by sample at the estimate: the residuals were asked for, or the moments lose too many
// digits. Returns the sum of squares.
template <class Track>
double ResidualsAfter(const Track& t, const Mat3& w_hat, bool keep, TrackResidual* r) {
  const std::size_t n = Samples(t);
  if (keep) r->residual_m.reserve(n);
  double after = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const Vec3 e = w_hat * BiconicToAntenna(RadarAt(t, k)) - ReferenceAt(t, k);
    after += e.squaredNorm();
    if (keep) r->residual_m.push_back(e);
  }
  return after;
}

std::string PaperMessage(const FitOptions& options, const FitSummary& s) {
  char buf[256];
  const bool closed = options.solver == Solver::kClosedForm;
  std::snprintf(
      buf, sizeof buf, "%s: %s%s; RMS %.3f m -> %.3f m over %lld samples; condition %.3g",
      SolverName(options.solver, true), std::string(TerminationName(s.termination)).c_str(),
      closed ? "" : (" after " + std::to_string(s.evaluations) + " evaluations").c_str(),
      s.rms_before_m, s.rms_after_m, static_cast<long long>(s.samples), s.condition_number);
  return buf;
}

// The extended report of the paper's fit: observability on its normal matrix at the estimate,
// and the outliers from its residuals (kept only on request).
template <class Track>
Status AddExtendedReport(std::span<const Track> tracks, const FitOptions& options,
                         FitSummary* out) {
  out->extended_report = true;
  const double n = static_cast<double>(out->samples);
  out->cost_before = out->rms_before_m * out->rms_before_m * n;
  out->correlation = Correlation(out->covariance);
  const Columns cols(PaperParameters());
  StatusOr<Conditioning> c = Condition(out->normal_matrix, cols, options);
  if (!c.ok()) return c.status();
  if (const Status s = CheckObservability(*c, options, &out->warnings); !s.ok()) return s;
  out->condition_number = c->condition;

  std::vector<double> norms;
  norms.reserve(static_cast<std::size_t>(out->samples));
  double sum_b2 = 0.0;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    for (std::size_t k = 0; k < Samples(tracks[i]); ++k) {
      norms.push_back(out->tracks[i].residual_m[k].norm());
      sum_b2 += ReferenceAt(tracks[i], k).squaredNorm();
    }
  }
  const LossFunction report{Loss::kCauchy,
                            AutomaticScale(norms, ScaleFloor(false, std::sqrt(sum_b2 / n)))};
  ReportOutliers(norms, report, options, out);
  if (!options.include_residuals) {
    for (TrackResidual& t : out->tracks) t.residual_m = {};
  }
  return Status::Ok();
}

// The sandwich's meat at the estimate for raw plots (fit.h "Uncertainty"): sum s s^T with the
// score s_i = (dW_i a)^T (W a - b), W = A^T(corrected), in one pass that reads either layout.
template <class Track>
Mat3 SandwichMeat(std::span<const Track> tracks, const Orientation& corrected,
                  const StopRequested* stop) {
  const Mat3 w = SiteToAntenna(corrected).transpose();
  const std::array<Mat3, 3> d = SiteToAntennaDerivatives(corrected);
  const Mat3 dw0 = d[0].transpose(), dw1 = d[1].transpose(), dw2 = d[2].transpose();
  Mat3 meat = Mat3::Zero();
  for (const Track& t : tracks) {
    PollStop(stop);
    for (std::size_t k = 0; k < Samples(t); ++k) {
      PollStop(stop, k);
      const Vec3 a = BiconicToAntenna(RadarAt(t, k));
      const Vec3 r = w * a - ReferenceAt(t, k);
      const Vec3 score((dw0 * a).dot(r), (dw1 * a).dot(r), (dw2 * a).dot(r));
      meat.noalias() += score * score.transpose();
    }
  }
  return meat;
}

// Each track's checked reduction about the nominal into per_track, their sum into *total.
template <class Track>
Status ReduceTracks(std::span<const Track> tracks, const Mat3& w_nominal, const StopRequested* stop,
                    std::vector<AlignmentReduction>* per_track, AlignmentReduction* total,
                    FitSummary* out) {
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    PollStop(stop);
    const Track& t = tracks[i];
    AlignmentReduction& track_reduction = (*per_track)[i];
    if (!ReduceTrack(t, w_nominal, &track_reduction)) {
      for (std::size_t k = 0;; ++k) {  // a sample failed: the first one is named
        if (Status s = CheckSample(RadarAt(t, k), ReferenceAt(t, k), i, k); !s.ok()) return s;
      }
    }
    out->tracks[i].target_id = std::string(t.target_id);
    out->tracks[i].samples = track_reduction.samples;
    out->tracks[i].rms_before_m =
        Rms(track_reduction.objective_m2, static_cast<double>(track_reduction.samples));
    total->Merge(track_reduction);
  }
  return Status::Ok();
}

template <class Track>
StatusOr<FitSummary> FitPaperTracks(const Orientation& nominal, std::span<const Track> tracks,
                                    const FitOptions& options) {
  const FitClock::time_point start = FitClock::now();
  if (const Status s = CheckLengths(tracks); !s.ok()) return s;
  const Mat3 w_nominal = SiteToAntenna(nominal).transpose();
  FitSummary out;
  out.tracks.resize(tracks.size());
  AlignmentReduction reduction;
  std::vector<AlignmentReduction> per_track(tracks.size());
  const StopRequested* stop = &options.stop_requested;
  if (Status s = ReduceTracks(tracks, w_nominal, stop, &per_track, &reduction, &out); !s.ok()) {
    return s;
  }
  StatusOr<FitSolution> solved = SolveReduced(nominal, reduction, options);
  if (!solved.ok()) return solved.status();
  const AngleBias bias = solved->bias;
  out.corrected = WithBias(nominal, bias);
  const Mat3 w_hat = SiteToAntenna(out.corrected).transpose();

  const bool keep = options.include_residuals || options.ReportsExtended();
  double after_total = 0.0;
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    PollStop(stop);
    TrackResidual& r = out.tracks[i];
    std::optional<double> after;
    if (!keep) after = ObjectiveAbout(per_track[i], w_nominal, w_hat);
    if (!after) after = ResidualsAfter(tracks[i], w_hat, keep, &r);
    r.rms_after_m = Rms(*after, static_cast<double>(r.samples));
    after_total += *after;
  }
  out.parameters = PaperParameters();
  out.solver = options.solver;
  out.samples = reduction.samples;
  const double n = static_cast<double>(out.samples);
  out.rms_before_m = Rms(reduction.objective_m2, n);
  out.rms_after_m = Rms(after_total, n);
  out.cost_after = after_total;
  out.normal_matrix = NormalMatrix(nominal, bias, reduction.scatter);
  // Raw plots: the sandwich; otherwise Fit replaces or clears this (fit.cc WithUncertainty).
  Mat3 covariance = GaussNewtonCovariance(out.normal_matrix, after_total, out.samples);
  if (options.samples == SampleOrigin::kRaw && 3 * out.samples > 3) {
    const double residuals = 3.0 * n;
    const Mat3 n_inverse = out.normal_matrix.ldlt().solve(Mat3::Identity());
    covariance = n_inverse * SandwichMeat(tracks, out.corrected, stop) * n_inverse *
                 (residuals / (residuals - 3.0));
    out.uncertainty = UncertaintyMethod::kSandwich;
  }
  out.covariance = covariance;
  out.value.head<3>() = bias;
  out.stddev.head<3>() = covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
  out.condition_number = solved->condition_number;
  out.evaluations = solved->evaluations;
  out.termination = solved->termination;
  out.message = PaperMessage(options, out);
  if (options.ReportsExtended()) {
    if (const Status s = AddExtendedReport(tracks, options, &out); !s.ok()) return s;
  }
  out.time_s = std::chrono::duration<double>(FitClock::now() - start).count();
  return out;
}

}  // namespace

StatusOr<FitSummary> FitPaperRoute(const Orientation& nominal, std::span<const FitTrack> tracks,
                                   const FitOptions& options) {
  return FitPaperTracks(nominal, tracks, options);
}

StatusOr<FitSummary> FitPaperRoute(const Orientation& nominal,
                                   std::span<const FitTrackColumns> tracks,
                                   const FitOptions& options) {
  return FitPaperTracks(nominal, tracks, options);
}

}  // namespace radalign::core::internal
