// radalign_bench_fit_file FILE [--repetitions N]
//
// Times core::Fit (Nelder-Mead, default FitOptions) on the request of one shared-vector
// file ({"request": FitRequest JSON, ...}; ../shared/vectors/README.md) and prints one JSON line:
// {"median_s", "min_s", "bias_rad": [d_eps, d_tau, d_beta_a], "evaluations", ...}. Only the fit is
// timed, not the file parse. bench/peer_scipy.py runs this program for its comparison.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "radalign/core/fit.h"
#include "tests/common/vectors.h"

namespace {

namespace core = radalign::core;

int Usage() {
  std::fprintf(stderr, "usage: radalign_bench_fit_file FILE [--repetitions N]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string file;
  int repetitions = 200;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--repetitions" && i + 1 < argc) {
      repetitions = std::atoi(argv[++i]);
      if (repetitions < 1) return Usage();
    } else if (file.empty() && !arg.starts_with("--")) {
      file = arg;
    } else {
      return Usage();
    }
  }
  if (file.empty()) return Usage();

  radalign::testing::FitCase fit_case;
  try {
    fit_case = radalign::testing::LoadFitCaseFile(file);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "radalign_bench_fit_file: %s\n", e.what());
    return 1;
  }

  const core::FitOptions options;  // Nelder-Mead, the defaults a Fit request gets
  std::vector<double> seconds;
  seconds.reserve(repetitions);
  core::FitSummary summary;
  for (int r = 0; r < repetitions; ++r) {
    const auto start = std::chrono::steady_clock::now();
    auto fit = core::Fit(fit_case.nominal, fit_case.tracks, options);
    const auto stop = std::chrono::steady_clock::now();
    if (!fit.ok()) {
      std::fprintf(stderr, "radalign_bench_fit_file: %s\n", fit.status().message().c_str());
      return 1;
    }
    seconds.push_back(std::chrono::duration<double>(stop - start).count());
    summary = std::move(fit).value();
  }
  std::sort(seconds.begin(), seconds.end());
  const std::size_t n = seconds.size();
  const double median = n % 2 == 1 ? seconds[n / 2] : 0.5 * (seconds[n / 2 - 1] + seconds[n / 2]);

  const core::AngleBias& bias = summary.bias();
  std::printf(
      "{\"median_s\": %.9g, \"min_s\": %.9g, \"repetitions\": %d, \"samples\": %lld, "
      "\"bias_rad\": [%.17g, %.17g, %.17g], \"evaluations\": %d, \"termination\": \"%s\"}\n",
      median, seconds.front(), repetitions, static_cast<long long>(summary.samples), bias[0],
      bias[1], bias[2], summary.evaluations,
      std::string(core::TerminationName(summary.termination)).c_str());
  return 0;
}
