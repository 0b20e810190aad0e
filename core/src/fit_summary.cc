#include "radalign/core/fit_summary.h"

#include <algorithm>
#include <cmath>
#include <string_view>

#include "fit_report.h"

namespace radalign::core {

std::string_view UncertaintyMethodName(UncertaintyMethod m) {
  switch (m) {
    case UncertaintyMethod::kFisherInformation:
      return "FISHER_INFORMATION";
    case UncertaintyMethod::kSandwich:
      return "SANDWICH";
    case UncertaintyMethod::kSmootherPropagation:
      return "SMOOTHER_PROPAGATION";
    case UncertaintyMethod::kNone:
      break;
  }
  return "NONE";
}

std::string_view TerminationName(Termination t) {
  switch (t) {
    case Termination::kConvergedParameter:
      return "CONVERGED_PARAMETER";
    case Termination::kConvergedFunction:
      return "CONVERGED_FUNCTION";
    case Termination::kNoFurtherDecrease:
      return "NO_FURTHER_DECREASE";
    case Termination::kMaxIterations:
      return "MAX_ITERATIONS";
    case Termination::kSuccess:
      return "SUCCESS";
    case Termination::kStopvalReached:
      return "STOPVAL_REACHED";
    case Termination::kFtolReached:
      return "FTOL_REACHED";
    case Termination::kXtolReached:
      return "XTOL_REACHED";
    case Termination::kMaxevalReached:
      return "MAXEVAL_REACHED";
    case Termination::kMaxtimeReached:
      return "MAXTIME_REACHED";
    case Termination::kRoundoffLimited:
      return "ROUNDOFF_LIMITED";
    case Termination::kForcedStop:
      return "FORCED_STOP";
    case Termination::kClosedForm:
      return "CLOSED_FORM";
    case Termination::kFailure:
      break;
  }
  return "FAILURE";
}

bool FitSummary::usable() const {
  return termination != Termination::kFailure && termination != Termination::kForcedStop &&
         value.allFinite();
}

namespace internal {

double Rms(double sum_squares, double count) {
  return count > 0 ? std::sqrt(sum_squares / count) : 0.0;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

double ScaleFloor(bool measurement, double reference_rms_m) {
  return measurement ? 1e-3 : 1e-6 * reference_rms_m;
}
double AutomaticScale(const std::vector<double>& norms, double floor) {
  return std::max(2.5 * Median(norms), floor);
}

void ReportOutliers(const std::vector<double>& norms, const LossFunction& report,
                    const FitOptions& options, FitSummary* out) {
  std::size_t flat = 0;
  for (std::size_t i = 0; i < out->tracks.size(); ++i) {
    const TrackResidual& track = out->tracks[i];
    const auto n = static_cast<std::size_t>(track.samples);
    std::int64_t track_outliers = 0;
    for (std::size_t k = 0; k < n; ++k, ++flat) {
      const double w = report.Weight(norms[flat] * norms[flat]);
      if (w < options.outlier_weight) {
        out->outliers.push_back({static_cast<int>(i), static_cast<std::int64_t>(k), w});
        ++track_outliers;
      }
    }
    if (n == 0) continue;
    const double fraction = static_cast<double>(track_outliers) / static_cast<double>(n);
    if (fraction > options.flagged_track_fraction) {
      out->flagged_tracks.push_back(
          {static_cast<int>(i), track.target_id, fraction, track.rms_after_m});
    }
  }
}

ParameterMatrix Correlation(const ParameterMatrix& cov) {
  const ParameterVector sd = cov.diagonal().cwiseMax(0.0).cwiseSqrt();
  ParameterMatrix out = cov;
  for (int i = 0; i < cov.rows(); ++i) {
    for (int j = 0; j < cov.cols(); ++j) {
      const double d = sd[i] * sd[j];
      out(i, j) = i == j ? 1.0 : (d > 0.0 ? cov(i, j) / d : 0.0);
    }
  }
  return out;
}

const char* SolverName(Solver s, bool paper) {
  struct Names {
    const char* extended;
    const char* paper;
  };
  static constexpr Names kNames[] = {{"Nelder-Mead", "Nelder-Mead"},
                                     {"closed form", "closed form (Wahba/SVD)"},
                                     {"Levenberg-Marquardt", "Levenberg-Marquardt"}};
  const Names& n = kNames[static_cast<int>(s)];
  return paper ? n.paper : n.extended;
}

const char* LossName(Loss l) {
  switch (l) {
    case Loss::kHuber:
      return "Huber";
    case Loss::kCauchy:
      return "Cauchy";
    default:
      return "squared";
  }
}

}  // namespace internal
}  // namespace radalign::core
