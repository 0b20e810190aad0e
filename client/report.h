// Human-readable output of the CLI: summary tables (--format table) and the figure CSV files
// (--csv DIR). The wire is radians and metres; people get arcseconds and degrees here.
#pragma once

#include <filesystem>
#include <optional>
#include <ostream>
#include <string>

#include "radalign/v1/alignment.pb.h"

namespace radalign::client {

// Bias per angle in arcseconds with its standard deviation (± and its column only where the
// response has one), the corrected angles in degrees, RMS before and after overall and per track,
// evaluations, termination, condition number and the uncertainty's method ("uncertainty: none
// (see warnings)" without one). An extended fit lists its estimates instead (value ± stddev:
// arcsec, m, ppm for the range gain, ms for the time bias) with their correlation, and its
// outliers and flagged tracks; then every warning.
void WriteFitTable(const v1::FitRequest& request, const v1::FitResponse& response,
                   std::ostream& out);

// The RMS-vs-time table (paper Fig. 4) in arcseconds with the mean-error and CRLB columns, the
// mean reported stddev beside them and its 1 and 2 sigma coverage where the fits report one, and
// the true misalignment, i.e. the bias before alignment; for an extended fit also every estimated
// parameter's RMS, mean error, CRLB, mean reported stddev and efficiency (CRLB / RMS) in the
// units above.
void WriteSimulateTable(const v1::SimulateRequest& request, const v1::SimulateResponse& response,
                        std::ostream& out);

// Creates `dir` and writes fig4.csv (RMS vs time; the mean reported stddev and the coverages in
// the last columns, 0 where the fits report none) and fig3.csv (run 0's true, measured and smoothed
// series, long format; header only without include_tracks). Returns an error line on failure.
std::optional<std::string> WriteFigureCsv(const v1::SimulateResponse& response,
                                          const std::filesystem::path& dir);

}  // namespace radalign::client
