#include "report.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <numbers>
#include <string_view>
#include <system_error>

namespace radalign::client {
namespace {

constexpr double kArcsecPerRad = 648000.0 / std::numbers::pi;
constexpr double kDegPerRad = 180.0 / std::numbers::pi;
constexpr double kDefaultOutlierScale_m = 5e3;  // SimulateRequest.outlier_scale_m unset

[[gnu::format(printf, 1, 2)]] std::string Format(const char* format, ...) {
  char buffer[512];
  va_list args;
  va_start(args, format);
  const int length = std::vsnprintf(buffer, sizeof buffer, format, args);
  va_end(args);
  if (length < 0) return {};
  return std::string(buffer,
                     std::min<std::size_t>(static_cast<std::size_t>(length), sizeof buffer - 1));
}

// CSV cells: the shortest text that reads back as the same double.
std::string Cell(double value) {
  char buffer[32];
  const auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, value);
  return ec == std::errc() ? std::string(buffer, end) : "nan";
}

double Arcsec(double rad) { return rad * kArcsecPerRad; }

// A parameter's value in the unit people read it in: arcseconds for angles, metres, parts per
// million for the range gain, milliseconds for the time bias.
struct HumanUnit {
  double per_wire_unit;
  const char* name;
};

HumanUnit UnitOf(v1::Parameter p) {
  switch (p) {
    case v1::EPSILON:
    case v1::TAU:
    case v1::BETA_A:
    case v1::EPSILON_A:
      return {kArcsecPerRad, "arcsec"};
    case v1::RANGE_GAIN:
      return {1e6, "ppm"};
    case v1::TIME_BIAS:
      return {1e3, "ms"};
    case v1::RANGE_BIAS:
    case v1::SITE_NORTH:
    case v1::SITE_UP:
    case v1::SITE_EAST:
    default:  // proto3 enums are open; the API refuses unknown values before this
      return {1.0, "m"};
  }
}

std::string ParameterLabel(int p) {
  return v1::Parameter_IsValid(p) ? v1::Parameter_Name(static_cast<v1::Parameter>(p))
                                  : "PARAMETER_" + std::to_string(p);
}

// Whether the response reports a stddev (else the table leaves the ± and its column out).
bool HasStddev(const v1::FitResponse& response) {
  return response.uncertainty() != v1::UNCERTAINTY_NONE;
}

// "± 1.2345" in a column of `width`, or nothing without a stddev.
std::string PlusMinus(bool has_stddev, int width, double stddev) {
  return has_stddev ? Format(" ± %*.4f", width, stddev) : std::string();
}

void WriteEstimates(const v1::FitResponse& response, std::ostream& out) {
  const bool stddev = HasStddev(response);
  out << Format("  %-12s %14s", "parameter", "estimate")
      << (stddev ? Format("   %12s", "stddev") : "") << "  unit\n";
  for (const auto& e : response.estimates()) {
    const HumanUnit unit = UnitOf(e.parameter());
    out << Format("  %-12s %14.4f", ParameterLabel(e.parameter()).c_str(),
                  e.value() * unit.per_wire_unit)
        << PlusMinus(stddev, 12, e.stddev() * unit.per_wire_unit) << "  " << unit.name << "\n";
  }
  const int n = response.estimates_size();
  if (n > 1 && response.correlation_size() == n * n) {
    out << "Correlation:\n" << Format("  %-12s", "");
    for (const auto& e : response.estimates()) {
      out << Format(" %10.10s", ParameterLabel(e.parameter()).c_str());
    }
    out << "\n";
    for (int i = 0; i < n; ++i) {
      out << Format("  %-12s", ParameterLabel(response.estimates(i).parameter()).c_str());
      for (int j = 0; j < n; ++j) out << Format(" %10.4f", response.correlation(i * n + j));
      out << "\n";
    }
  }
}

// Every outlier would flood a terminal: the count and the first few.
constexpr int kOutliersListed = 10;

void WriteOutliers(const v1::FitResponse& response, std::ostream& out) {
  if (response.outliers_size() > 0) {
    out << Format("Outliers: %d samples down-weighted by the robust loss",
                  response.outliers_size());
    out << (response.outliers_size() > kOutliersListed ? ", the first:\n" : ":\n");
    out << Format("  %-12s %8s  %12s  %8s\n", "track", "sample", "time [s]", "weight");
    for (int i = 0; i < response.outliers_size() && i < kOutliersListed; ++i) {
      const auto& o = response.outliers(i);
      out << Format("  %-12s %8u  %12.3f  %8.4f\n", o.target_id().c_str(), o.sample(), o.time_s(),
                    o.weight());
    }
  }
  for (const auto& t : response.flagged_tracks()) {
    out << Format(
        "Track %s is not its reference's target: %.1f%% of its samples are outliers, "
        "rms after %.6g m\n",
        t.target_id().c_str(), 100.0 * t.outlier_fraction(), t.rms_after_m());
  }
}

// The extended model's truth, when any of it is injected.
void WriteInjectedTruth(const v1::SimulateRequest& r, std::ostream& out) {
  const v1::SiteVector& s = r.true_site_offset_m();
  if (r.true_bias_epsilon_a_rad() != 0.0 || r.true_range_bias_m() != 0.0 ||
      r.true_range_gain() != 0.0 || r.true_time_bias_s() != 0.0 || s.north() != 0.0 ||
      s.up() != 0.0 || s.east() != 0.0) {
    out << Format(
        "Injected: epsilon_a %.3f\", range bias %.3f m, range gain %.3f ppm, time bias "
        "%.3f ms, site offset (north %.3f, up %.3f, east %.3f) m\n",
        Arcsec(r.true_bias_epsilon_a_rad()), r.true_range_bias_m(), r.true_range_gain() * 1e6,
        r.true_time_bias_s() * 1e3, s.north(), s.up(), s.east());
  }
  if (r.outlier_fraction() > 0.0) {
    out << Format("Outliers: %.2f%% of the references moved by %.6g m\n",
                  100.0 * r.outlier_fraction(),
                  r.outlier_scale_m() > 0.0 ? r.outlier_scale_m() : kDefaultOutlierScale_m);
  }
}

// Every estimated parameter of an extended fit at each report time, in its human unit; "reported"
// is the mean stddev its fits reported (0: none).
void WriteParameterStatistics(const v1::SimulateResponse& response, std::ostream& out) {
  bool header = false;
  for (const auto& p : response.rms_vs_time()) {
    for (const auto& e : p.parameters()) {
      if (!header) {
        out << "Every estimated parameter (efficiency = CRLB / RMS; 1 is efficient):\n";
        out << Format("%8s  %-12s %12s %12s %12s %12s %10s  %s\n", "time_s", "parameter", "rms",
                      "mean", "crlb", "reported", "efficiency", "unit");
        header = true;
      }
      const HumanUnit unit = UnitOf(e.parameter());
      out << Format("%8.2f  %-12s %12.4f %12.4f %12.4f %12.4f %10.4f  %s\n", p.time_s(),
                    ParameterLabel(e.parameter()).c_str(), e.rms_error() * unit.per_wire_unit,
                    e.mean_error() * unit.per_wire_unit, e.crlb_stddev() * unit.per_wire_unit,
                    e.mean_reported_stddev() * unit.per_wire_unit, e.efficiency(), unit.name);
    }
  }
}

// Three angles in arcseconds, in the table's 9-wide cells.
std::string AngleCells(const v1::Bias& b) {
  return Format("%9.3f %9.3f %9.3f", Arcsec(b.epsilon_rad()), Arcsec(b.tau_rad()),
                Arcsec(b.beta_a_rad()));
}

// How often the truth lay within 1 and 2 reported stddevs: 68% and 95% when they are honest.
void WriteCoverage(const v1::SimulateResponse& response, std::ostream& out) {
  out << "Coverage of the reported stddev, % of runs within 1 and 2 of it (honest: 68, 95):\n";
  out << Format("%8s | %9s %9s %9s | %9s %9s %9s\n", "time_s", "1s_eps", "1s_tau", "1s_beta",
                "2s_eps", "2s_tau", "2s_beta");
  const auto percent = [](const v1::AngleFractions& f) {
    return Format("%9.1f %9.1f %9.1f", 100.0 * f.epsilon(), 100.0 * f.tau(), 100.0 * f.beta_a());
  };
  for (const auto& p : response.rms_vs_time()) {
    out << Format("%8.2f | %s | %s\n", p.time_s(), percent(p.coverage_1sigma()).c_str(),
                  percent(p.coverage_2sigma()).c_str());
  }
}

// The paper's table: the three fitted angles beside their nominal and corrected values.
void WritePaperAngles(const v1::Orientation& nominal, const v1::FitResponse& response,
                      std::ostream& out) {
  const v1::Orientation& corrected = response.corrected();
  const bool stddev = HasStddev(response);
  out << Format("  %-10s %14s", "angle", "bias [\"]")
      << (stddev ? Format("   %12s", "stddev [\"]") : "")
      << Format("  %14s  %16s\n", "nominal [deg]", "corrected [deg]");
  const auto row = [&out, stddev](const char* name, double bias_rad, double stddev_rad,
                                  double nominal_rad, double corrected_rad) {
    out << Format("  %-10s %14.4f", name, Arcsec(bias_rad))
        << PlusMinus(stddev, 12, Arcsec(stddev_rad))
        << Format("  %14.7f  %16.7f\n", nominal_rad * kDegPerRad, corrected_rad * kDegPerRad);
  };
  row("epsilon", response.bias().epsilon_rad(), response.bias_stddev().epsilon_rad(),
      nominal.epsilon_rad(), corrected.epsilon_rad());
  row("tau", response.bias().tau_rad(), response.bias_stddev().tau_rad(), nominal.tau_rad(),
      corrected.tau_rad());
  row("beta_a", response.bias().beta_a_rad(), response.bias_stddev().beta_a_rad(),
      nominal.beta_a_rad(), corrected.beta_a_rad());
  // The bias column alone is too narrow for the whole note.
  out << Format("  %-10s %*s  %14.7f  %16.7f\n", "epsilon_a", stddev ? 29 : 14,
                stddev ? "(held at nominal)" : "(held)", nominal.epsilon_a_rad() * kDegPerRad,
                corrected.epsilon_a_rad() * kDegPerRad);
}

}  // namespace

void WriteFitTable(const v1::FitRequest& request, const v1::FitResponse& response,
                   std::ostream& out) {
  const v1::Orientation& nominal = request.nominal();
  const v1::Orientation& corrected = response.corrected();
  out << Format("Alignment fit: %u samples in %d tracks\n", response.samples(),
                response.tracks_size());
  if (response.estimates_size() > 0) {
    WriteEstimates(response, out);
    out << Format(
        "Corrected orientation [deg]: epsilon %.7f, tau %.7f, beta_a %.7f, "
        "epsilon_a %.7f\n",
        corrected.epsilon_rad() * kDegPerRad, corrected.tau_rad() * kDegPerRad,
        corrected.beta_a_rad() * kDegPerRad, corrected.epsilon_a_rad() * kDegPerRad);
  } else {
    WritePaperAngles(nominal, response, out);
  }
  out << Format("RMS residual: before %.6g m, after %.6g m\n", response.rms_before_m(),
                response.rms_after_m());
  if (response.tracks_size() > 0) {
    out << Format("  %-12s %8s  %16s  %16s\n", "track", "samples", "rms before [m]",
                  "rms after [m]");
    for (const auto& t : response.tracks()) {
      out << Format("  %-12s %8u  %16.6g  %16.6g\n", t.target_id().c_str(), t.samples(),
                    t.rms_before_m(), t.rms_after_m());
    }
  }
  out << Format("Evaluations %u, termination %s, condition number %.6g\n", response.evaluations(),
                response.termination().c_str(), response.condition_number());
  out << "uncertainty: "
      << (HasStddev(response) ? v1::UncertaintyMethod_Name(response.uncertainty())
                              : std::string("none (see warnings)"))
      << "\n";
  WriteOutliers(response, out);
  for (const auto& w : response.warnings()) out << "Warning: " << w << "\n";
  if (!response.message().empty()) out << response.message() << "\n";
}

void WriteSimulateTable(const v1::SimulateRequest& request, const v1::SimulateResponse& response,
                        std::ostream& out) {
  const v1::Bias& truth = request.true_bias();
  out << Format("Monte Carlo: %u runs, %d targets\n", response.monte_carlo_runs(),
                response.targets_size());
  out << Format(
      "True misalignment (bias before alignment): epsilon %.3f\", tau %.3f\", beta_a %.3f\"\n",
      Arcsec(truth.epsilon_rad()), Arcsec(truth.tau_rad()), Arcsec(truth.beta_a_rad()));
  WriteInjectedTruth(request, out);
  const bool reported =
      std::any_of(response.rms_vs_time().begin(), response.rms_vs_time().end(),
                  [](const v1::RmsPoint& p) { return p.has_mean_reported_stddev(); });
  out << "Bias-estimate error over the runs, arcseconds (CRLB: raw-measurement bound"
      << (reported ? "; rep: the mean stddev the fits reported" : "") << "):\n";
  out << Format("%8s %8s | %9s %9s %9s | %9s %9s %9s | %9s %9s %9s", "time_s", "samples", "rms_eps",
                "rms_tau", "rms_beta", "mean_eps", "mean_tau", "mean_beta", "crlb_eps", "crlb_tau",
                "crlb_beta")
      << (reported ? Format(" | %9s %9s %9s", "rep_eps", "rep_tau", "rep_beta") : "") << "\n";
  for (const auto& p : response.rms_vs_time()) {
    out << Format("%8.2f %8u | %s | %s | %s", p.time_s(), p.samples(),
                  AngleCells(p.rms_error()).c_str(), AngleCells(p.mean_error()).c_str(),
                  AngleCells(p.crlb_stddev()).c_str())
        << (reported ? " | " + AngleCells(p.mean_reported_stddev()) : "") << "\n";
  }
  if (reported) {
    WriteCoverage(response, out);
  } else {
    out << "The fits reported no stddev (uncertainty: none).\n";
  }
  WriteParameterStatistics(response, out);
}

std::optional<std::string> WriteFigureCsv(const v1::SimulateResponse& response,
                                          const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return dir.string() + ": cannot create directory (" + ec.message() + ")";

  const std::filesystem::path fig4_path = dir / "fig4.csv";
  std::ofstream fig4(fig4_path);
  // New columns go at the end: bench/plot_figures.py and scripts read these by name or place.
  fig4 << "time_s,samples,rms_eps_arcsec,rms_tau_arcsec,rms_beta_arcsec,mean_eps_arcsec,"
          "mean_tau_arcsec,mean_beta_arcsec,crlb_eps_arcsec,crlb_tau_arcsec,crlb_beta_arcsec,"
          "reported_eps_arcsec,reported_tau_arcsec,reported_beta_arcsec,coverage1_eps,"
          "coverage1_tau,coverage1_beta,coverage2_eps,coverage2_tau,coverage2_beta\n";
  for (const auto& p : response.rms_vs_time()) {
    const v1::AngleFractions& c1 = p.coverage_1sigma();
    const v1::AngleFractions& c2 = p.coverage_2sigma();
    const double cells[] = {Arcsec(p.rms_error().epsilon_rad()),
                            Arcsec(p.rms_error().tau_rad()),
                            Arcsec(p.rms_error().beta_a_rad()),
                            Arcsec(p.mean_error().epsilon_rad()),
                            Arcsec(p.mean_error().tau_rad()),
                            Arcsec(p.mean_error().beta_a_rad()),
                            Arcsec(p.crlb_stddev().epsilon_rad()),
                            Arcsec(p.crlb_stddev().tau_rad()),
                            Arcsec(p.crlb_stddev().beta_a_rad()),
                            Arcsec(p.mean_reported_stddev().epsilon_rad()),
                            Arcsec(p.mean_reported_stddev().tau_rad()),
                            Arcsec(p.mean_reported_stddev().beta_a_rad()),
                            c1.epsilon(),
                            c1.tau(),
                            c1.beta_a(),
                            c2.epsilon(),
                            c2.tau(),
                            c2.beta_a()};
    fig4 << Cell(p.time_s()) << ',' << p.samples();
    for (double c : cells) fig4 << ',' << Cell(c);
    fig4 << '\n';
  }
  fig4.close();
  if (!fig4) return fig4_path.string() + ": write failed (" + std::strerror(errno) + ")";

  const std::filesystem::path fig3_path = dir / "fig3.csv";
  std::ofstream fig3(fig3_path);
  fig3 << "target_id,kind,time_s,range_m,sin_phi_b,sin_phi_h\n";
  const auto rows = [&fig3](const std::string& id, std::string_view kind, const auto& time_s,
                            const auto& range_m, const auto& sin_phi_b, const auto& sin_phi_h) {
    for (int k = 0;
         k < time_s.size() && k < range_m.size() && k < sin_phi_b.size() && k < sin_phi_h.size();
         ++k) {
      fig3 << id << ',' << kind << ',' << Cell(time_s[k]) << ',' << Cell(range_m[k]) << ','
           << Cell(sin_phi_b[k]) << ',' << Cell(sin_phi_h[k]) << '\n';
    }
  };
  for (const auto& t : response.tracks()) {
    rows(t.target_id(), "true", t.time_s(), t.true_range_m(), t.true_sin_phi_b(),
         t.true_sin_phi_h());
    rows(t.target_id(), "measured", t.time_s(), t.measured_range_m(), t.measured_sin_phi_b(),
         t.measured_sin_phi_h());
    rows(t.target_id(), "smoothed", t.smoothed_time_s(), t.smoothed_range_m(),
         t.smoothed_sin_phi_b(), t.smoothed_sin_phi_h());
  }
  fig3.close();
  if (!fig3) return fig3_path.string() + ": write failed (" + std::strerror(errno) + ")";
  return std::nullopt;
}

}  // namespace radalign::client
