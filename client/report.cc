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

}  // namespace

void WriteFitTable(const v1::FitRequest& request, const v1::FitResponse& response,
                   std::ostream& out) {
  const v1::Orientation& nominal = request.nominal();
  const v1::Orientation& corrected = response.corrected();
  out << Format("Alignment fit: %u samples in %d tracks\n", response.samples(),
                response.tracks_size());
  out << Format("  %-10s %14s   %12s  %14s  %16s\n", "angle", "bias [\"]", "stddev [\"]",
                "nominal [deg]", "corrected [deg]");
  const auto row = [&out](const char* name, double bias_rad, double stddev_rad, double nominal_rad,
                          double corrected_rad) {
    out << Format("  %-10s %14.4f ± %12.4f  %14.7f  %16.7f\n", name, Arcsec(bias_rad),
                  Arcsec(stddev_rad), nominal_rad * kDegPerRad, corrected_rad * kDegPerRad);
  };
  row("epsilon", response.bias().epsilon_rad(), response.bias_stddev().epsilon_rad(),
      nominal.epsilon_rad(), corrected.epsilon_rad());
  row("tau", response.bias().tau_rad(), response.bias_stddev().tau_rad(), nominal.tau_rad(),
      corrected.tau_rad());
  row("beta_a", response.bias().beta_a_rad(), response.bias_stddev().beta_a_rad(),
      nominal.beta_a_rad(), corrected.beta_a_rad());
  out << Format("  %-10s %29s  %14.7f  %16.7f\n", "epsilon_a", "(held at nominal)",
                nominal.epsilon_a_rad() * kDegPerRad, corrected.epsilon_a_rad() * kDegPerRad);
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
  out << "Bias-estimate error over the runs, arcseconds (CRLB: raw-measurement bound):\n";
  out << Format("%8s %8s | %9s %9s %9s | %9s %9s %9s | %9s %9s %9s\n", "time_s", "samples",
                "rms_eps", "rms_tau", "rms_beta", "mean_eps", "mean_tau", "mean_beta", "crlb_eps",
                "crlb_tau", "crlb_beta");
  for (const auto& p : response.rms_vs_time()) {
    out << Format("%8.2f %8u | %9.3f %9.3f %9.3f | %9.3f %9.3f %9.3f | %9.3f %9.3f %9.3f\n",
                  p.time_s(), p.samples(), Arcsec(p.rms_error().epsilon_rad()),
                  Arcsec(p.rms_error().tau_rad()), Arcsec(p.rms_error().beta_a_rad()),
                  Arcsec(p.mean_error().epsilon_rad()), Arcsec(p.mean_error().tau_rad()),
                  Arcsec(p.mean_error().beta_a_rad()), Arcsec(p.crlb_stddev().epsilon_rad()),
                  Arcsec(p.crlb_stddev().tau_rad()), Arcsec(p.crlb_stddev().beta_a_rad()));
  }
}

std::optional<std::string> WriteFigureCsv(const v1::SimulateResponse& response,
                                          const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return dir.string() + ": cannot create directory (" + ec.message() + ")";

  const std::filesystem::path fig4_path = dir / "fig4.csv";
  std::ofstream fig4(fig4_path);
  fig4 << "time_s,samples,rms_eps_arcsec,rms_tau_arcsec,rms_beta_arcsec,mean_eps_arcsec,"
          "mean_tau_arcsec,mean_beta_arcsec,crlb_eps_arcsec,crlb_tau_arcsec,crlb_beta_arcsec\n";
  for (const auto& p : response.rms_vs_time()) {
    const double cells[] = {
        Arcsec(p.rms_error().epsilon_rad()),   Arcsec(p.rms_error().tau_rad()),
        Arcsec(p.rms_error().beta_a_rad()),    Arcsec(p.mean_error().epsilon_rad()),
        Arcsec(p.mean_error().tau_rad()),      Arcsec(p.mean_error().beta_a_rad()),
        Arcsec(p.crlb_stddev().epsilon_rad()), Arcsec(p.crlb_stddev().tau_rad()),
        Arcsec(p.crlb_stddev().beta_a_rad())};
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
