// The fit's report, shared by both routes (fit.h): RMS, the automatic loss scale, outliers and
// flagged tracks, correlation, the one solver-name table and the messages.
#pragma once

#include <string>
#include <vector>

#include "cost_models.h"
#include "radalign/core/fit_summary.h"

namespace radalign::core::internal {

double Rms(double sum_squares, double count);  // 0 for no samples
double Median(std::vector<double> v);

// 2.5 x the median residual norm, floored where the residuals vanish (noiseless data): 1e-3
// standard deviations, or 1e-6 of the references' RMS distance.
double ScaleFloor(bool measurement, double reference_rms_m);
double AutomaticScale(const std::vector<double>& norms, double floor);

// Outliers and flagged tracks from the residual norms at the estimate (all tracks' samples in
// order); out->tracks must hold samples, target_id and rms_after_m.
void ReportOutliers(const std::vector<double>& norms, const LossFunction& report,
                    const FitOptions& options, FitSummary* out);

ParameterMatrix Correlation(const ParameterMatrix& cov);

// The solver's name in messages: "Nelder-Mead", "Levenberg-Marquardt", "closed form" (the paper's
// message says "closed form (Wahba/SVD)").
const char* SolverName(Solver s, bool paper);
const char* LossName(Loss l);

}  // namespace radalign::core::internal
