// The transport-neutral API layer (api/): validation, proto <-> core conversion, JSON, and
// Fit on the shared vectors.
#include <google/protobuf/unknown_field_set.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "api/alignment_api.h"
#include "api/error.h"
#include "api/json/json.h"
#include "common/tolerances.h"
#include "common/vectors.h"
#include "radalign/core/bias_model.h"
#include "radalign/core/fit.h"
#include "radalign/core/frames.h"
#include "radalign/core/monte_carlo.h"
#include "radalign/core/random.h"
#include "radalign/core/scenario.h"

namespace radalign::api {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
using testing::kNoiselessTol_arcsec;
using testing::kNoisyTol_arcsec;
constexpr double kFigureRelTol = 1e-6;  // samples, RMS before and after against the vectors
constexpr double kNoiselessRmsAfter_m = 1e-6;

// The warnings of a response without a stddev, exactly: clients may match them.
constexpr char kWarningSmootherUnknown[] =
    "bias_stddev: not reported: the tracks are smoothed (options.input SMOOTHED) and "
    "options.tracks_smoothed_by does not say by what; a smoothed track's errors are correlated "
    "along it, so the residuals do not give the estimate's uncertainty. Declare "
    "options.tracks_smoothed_by and options.noise (the raw plots' noise), or send raw plots with "
    "options.input RAW";
constexpr char kWarningSmootherWithoutNoise[] =
    "bias_stddev: not reported: options.tracks_smoothed_by declares the smoother, but "
    "options.noise does not give the raw plots' noise behind it, which the uncertainty is "
    "propagated from. Add options.noise (sigma_range_m, sigma_sin_phi_b, sigma_sin_phi_h)";

const core::Orientation kNominal = {0.0, 0.0, 30 * core::kRadPerDeg, 15 * core::kRadPerDeg};
const core::AngleBias kTrueBias = core::AngleBias(100.152, -50.565, -415.685) / core::kArcsecPerRad;

// Noiseless straight-line tracks seen from the true orientation, as core types: 3 targets x 5
// samples.
std::vector<core::FitTrack> SyntheticTracks() {
  const core::Mat3 a_true = core::SiteToAntenna(core::WithBias(kNominal, kTrueBias));
  const core::Vec3 starts[] = {{40e3, 5e3, 20e3}, {50e3, 2e3, 35e3}, {30e3, 8e3, 10e3}};
  const core::Vec3 velocity(-150.0, 0.0, 120.0);
  std::vector<core::FitTrack> tracks;
  for (int i = 0; i < 3; ++i) {
    core::FitTrack t;
    t.target_id = "target-" + std::to_string(i);
    for (int k = 0; k < 5; ++k) {
      const double time_s = 0.5 * k;
      const core::Vec3 site_m = starts[i] + velocity * time_s;
      t.time_s.push_back(time_s);
      t.radar.push_back(core::SiteToBiconic(a_true, site_m));
      t.reference_m.push_back(site_m);
    }
    tracks.push_back(std::move(t));
  }
  return tracks;
}

v1::FitRequest ToRequest(const std::vector<core::FitTrack>& tracks) {
  v1::FitRequest r;
  r.mutable_nominal()->set_beta_a_rad(kNominal.beta_a_rad);
  r.mutable_nominal()->set_epsilon_a_rad(kNominal.epsilon_a_rad);
  for (const auto& t : tracks) {
    v1::Track* track = r.add_tracks();
    track->set_target_id(t.target_id);
    for (std::size_t k = 0; k < t.time_s.size(); ++k) {
      track->add_time_s(t.time_s[k]);
      track->add_range_m(t.radar[k].range_m);
      track->add_sin_phi_b(t.radar[k].sin_phi_b);
      track->add_sin_phi_h(t.radar[k].sin_phi_h);
      track->add_ref_north_m(t.reference_m[k][0]);
      track->add_ref_up_m(t.reference_m[k][1]);
      track->add_ref_east_m(t.reference_m[k][2]);
    }
  }
  return r;
}

v1::FitRequest ValidFitRequest() { return ToRequest(SyntheticTracks()); }

// A small scenario that runs in milliseconds.
v1::SimulateRequest SmallSimulateRequest() {
  v1::SimulateRequest r = PaperScenario(3);
  r.set_duration_s(10.0);
  r.clear_report_times_s();
  r.add_report_times_s(5.0);
  r.add_report_times_s(10.0);
  return r;
}

struct FitCase {
  std::string name;
  std::function<void(v1::FitRequest&)> mutate;
  std::string expected;  // the whole message starts with this
};

TEST(ApiValidation, ValidRequestsPass) {
  EXPECT_FALSE(ValidateFitRequest(ValidFitRequest()).has_value());
  EXPECT_FALSE(ValidateSimulateRequest(SmallSimulateRequest()).has_value());
  EXPECT_FALSE(ValidateSimulateRequest(PaperScenario(500)).has_value());
  EXPECT_FALSE(ValidateSimulateRequest(v1::SimulateRequest()).has_value());  // all defaults
}

TEST(ApiValidation, EachFitRuleNamesTheField) {
  const std::vector<FitCase> cases = {
      {"no tracks", [](auto& r) { r.clear_tracks(); }, "tracks: at least one track"},
      {"empty track", [](auto& r) { *r.mutable_tracks(0) = v1::Track(); },
       "tracks[0].time_s: empty"},
      {"short column", [](auto& r) { r.mutable_tracks(1)->mutable_range_m()->RemoveLast(); },
       "tracks[1].range_m: length 4, expected 5 (time_s)"},
      {"long column", [](auto& r) { r.mutable_tracks(2)->add_ref_east_m(1.0); },
       "tracks[2].ref_east_m: length 6, expected 5 (time_s)"},
      {"time NaN", [](auto& r) { r.mutable_tracks(0)->set_time_s(2, kNaN); },
       "tracks[0].time_s[2]: must be finite"},
      {"time decreases", [](auto& r) { r.mutable_tracks(1)->set_time_s(3, 0.1); },
       "tracks[1].time_s[3]: decreases"},
      {"range zero", [](auto& r) { r.mutable_tracks(0)->set_range_m(1, 0.0); },
       "tracks[0].range_m[1]: must be > 0"},
      {"range negative", [](auto& r) { r.mutable_tracks(0)->set_range_m(3, -1.0); },
       "tracks[0].range_m[3]: must be > 0"},
      {"range infinite", [](auto& r) { r.mutable_tracks(2)->set_range_m(4, kInf); },
       "tracks[2].range_m[4]: must be finite"},
      {"sin_phi_b over 1", [](auto& r) { r.mutable_tracks(2)->set_sin_phi_b(4, 1.5); },
       "tracks[2].sin_phi_b[4]: |value| > 1"},
      {"sin_phi_h under -1", [](auto& r) { r.mutable_tracks(0)->set_sin_phi_h(0, -1.01); },
       "tracks[0].sin_phi_h[0]: |value| > 1"},
      {"sin_phi_h NaN", [](auto& r) { r.mutable_tracks(0)->set_sin_phi_h(1, kNaN); },
       "tracks[0].sin_phi_h[1]: must be finite"},
      {"outside the biconic domain",
       [](auto& r) {
         r.mutable_tracks(1)->set_sin_phi_b(2, 0.8);
         r.mutable_tracks(1)->set_sin_phi_h(2, 0.8);
       },
       "tracks[1].sin_phi_h[2]: sin_phi_b^2 + sin_phi_h^2 = 1.28"},
      {"reference NaN", [](auto& r) { r.mutable_tracks(0)->set_ref_up_m(3, kNaN); },
       "tracks[0].ref_up_m[3]: must be finite"},
      {"reference infinite", [](auto& r) { r.mutable_tracks(2)->set_ref_north_m(0, -kInf); },
       "tracks[2].ref_north_m[0]: must be finite"},
      // Two bad samples: the first in track and sample order is named, whichever rule it breaks
      // (the paper's fit checks the times apart from the other values).
      {"bad range before a decreasing time",
       [](auto& r) {
         r.mutable_tracks(0)->set_range_m(1, 0.0);
         r.mutable_tracks(0)->set_time_s(3, 0.0);
       },
       "tracks[0].range_m[1]: must be > 0"},
      {"decreasing time before a bad reference",
       [](auto& r) {
         r.mutable_tracks(1)->set_time_s(2, 0.0);
         r.mutable_tracks(2)->set_ref_up_m(0, kNaN);
       },
       "tracks[1].time_s[2]: decreases"},
      {"nominal NaN", [](auto& r) { r.mutable_nominal()->set_beta_a_rad(kNaN); },
       "nominal.beta_a_rad: must be finite"},
      {"nominal infinite", [](auto& r) { r.mutable_nominal()->set_epsilon_a_rad(kInf); },
       "nominal.epsilon_a_rad: must be finite"},
      {"negative step", [](auto& r) { r.mutable_options()->set_initial_step_rad(-1e-3); },
       "options.initial_step_rad: must be >= 0"},
      {"infinite step", [](auto& r) { r.mutable_options()->set_initial_step_rad(kInf); },
       "options.initial_step_rad: must be finite"},
      {"negative tolerance", [](auto& r) { r.mutable_options()->set_x_tolerance_rad(-1.0); },
       "options.x_tolerance_rad: must be >= 0"},
      {"NaN tolerance", [](auto& r) { r.mutable_options()->set_x_tolerance_rad(kNaN); },
       "options.x_tolerance_rad: must be finite"},
      {"unknown solver",
       [](auto& r) { r.mutable_options()->set_solver(static_cast<v1::Solver>(7)); },
       "options.solver: unknown value 7"},
      {"unknown input",
       [](auto& r) { r.mutable_options()->set_input(static_cast<v1::TrackInput>(9)); },
       "options.input: unknown value 9"},
      // Extended model.
      {"unknown parameter",
       [](auto& r) {
         r.mutable_options()->add_parameters(v1::EPSILON);
         r.mutable_options()->add_parameters(static_cast<v1::Parameter>(12));
       },
       "options.parameters[1]: unknown value 12"},
      {"unspecified parameter",
       [](auto& r) { r.mutable_options()->add_parameters(v1::PARAMETER_UNSPECIFIED); },
       "options.parameters[0]: PARAMETER_UNSPECIFIED is not a parameter"},
      {"repeated parameter",
       [](auto& r) {
         for (const auto p : {v1::EPSILON, v1::TAU, v1::RANGE_BIAS, v1::TAU}) {
           r.mutable_options()->add_parameters(p);
         }
       },
       "options.parameters[3]: TAU repeated (first at options.parameters[1])"},
      {"unknown loss", [](auto& r) { r.mutable_options()->set_loss(static_cast<v1::Loss>(3)); },
       "options.loss: unknown value 3"},
      {"robust loss with a negative scale",
       [](auto& r) {
         r.mutable_options()->set_loss(v1::CAUCHY);
         r.mutable_options()->set_loss_scale(-2.0);
       },
       "options.loss_scale: must be > 0, or 0 (unset) for a scale picked from the data, got -2"},
      {"scale without a robust loss", [](auto& r) { r.mutable_options()->set_loss_scale(3.0); },
       "options.loss_scale: must be 0 (unset) with loss SQUARED, got 3"},
      {"NaN loss scale",
       [](auto& r) {
         r.mutable_options()->set_loss(v1::HUBER);
         r.mutable_options()->set_loss_scale(kNaN);
       },
       "options.loss_scale: must be finite"},
      {"zero range sigma",
       [](auto& r) {
         r.mutable_options()->mutable_noise()->set_sigma_sin_phi_b(0.002);
         r.mutable_options()->mutable_noise()->set_sigma_sin_phi_h(0.002);
       },
       "options.noise.sigma_range_m: must be > 0, got 0"},
      {"negative sine sigma",
       [](auto& r) {
         r.mutable_options()->mutable_noise()->set_sigma_range_m(50.0);
         r.mutable_options()->mutable_noise()->set_sigma_sin_phi_b(-0.002);
       },
       "options.noise.sigma_sin_phi_b: must be > 0"},
      {"initial step with the extended solvers",
       [](auto& r) {
         r.mutable_options()->set_solver(v1::LEVENBERG_MARQUARDT);
         r.mutable_options()->set_initial_step_rad(1e-3);
       },
       "options.initial_step_rad: steers the paper's Nelder-Mead only"},
      {"x tolerance with an extended set",
       [](auto& r) {
         r.mutable_options()->add_parameters(v1::RANGE_BIAS);
         r.mutable_options()->set_x_tolerance_rad(1e-9);
       },
       "options.x_tolerance_rad: steers the paper's Nelder-Mead only"},
      {"infinite sine sigma",
       [](auto& r) {
         r.mutable_options()->mutable_noise()->set_sigma_range_m(50.0);
         r.mutable_options()->mutable_noise()->set_sigma_sin_phi_b(0.002);
         r.mutable_options()->mutable_noise()->set_sigma_sin_phi_h(kInf);
       },
       "options.noise.sigma_sin_phi_h: must be finite"},
      // The declared smoother (uncertainty).
      {"raw plots declared smoothed",
       [](auto& r) {
         r.mutable_options()->set_input(v1::RAW);
         r.mutable_options()->set_tracks_smoothed_by(v1::SMOOTHER_RTS);
       },
       "options.tracks_smoothed_by: raw plots (options.input RAW) are not smoothed; leave it "
       "unset, or send the smoothed tracks with input SMOOTHED"},
      {"unknown smoother",
       [](auto& r) {
         r.mutable_options()->set_tracks_smoothed_by(static_cast<v1::TracksSmoothedBy>(3));
       },
       "options.tracks_smoothed_by: unknown value 3"},
      {"negative process noise",
       [](auto& r) {
         r.mutable_options()->set_tracks_smoothed_by(v1::SMOOTHER_FORWARD_FILTER);
         r.mutable_options()->set_process_noise_m2_per_s3(-1.0);
       },
       "options.process_noise_m2_per_s3: must be >= 0, got -1"},
      {"NaN process noise",
       [](auto& r) {
         r.mutable_options()->set_tracks_smoothed_by(v1::SMOOTHER_RTS);
         r.mutable_options()->set_process_noise_m2_per_s3(kNaN);
       },
       "options.process_noise_m2_per_s3: must be finite, got nan"},
      {"process noise without a smoother",
       [](auto& r) { r.mutable_options()->set_process_noise_m2_per_s3(1e-4); },
       "options.process_noise_m2_per_s3: is the declared smoother's q; set it only with "
       "options.tracks_smoothed_by"},
  };
  for (const FitCase& c : cases) {
    v1::FitRequest request = ValidFitRequest();
    c.mutate(request);
    const auto response = Fit(request);
    ASSERT_FALSE(response.ok()) << c.name << ": accepted";
    EXPECT_EQ(response.error().code, ErrorCode::kInvalidArgument) << c.name;
    EXPECT_EQ(response.error().message.rfind(c.expected, 0), 0u)
        << c.name << ": got \"" << response.error().message << "\", expected it to start with \""
        << c.expected << "\"";
    EXPECT_EQ(response.error().message.find('\n'), std::string::npos) << c.name;
    const auto validated = ValidateFitRequest(request);
    ASSERT_TRUE(validated.has_value()) << c.name;
    EXPECT_EQ(validated->message, response.error().message) << c.name;
  }
}

TEST(ApiValidation, FitLimitsGiveResourceExhausted) {
  Limits limits;
  limits.max_fit_samples = 14;  // the request has 15
  auto response = Fit(ValidFitRequest(), limits);
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.error().code, ErrorCode::kResourceExhausted);
  EXPECT_EQ(response.error().message, "tracks: 15 samples in total, over the limit of 14");

  v1::FitRequest request = ValidFitRequest();
  request.mutable_options()->set_max_evaluations(Limits().max_fit_evaluations + 1);
  response = Fit(request);
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.error().code, ErrorCode::kResourceExhausted);
  EXPECT_EQ(response.error().message.rfind("options.max_evaluations: ", 0), 0u)
      << response.error().message;
}

TEST(ApiValidation, CoreFailuresKeepTheirCode) {
  // Well-formed but all samples on one line of sight: core refuses the degenerate geometry.
  v1::FitRequest request;
  v1::Track* t = request.add_tracks();
  for (int k = 0; k < 5; ++k) {
    t->add_time_s(k);
    t->add_range_m(1000.0 * (k + 1));
    t->add_sin_phi_b(0.0);
    t->add_sin_phi_h(0.0);
    t->add_ref_north_m(1000.0 * (k + 1));
    t->add_ref_up_m(0.0);
    t->add_ref_east_m(0.0);
  }
  const auto response = Fit(request);
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.error().code, ErrorCode::kFailedPrecondition) << response.error().message;
}

struct SimulateCase {
  std::string name;
  std::function<void(v1::SimulateRequest&)> mutate;
  std::string expected;
  ErrorCode code = ErrorCode::kInvalidArgument;
};

void AddTargets(v1::SimulateRequest& r, int count) {
  r.set_random_targets(0);
  for (int i = 0; i < count; ++i) {
    auto* t = r.add_targets();
    t->mutable_position_m()->set_north(40e3);
    t->mutable_position_m()->set_up(5e3);
    t->mutable_position_m()->set_east(20e3 + 1e3 * i);
    t->mutable_velocity_mps()->set_north(-150.0);
  }
}

// What binary protobuf parses on but keeps aside: a field number the schema lacks, or a known one
// with another wire type. JSON refuses an unknown field; validation refuses these, naming them.
TEST(ApiValidation, FieldsThatBinaryProtobufKeptAsideAreRefusedNamingThem) {
  using google::protobuf::Message;
  const auto unknown = [](Message* m) { return m->GetReflection()->MutableUnknownFields(m); };
  const auto refusal = [](const std::optional<Error>& error) {
    if (!error) return std::string("(accepted)");
    EXPECT_EQ(error->code, ErrorCode::kInvalidArgument) << error->message;
    return error->message;
  };

  v1::FitRequest fit = ValidFitRequest();
  unknown(&fit)->AddVarint(99, 5);
  EXPECT_EQ(refusal(ValidateFitRequest(fit)),
            "#99: unknown field (binary protobuf, wire type varint)");

  fit = ValidFitRequest();
  unknown(fit.mutable_tracks(1))->AddVarint(2, 1);  // time_s: repeated double
  EXPECT_EQ(refusal(ValidateFitRequest(fit)),
            "tracks[1].time_s: wire type varint does not match the field's type (double)");

  fit = ValidFitRequest();
  unknown(fit.mutable_options()->mutable_noise())->AddFixed32(40, 0);
  EXPECT_EQ(refusal(ValidateFitRequest(fit)),
            "options.noise.#40: unknown field (binary protobuf, wire type fixed32)");

  v1::SimulateRequest simulate = SmallSimulateRequest();
  AddTargets(simulate, 2);
  unknown(simulate.mutable_targets(1)->mutable_position_m())->AddLengthDelimited(1, "x");
  EXPECT_EQ(refusal(ValidateSimulateRequest(simulate)),
            "targets[1].position_m.north: wire type length-delimited does not match the "
            "field's type (double)");

  // From the wire: field 1 (nominal, a message) sent as a varint.
  v1::FitRequest parsed;
  ASSERT_TRUE(
      parsed.ParseFromString(std::string("\x08\x05", 2) + ValidFitRequest().SerializeAsString()));
  EXPECT_EQ(refusal(ValidateFitRequest(parsed)),
            "nominal: wire type varint does not match the field's type (message)");
}

TEST(ApiValidation, EachSimulateRuleNamesTheField) {
  const std::vector<SimulateCase> cases = {
      {"nominal NaN", [](auto& r) { r.mutable_nominal()->set_tau_rad(kNaN); },
       "nominal.tau_rad: must be finite"},
      {"true bias infinite", [](auto& r) { r.mutable_true_bias()->set_epsilon_rad(kInf); },
       "true_bias.epsilon_rad: must be finite"},
      {"target velocity NaN",
       [](auto& r) {
         AddTargets(r, 2);
         r.mutable_targets(1)->mutable_velocity_mps()->set_up(kNaN);
       },
       "targets[1].velocity_mps.up: must be finite"},
      {"target position infinite",
       [](auto& r) {
         AddTargets(r, 1);
         r.mutable_targets(0)->mutable_position_m()->set_east(kInf);
       },
       "targets[0].position_m.east: must be finite"},
      {"targets and random_targets",
       [](auto& r) {
         AddTargets(r, 2);
         r.set_random_targets(3);
       },
       "random_targets: must be 0"},
      {"negative duration", [](auto& r) { r.set_duration_s(-1.0); }, "duration_s: must be >= 0"},
      {"NaN duration", [](auto& r) { r.set_duration_s(kNaN); }, "duration_s: must be finite"},
      {"negative rate", [](auto& r) { r.set_rate_hz(-10.0); }, "rate_hz: must be >= 0"},
      {"too short",
       [](auto& r) {
         r.set_duration_s(0.1);
         r.clear_report_times_s();
       },
       "duration_s: 0.1 s at 10 Hz gives 1 samples per target"},
      {"zero range noise", [](auto& r) { r.mutable_noise()->set_sigma_range_m(0.0); },
       "noise.sigma_range_m: must be > 0"},
      {"negative sine noise", [](auto& r) { r.mutable_noise()->set_sigma_sin_phi_h(-0.002); },
       "noise.sigma_sin_phi_h: must be > 0"},
      {"NaN sine noise", [](auto& r) { r.mutable_noise()->set_sigma_sin_phi_b(kNaN); },
       "noise.sigma_sin_phi_b: must be finite"},
      {"report time zero", [](auto& r) { r.set_report_times_s(0, 0.0); },
       "report_times_s[0]: must be > 0"},
      {"report time after the end", [](auto& r) { r.add_report_times_s(10.5); },
       "report_times_s[2]: 10.5 is after the end of the simulation (duration_s 10)"},
      {"report time after the default end",
       [](auto& r) {
         r.clear_duration_s();
         r.clear_report_times_s();
         r.add_report_times_s(101.0);
       },
       "report_times_s[0]: 101 is after the end of the simulation (duration_s 100)"},
      {"report times unsorted", [](auto& r) { r.set_report_times_s(1, 4.0); },
       "report_times_s[1]: 4 is not after report_times_s[0] = 5"},
      {"report times repeated", [](auto& r) { r.set_report_times_s(1, 5.0); },
       "report_times_s[1]: 5 is not after"},
      {"report time NaN", [](auto& r) { r.set_report_times_s(1, kNaN); },
       "report_times_s[1]: must be finite"},
      {"unknown fit solver",
       [](auto& r) { r.mutable_fit()->set_solver(static_cast<v1::Solver>(5)); },
       "fit.solver: unknown value 5"},
      {"negative fit tolerance", [](auto& r) { r.mutable_fit()->set_x_tolerance_rad(-1.0); },
       "fit.x_tolerance_rad: must be >= 0"},
      {"unknown fit input",
       [](auto& r) { r.mutable_fit()->set_input(static_cast<v1::TrackInput>(4)); },
       "fit.input: unknown value 4"},
      {"unknown smoother", [](auto& r) { r.set_smoother(static_cast<v1::Smoother>(3)); },
       "smoother: unknown value 3"},
      {"fit declares a smoother",
       [](auto& r) { r.mutable_fit()->set_tracks_smoothed_by(v1::SMOOTHER_RTS); },
       "fit.tracks_smoothed_by: Simulate smooths its tracks itself (smoother); leave it unset"},
      {"fit gives a process noise",
       [](auto& r) { r.mutable_fit()->set_process_noise_m2_per_s3(1e-4); },
       "fit.process_noise_m2_per_s3: Simulate's tracker q is process_noise_m2_per_s3; leave it "
       "unset"},
      // Extended model: the injected truth and the fit's new options.
      {"epsilon_a bias NaN", [](auto& r) { r.set_true_bias_epsilon_a_rad(kNaN); },
       "true_bias_epsilon_a_rad: must be finite"},
      {"range bias infinite", [](auto& r) { r.set_true_range_bias_m(-kInf); },
       "true_range_bias_m: must be finite"},
      {"range gain -1", [](auto& r) { r.set_true_range_gain(-1.0); },
       "true_range_gain: must be > -1 (the range reads (1 + k) R + dR), got -1"},
      {"range gain NaN", [](auto& r) { r.set_true_range_gain(kNaN); },
       "true_range_gain: must be finite"},
      {"time bias NaN", [](auto& r) { r.set_true_time_bias_s(kNaN); },
       "true_time_bias_s: must be finite"},
      {"site offset infinite", [](auto& r) { r.mutable_true_site_offset_m()->set_up(kInf); },
       "true_site_offset_m.up: must be finite"},
      {"outlier fraction 1", [](auto& r) { r.set_outlier_fraction(1.0); },
       "outlier_fraction: must lie in [0, 1), got 1"},
      {"outlier fraction negative", [](auto& r) { r.set_outlier_fraction(-0.05); },
       "outlier_fraction: must lie in [0, 1), got -0.05"},
      {"outlier fraction NaN", [](auto& r) { r.set_outlier_fraction(kNaN); },
       "outlier_fraction: must be finite"},
      {"outlier scale negative", [](auto& r) { r.set_outlier_scale_m(-3e3); },
       "outlier_scale_m: must be >= 0, got -3000"},
      {"repeated fit parameter",
       [](auto& r) {
         r.mutable_fit()->add_parameters(v1::SITE_UP);
         r.mutable_fit()->add_parameters(v1::SITE_UP);
       },
       "fit.parameters[1]: SITE_UP repeated (first at fit.parameters[0])"},
      {"fit robust loss with an infinite scale",
       [](auto& r) {
         r.mutable_fit()->set_loss(v1::HUBER);
         r.mutable_fit()->set_loss_scale(-kInf);
       },
       "fit.loss_scale: must be finite"},
      {"fit noise sigma zero",
       [](auto& r) {
         r.mutable_fit()->mutable_noise()->set_sigma_range_m(50.0);
         r.mutable_fit()->mutable_noise()->set_sigma_sin_phi_b(0.002);
       },
       "fit.noise.sigma_sin_phi_h: must be > 0, got 0"},
      {"negative process noise", [](auto& r) { r.set_process_noise_m2_per_s3(-1.0); },
       "process_noise_m2_per_s3: must be >= 0"},
      // Limits: well-formed but too much work or memory for one request.
      {"too many runs", [](auto& r) { r.set_monte_carlo_runs(100'001); },
       "monte_carlo_runs: 100001 is over the limit of 100000", ErrorCode::kResourceExhausted},
      {"too many random targets", [](auto& r) { r.set_random_targets(101); },
       "random_targets: 101 is over the limit of 100", ErrorCode::kResourceExhausted},
      {"too many targets", [](auto& r) { AddTargets(r, 101); },
       "targets: 101 targets, over the limit of 100", ErrorCode::kResourceExhausted},
      {"too many samples per target", [](auto& r) { r.set_duration_s(100'001.0); },
       "duration_s: 100001 s at 10 Hz gives 1000010 samples per target",
       ErrorCode::kResourceExhausted},
      {"too many samples per run", [](auto& r) { r.set_duration_s(60'000.0); },
       "duration_s: 600000 samples per target for 4 targets gives 2400000 samples per run",
       ErrorCode::kResourceExhausted},
      {"too many report times",
       [](auto& r) {
         r.clear_report_times_s();
         for (int i = 1; i <= 10'001; ++i) r.add_report_times_s(i * 1e-3);
       },
       "report_times_s: 10001 entries, over the limit of 10000", ErrorCode::kResourceExhausted},
      {"too many evaluations", [](auto& r) { r.mutable_fit()->set_max_evaluations(20'000'000); },
       "fit.max_evaluations: 20000000 is over the limit", ErrorCode::kResourceExhausted},
  };
  for (const SimulateCase& c : cases) {
    v1::SimulateRequest request = SmallSimulateRequest();
    c.mutate(request);
    const auto response = Simulate(request);
    ASSERT_FALSE(response.ok()) << c.name << ": accepted";
    EXPECT_EQ(response.error().code, c.code) << c.name << ": " << response.error().message;
    EXPECT_EQ(response.error().message.rfind(c.expected, 0), 0u)
        << c.name << ": got \"" << response.error().message << "\", expected it to start with \""
        << c.expected << "\"";
  }
}

// One Limits bound set just under what the request asks: refused with the field, the request's
// figure and the bound; the same request with the bound raised to that figure passes.
struct LimitCase {
  std::string name;
  v1::SimulateRequest request;
  std::function<void(Limits&, std::int64_t bound)> set_bound;
  std::int64_t asked;  // what the request asks for
  std::string expected;
};

// max_fit_samples is covered by FitLimitsGiveResourceExhausted; the others here, each with a bound
// other than its default so that the test fails if the default were checked instead.
TEST(ApiValidation, EachLimitsBoundRefusesNamingTheFieldAndTheFigure) {
  v1::FitRequest fit_request = ValidFitRequest();
  fit_request.mutable_options()->set_max_evaluations(7);
  {
    Limits limits;
    limits.max_fit_evaluations = 6;
    const auto response = Fit(fit_request, limits);
    ASSERT_FALSE(response.ok());
    EXPECT_EQ(response.error().code, ErrorCode::kResourceExhausted);
    EXPECT_EQ(response.error().message, "options.max_evaluations: 7 is over the limit of 6");
    limits.max_fit_evaluations = 7;
    EXPECT_FALSE(ValidateFitRequest(fit_request, limits).has_value());
  }

  // SmallSimulateRequest: 3 runs, 4 random targets, 10 s at 10 Hz, 2 report times.
  v1::SimulateRequest request = SmallSimulateRequest();
  request.mutable_fit()->set_max_evaluations(7);
  v1::SimulateRequest explicit_targets = request;
  AddTargets(explicit_targets, 4);
  const auto set_targets = [](Limits& l, std::int64_t b) {
    l.max_simulate_targets = static_cast<std::uint32_t>(b);
  };
  const std::vector<LimitCase> cases = {
      {"max_simulate_runs", request,
       [](Limits& l, std::int64_t b) { l.max_simulate_runs = static_cast<std::uint32_t>(b); }, 3,
       "monte_carlo_runs: 3 is over the limit of 2"},
      {"max_simulate_targets, random", request, set_targets, 4,
       "random_targets: 4 is over the limit of 3"},
      {"max_simulate_targets, explicit", explicit_targets, set_targets, 4,
       "targets: 4 targets, over the limit of 3"},
      {"max_samples_per_target", request,
       [](Limits& l, std::int64_t b) { l.max_samples_per_target = b; }, 100,
       "duration_s: 10 s at 10 Hz gives 100 samples per target, over the limit of 99"},
      {"max_samples_per_run", request, [](Limits& l, std::int64_t b) { l.max_samples_per_run = b; },
       400,
       "duration_s: 100 samples per target for 4 targets gives 400 samples per run, over the "
       "limit of 399"},
      {"max_report_times", request, [](Limits& l, std::int64_t b) { l.max_report_times = b; }, 2,
       "report_times_s: 2 entries, over the limit of 1"},
      {"max_fit_evaluations", request,
       [](Limits& l, std::int64_t b) { l.max_fit_evaluations = static_cast<std::uint32_t>(b); }, 7,
       "fit.max_evaluations: 7 is over the limit of 6"},
  };
  for (const LimitCase& c : cases) {
    Limits limits;
    c.set_bound(limits, c.asked - 1);
    const auto response = Simulate(c.request, {}, limits);
    ASSERT_FALSE(response.ok()) << c.name << ": accepted";
    EXPECT_EQ(response.error().code, ErrorCode::kResourceExhausted) << c.name;
    EXPECT_EQ(response.error().message, c.expected) << c.name;
    c.set_bound(limits, c.asked);
    EXPECT_FALSE(ValidateSimulateRequest(c.request, limits).has_value())
        << c.name << " at the bound";
  }
}

void ExpectSameBias(const v1::Bias& proto, const core::AngleBias& core, const std::string& what) {
  EXPECT_EQ(proto.epsilon_rad(), core[0]) << what;
  EXPECT_EQ(proto.tau_rad(), core[1]) << what;
  EXPECT_EQ(proto.beta_a_rad(), core[2]) << what;
}

void ExpectSameFractions(const v1::AngleFractions& proto, const core::AngleBias& core,
                         const std::string& what) {
  EXPECT_EQ(proto.epsilon(), core[0]) << what;
  EXPECT_EQ(proto.tau(), core[1]) << what;
  EXPECT_EQ(proto.beta_a(), core[2]) << what;
}

// The method by name, and the stddev where there is one: none is no bias_stddev, not zeros.
void ExpectSameUncertainty(const v1::FitResponse& r, const core::FitSummary& s) {
  const bool none = s.uncertainty == core::UncertaintyMethod::kNone;
  EXPECT_EQ(v1::UncertaintyMethod_Name(r.uncertainty()),
            none ? "UNCERTAINTY_NONE" : core::UncertaintyMethodName(s.uncertainty));
  EXPECT_EQ(r.has_bias_stddev(), !none);
  if (!none) ExpectSameBias(r.bias_stddev(), s.bias_stddev(), "bias_stddev");
}

// The API must hand core exactly the request's values and return exactly core's result.
void ExpectFitMatchesCore(const v1::FitRequest& request, const core::FitOptions& core_options) {
  const auto api_result = Fit(request);
  ASSERT_TRUE(api_result.ok()) << api_result.error().message;
  const auto core_result =
      testing::FitWith(kNominal, SyntheticTracks(), core_options, request.include_residuals());
  ASSERT_TRUE(core_result.ok()) << core_result.status().message();
  const v1::FitResponse& r = *api_result;
  const core::FitSummary& s = *core_result;

  ExpectSameBias(r.bias(), s.bias(), "bias");
  ExpectSameUncertainty(r, s);
  EXPECT_EQ(r.corrected().epsilon_rad(), s.corrected.epsilon_rad);
  EXPECT_EQ(r.corrected().tau_rad(), s.corrected.tau_rad);
  EXPECT_EQ(r.corrected().beta_a_rad(), s.corrected.beta_a_rad);
  EXPECT_EQ(r.corrected().epsilon_a_rad(), s.corrected.epsilon_a_rad);
  EXPECT_EQ(r.rms_before_m(), s.rms_before_m);
  EXPECT_EQ(r.rms_after_m(), s.rms_after_m);
  EXPECT_EQ(static_cast<std::int64_t>(r.samples()), s.samples);
  EXPECT_EQ(r.evaluations(), static_cast<std::uint32_t>(s.evaluations));
  EXPECT_EQ(r.termination(), core::TerminationName(s.termination));
  EXPECT_EQ(r.message(), s.message);
  EXPECT_EQ(r.condition_number(), s.condition_number);
  EXPECT_EQ(r.objective_m2(), s.cost_after);
  ASSERT_EQ(r.tracks_size(), static_cast<int>(s.tracks.size()));
  for (int i = 0; i < r.tracks_size(); ++i) {
    const auto& rt = r.tracks(i);
    const auto& st = s.tracks[i];
    EXPECT_EQ(rt.target_id(), st.target_id);
    EXPECT_EQ(static_cast<std::int64_t>(rt.samples()), st.samples);
    EXPECT_EQ(rt.rms_before_m(), st.rms_before_m);
    EXPECT_EQ(rt.rms_after_m(), st.rms_after_m);
    ASSERT_EQ(rt.residual_north_m_size(), static_cast<int>(st.residual_m.size()));
    ASSERT_EQ(rt.residual_up_m_size(), static_cast<int>(st.residual_m.size()));
    ASSERT_EQ(rt.residual_east_m_size(), static_cast<int>(st.residual_m.size()));
    for (std::size_t k = 0; k < st.residual_m.size(); ++k) {
      EXPECT_EQ(rt.residual_north_m(k), st.residual_m[k][0]);
      EXPECT_EQ(rt.residual_up_m(k), st.residual_m[k][1]);
      EXPECT_EQ(rt.residual_east_m(k), st.residual_m[k][2]);
    }
  }
}

TEST(ApiConversion, FitWithDefaultOptionsMatchesCore) {
  v1::FitRequest request = ValidFitRequest();
  request.set_include_residuals(true);
  core::FitOptions expected;
  expected.samples = core::SampleOrigin::kUnknownSmoother;  // input SMOOTHED, by what not said
  ExpectFitMatchesCore(request, expected);
  const auto response = Fit(request);
  ASSERT_TRUE(response.ok());
  EXPECT_EQ(response->tracks(2).target_id(), "target-2");
  EXPECT_EQ(response->tracks(0).residual_north_m_size(), 5);
  EXPECT_LT(std::abs(response->bias().beta_a_rad() - kTrueBias[2]) * core::kArcsecPerRad,
            kNoiselessTol_arcsec);
}

TEST(ApiConversion, FitOptionsReachCore) {
  v1::FitRequest request = ValidFitRequest();
  request.mutable_options()->set_initial_step_rad(2e-3);
  request.mutable_options()->set_x_tolerance_rad(1e-9);
  request.mutable_options()->set_max_evaluations(25);
  core::FitOptions expected;
  expected.samples = core::SampleOrigin::kUnknownSmoother;
  expected.paper_initial_step_rad = 2e-3;
  expected.paper_x_tolerance_rad = 1e-9;
  expected.paper_max_evaluations = 25;
  ExpectFitMatchesCore(request, expected);
  const auto response = Fit(request);
  ASSERT_TRUE(response.ok());
  EXPECT_LE(response->evaluations(), 25u);
  EXPECT_EQ(response->tracks(0).residual_north_m_size(), 0);  // only with include_residuals

  request.mutable_options()->set_solver(v1::CLOSED_FORM);
  expected.solver = core::Solver::kClosedForm;
  ExpectFitMatchesCore(request, expected);
}

// The request's angles and duration as core takes them; the rest is set by each test.
core::Scenario ScenarioOf(const v1::SimulateRequest& r) {
  core::Scenario s;
  s.nominal = {r.nominal().epsilon_rad(), r.nominal().tau_rad(), r.nominal().beta_a_rad(),
               r.nominal().epsilon_a_rad()};
  s.true_bias = {r.true_bias().epsilon_rad(), r.true_bias().tau_rad(), r.true_bias().beta_a_rad()};
  s.duration_s = r.duration_s();
  return s;
}

// --- Extended model ------------------------------------------------------------------------

const core::MeasurementNoise kPaperNoise;  // 50 m, 0.002, 0.002

// Raw noisy plots of 4 targets over 20 s (800 samples) from a sensor with a range bias and gain
// and, if asked, 5% outlier references and one track whose references are of another target.
std::vector<core::FitTrack> ExtendedTracks(bool outliers, std::vector<int>* outlier_samples_t1) {
  core::Scenario s;
  s.nominal = kNominal;
  s.true_bias = kTrueBias;
  s.sensor_bias.range_bias_m = 40.0;
  s.sensor_bias.range_gain = 300e-6;
  s.duration_s = 20.0;
  s.noise = kPaperNoise;
  s.targets = core::DrawTargets(4, s.nominal, s.duration_s, 1);
  if (outliers) s.outliers = {.fraction = 0.05, .scale_m = 5e3};
  core::Rng noise(5), outlier_rng(6);
  const auto series = core::SimulateMeasurements(s, &noise, &outlier_rng);
  EXPECT_TRUE(series.ok()) << series.status().message();
  std::vector<core::FitTrack> tracks;
  for (std::size_t i = 0; i < series->size(); ++i) {
    const core::TargetSeries& t = (*series)[i];
    std::string id = std::to_string(i + 1);
    id.insert(0, 1, 'T');  // not "T" + ...: GCC 12 -Wrestrict false positive
    tracks.push_back({id, t.time_s, t.measured, t.reference_m});
  }
  if (outliers) {
    // T3 is associated with the wrong reference: another target's, 8 km away.
    for (core::Vec3& r : tracks[2].reference_m) r += core::Vec3(6e3, 0.0, 5.3e3);
    if (outlier_samples_t1 != nullptr) *outlier_samples_t1 = (*series)[0].outlier_samples;
  }
  return tracks;
}

v1::FitRequest ExtendedRequest(const std::vector<core::FitTrack>& tracks) {
  v1::FitRequest r = ToRequest(tracks);
  v1::FitOptions* o = r.mutable_options();
  for (const auto p : {v1::RANGE_GAIN, v1::EPSILON, v1::RANGE_BIAS, v1::TAU, v1::BETA_A}) {
    o->add_parameters(p);  // any order; the response lists them in Parameter order
  }
  o->set_solver(v1::LEVENBERG_MARQUARDT);
  o->set_input(v1::RAW);  // raw plots: maximum likelihood, with the Fisher information's stddev
  o->mutable_noise()->set_sigma_range_m(kPaperNoise.sigma_range_m);
  o->mutable_noise()->set_sigma_sin_phi_b(kPaperNoise.sigma_sin_phi_b);
  o->mutable_noise()->set_sigma_sin_phi_h(kPaperNoise.sigma_sin_phi_h);
  return r;
}

core::FitOptions CoreOptionsOf(const v1::FitRequest& r) {
  core::FitOptions o;
  for (const int p : r.options().parameters()) o.parameters.push_back(core::Parameter(p - 1));
  o.solver = core::Solver::kLevenbergMarquardt;
  o.loss = r.options().loss() == v1::CAUCHY  ? core::Loss::kCauchy
           : r.options().loss() == v1::HUBER ? core::Loss::kHuber
                                             : core::Loss::kSquared;
  o.loss_scale = r.options().loss_scale();
  o.noise = kPaperNoise;
  o.include_residuals = r.include_residuals();
  return o;
}

TEST(ApiExtended, FitMatchesCore) {
  const std::vector<core::FitTrack> tracks = ExtendedTracks(false, nullptr);
  v1::FitRequest request = ExtendedRequest(tracks);
  const auto response = Fit(request);
  ASSERT_TRUE(response.ok()) << response.error().message;
  const auto core_result = core::Fit(kNominal, tracks, CoreOptionsOf(request));
  ASSERT_TRUE(core_result.ok()) << core_result.status().message();
  const core::FitSummary& s = *core_result;

  const v1::Parameter order[] = {v1::EPSILON, v1::TAU, v1::BETA_A, v1::RANGE_BIAS, v1::RANGE_GAIN};
  ASSERT_EQ(response->estimates_size(), 5);
  for (int i = 0; i < 5; ++i) {
    const v1::Estimate& e = response->estimates(i);
    EXPECT_EQ(e.parameter(), order[i]) << i;
    EXPECT_EQ(e.value(), s.value[order[i] - 1]) << i;  // core indices from 0
    EXPECT_EQ(e.stddev(), s.stddev[order[i] - 1]) << i;
    EXPECT_GT(e.stddev(), 0.0) << i;
  }
  ASSERT_EQ(response->correlation_size(), 25);
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) EXPECT_EQ(response->correlation(5 * i + j), s.correlation(i, j));
    EXPECT_EQ(response->correlation(6 * i), 1.0);
  }
  // Range bias and gain are strongly (anti-)correlated over 35-75 km.
  EXPECT_LT(response->correlation(5 * 3 + 4), -0.5);
  ASSERT_EQ(response->warnings_size(), static_cast<int>(s.warnings.size()));
  EXPECT_EQ(response->bias().epsilon_rad(), s.value[0]);
  EXPECT_EQ(response->bias_stddev().beta_a_rad(), s.stddev[2]);
  EXPECT_EQ(response->uncertainty(), v1::FISHER_INFORMATION);
  EXPECT_EQ(response->corrected().beta_a_rad(), s.corrected.beta_a_rad);
  EXPECT_EQ(response->samples(), 800u);
  EXPECT_EQ(response->termination(), core::TerminationName(s.termination));
  EXPECT_EQ(response->message(), s.message);
  EXPECT_EQ(response->condition_number(), s.condition_number);
  EXPECT_EQ(response->rms_normalised_after(), s.rms_normalised_after);
  EXPECT_NEAR(response->rms_normalised_after(), 1.0, 0.1);  // the noise model is the truth's
  EXPECT_EQ(response->objective_m2(), 0.0);                 // measurement space has no J in m^2
  EXPECT_EQ(response->outliers_size(), 0);                  // the squared loss flags nothing
  ASSERT_EQ(response->tracks_size(), 4);
  EXPECT_EQ(response->tracks(1).target_id(), "T2");
  // The injected truth, within 5 standard deviations.
  EXPECT_NEAR(response->estimates(3).value(), 40.0, 5.0 * response->estimates(3).stddev());
  EXPECT_NEAR(response->estimates(4).value(), 300e-6, 5.0 * response->estimates(4).stddev());
}

TEST(ApiExtended, DefaultRequestHasExactlyThePaperFields) {
  const auto response = Fit(ValidFitRequest());
  ASSERT_TRUE(response.ok());
  EXPECT_EQ(response->estimates_size(), 0);
  EXPECT_EQ(response->correlation_size(), 0);
  // Smoothed tracks (the default input) made by an undeclared smoother: no stddev, and why.
  EXPECT_FALSE(response->has_bias_stddev());
  EXPECT_EQ(response->uncertainty(), v1::UNCERTAINTY_NONE);
  ASSERT_EQ(response->warnings_size(), 1);
  EXPECT_EQ(response->warnings(0), kWarningSmootherUnknown);
  EXPECT_EQ(response->outliers_size(), 0);
  EXPECT_EQ(response->flagged_tracks_size(), 0);
  EXPECT_EQ(response->loss_scale(), 0.0);
  EXPECT_EQ(response->rms_normalised_after(), 0.0);

  // Naming the paper's three angles takes the extended path, which gives the paper's fit exactly.
  v1::FitRequest named = ValidFitRequest();
  for (const auto p : {v1::EPSILON, v1::TAU, v1::BETA_A})
    named.mutable_options()->add_parameters(p);
  const auto extended = Fit(named);
  ASSERT_TRUE(extended.ok()) << extended.error().message;
  EXPECT_EQ(extended->bias().SerializeAsString(), response->bias().SerializeAsString());
  ASSERT_EQ(extended->estimates_size(), 3);
  EXPECT_EQ(extended->estimates(2).value(), response->bias().beta_a_rad());
  EXPECT_EQ(extended->correlation_size(), 9);
}

TEST(ApiExtended, OutliersAndWrongTracksAreNamed) {
  std::vector<int> injected_t1;
  const std::vector<core::FitTrack> tracks = ExtendedTracks(true, &injected_t1);
  ASSERT_FALSE(injected_t1.empty());
  v1::FitRequest request = ExtendedRequest(tracks);
  request.mutable_options()->set_loss(v1::CAUCHY);  // scale picked from the data
  const auto response = Fit(request);
  ASSERT_TRUE(response.ok()) << response.error().message;
  EXPECT_GT(response->loss_scale(), 0.0);

  ASSERT_EQ(response->flagged_tracks_size(), 1);
  EXPECT_EQ(response->flagged_tracks(0).target_id(), "T3");
  EXPECT_GT(response->flagged_tracks(0).outlier_fraction(), 0.5);

  std::vector<int> found_t1;
  for (const v1::Outlier& o : response->outliers()) {
    const auto& track = tracks[o.target_id()[1] - '1'];
    ASSERT_EQ(track.target_id, o.target_id());
    ASSERT_LT(o.sample(), track.time_s.size());
    EXPECT_EQ(o.time_s(), track.time_s[o.sample()]);
    EXPECT_LT(o.weight(), 0.5);
    if (o.target_id() == "T1") found_t1.push_back(static_cast<int>(o.sample()));
  }
  // Every injected outlier of T1 is reported (5 km is 50 sigma), and not many clean samples.
  for (const int k : injected_t1) {
    EXPECT_NE(std::find(found_t1.begin(), found_t1.end(), k), found_t1.end()) << "sample " << k;
  }
  EXPECT_LE(found_t1.size(), injected_t1.size() + 2);
  // The wrong track does not drag the estimate: the range bias within 5 standard deviations.
  EXPECT_NEAR(response->estimates(3).value(), 40.0, 5.0 * response->estimates(3).stddev());
}

TEST(ApiExtended, SimulateReportsEveryEstimatedParameter) {
  v1::SimulateRequest request = SmallSimulateRequest();
  request.set_include_tracks(false);
  request.set_true_range_bias_m(40.0);
  request.mutable_fit()->set_input(v1::RAW);
  request.mutable_fit()->set_solver(v1::LEVENBERG_MARQUARDT);
  for (const auto p : {v1::TAU, v1::BETA_A, v1::EPSILON, v1::RANGE_BIAS}) {
    request.mutable_fit()->add_parameters(p);
  }
  *request.mutable_fit()->mutable_noise() = request.noise();
  const auto response = Simulate(request);
  ASSERT_TRUE(response.ok()) << response.error().message;

  core::Scenario scenario = ScenarioOf(request);
  scenario.sensor_bias.range_bias_m = 40.0;
  scenario.targets = core::DrawTargets(4, scenario.nominal, 10.0, 1);
  core::MonteCarloOptions options;
  options.runs = 3;
  options.report_times_s = {5.0, 10.0};
  options.source = core::TrackSource::kRaw;
  core::FitOptions fit;
  fit.parameters = {core::Parameter::kTau, core::Parameter::kBetaA, core::Parameter::kEpsilon,
                    core::Parameter::kRangeBias};
  fit.solver = core::Solver::kLevenbergMarquardt;
  fit.noise = kPaperNoise;
  options.fit = fit;
  const auto expected = core::RunMonteCarlo(scenario, options);
  ASSERT_TRUE(expected.ok()) << expected.status().message();

  ASSERT_EQ(response->rms_vs_time_size(), 2);
  for (int r = 0; r < 2; ++r) {
    const v1::RmsPoint& got = response->rms_vs_time(r);
    const core::RmsPoint& want = expected->rms_vs_time[r];
    ExpectSameBias(got.rms_error(), want.rms_error, "rms_error");
    ExpectSameBias(got.crlb_stddev(), want.crlb_stddev, "crlb_stddev");
    ASSERT_EQ(got.parameters_size(), 4);
    const v1::Parameter order[] = {v1::EPSILON, v1::TAU, v1::BETA_A, v1::RANGE_BIAS};
    for (int i = 0; i < 4; ++i) {
      const v1::ParameterStatistics& p = got.parameters(i);
      EXPECT_EQ(p.parameter(), order[i]);
      EXPECT_EQ(p.rms_error(), want.parameters[i].rms_error);
      EXPECT_EQ(p.mean_error(), want.parameters[i].mean_error);
      EXPECT_EQ(p.crlb_stddev(), want.parameters[i].crlb_stddev);
      EXPECT_EQ(p.efficiency(), p.crlb_stddev() / p.rms_error());
      EXPECT_EQ(p.mean_reported_stddev(), want.parameters[i].mean_reported_stddev);
      EXPECT_GT(p.mean_reported_stddev(), 0.0);  // raw plots, maximum likelihood: Fisher
      EXPECT_EQ(p.coverage_1sigma(), want.parameters[i].coverage_1sigma);
      EXPECT_EQ(p.coverage_2sigma(), want.parameters[i].coverage_2sigma);
    }
    EXPECT_EQ(got.parameters(1).rms_error(), got.rms_error().tau_rad());
    ExpectSameBias(got.mean_reported_stddev(), want.mean_reported_stddev, "mean_reported_stddev");
    ExpectSameFractions(got.coverage_2sigma(), want.coverage_2sigma, "coverage_2sigma");
  }
  // The paper's request has no per-parameter statistics.
  const auto paper = Simulate(SmallSimulateRequest());
  ASSERT_TRUE(paper.ok());
  EXPECT_EQ(paper->rms_vs_time(0).parameters_size(), 0);
}

TEST(ApiConversion, SimulateMatchesCore) {
  v1::SimulateRequest request = SmallSimulateRequest();
  request.set_seed(7);
  request.set_process_noise_m2_per_s3(0.5);
  std::vector<std::pair<int, int>> progress;
  SimulateControl control;
  control.threads = 2;
  control.progress = [&progress](int done, int total) { progress.emplace_back(done, total); };
  const auto response = Simulate(request, control);
  ASSERT_TRUE(response.ok()) << response.error().message;

  core::Scenario scenario = ScenarioOf(request);
  scenario.rate_hz = 10.0;
  scenario.noise = {50.0, 0.002, 0.002};
  scenario.targets = core::DrawTargets(4, scenario.nominal, 10.0, 7);
  core::MonteCarloOptions options;
  options.runs = 3;
  options.seed = 7;
  options.report_times_s = {5.0, 10.0};
  options.source = core::TrackSource::kFiltered;
  options.tracker.process_noise_m2_per_s3 = 0.5;
  options.threads = 1;
  const auto expected = core::RunMonteCarlo(scenario, options);
  ASSERT_TRUE(expected.ok()) << expected.status().message();

  EXPECT_EQ(response->monte_carlo_runs(), 3u);
  ASSERT_EQ(response->targets_size(), 4);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(response->targets(i).position_m().north(), scenario.targets[i].position_m[0]);
    EXPECT_EQ(response->targets(i).position_m().up(), scenario.targets[i].position_m[1]);
    EXPECT_EQ(response->targets(i).velocity_mps().east(), scenario.targets[i].velocity_mps[2]);
  }
  ASSERT_EQ(response->rms_vs_time_size(), 2);
  for (int p = 0; p < 2; ++p) {
    const auto& got = response->rms_vs_time(p);
    const auto& want = expected->rms_vs_time[p];
    EXPECT_EQ(got.time_s(), want.time_s);
    EXPECT_EQ(static_cast<std::int64_t>(got.samples()), want.samples);
    ExpectSameBias(got.rms_error(), want.rms_error, "rms_error");
    ExpectSameBias(got.mean_error(), want.mean_error, "mean_error");
    ExpectSameBias(got.crlb_stddev(), want.crlb_stddev, "crlb_stddev");
    // The runs declare their forward filter, so each fit reports a propagated stddev.
    ASSERT_TRUE(got.has_mean_reported_stddev());
    ExpectSameBias(got.mean_reported_stddev(), want.mean_reported_stddev, "mean_reported_stddev");
    ExpectSameFractions(got.coverage_1sigma(), want.coverage_1sigma, "coverage_1sigma");
    ExpectSameFractions(got.coverage_2sigma(), want.coverage_2sigma, "coverage_2sigma");
    EXPECT_GT(got.mean_reported_stddev().tau_rad(), 0.0);
  }

  const core::FirstRun& first = expected->first_run;
  ASSERT_EQ(response->tracks_size(), 4);
  const v1::SimulatedTrack& track = response->tracks(1);
  EXPECT_EQ(track.target_id(), "T2");
  ASSERT_EQ(track.time_s_size(), static_cast<int>(first.series[1].time_s.size()));
  EXPECT_EQ(track.true_range_m(7), first.series[1].truth[7].range_m);
  EXPECT_EQ(track.measured_sin_phi_b(7), first.series[1].measured[7].sin_phi_b);
  ASSERT_EQ(track.smoothed_time_s_size(), static_cast<int>(first.estimates[1].time_s.size()));
  EXPECT_EQ(track.smoothed_range_m(3), first.estimates[1].state[3][0]);
  EXPECT_EQ(track.smoothed_sin_phi_h(3), first.estimates[1].state[3][4]);

  // Run 0 as a Fit request: ids T1.., the request's nominal, and Fit accepts it.
  const v1::FitRequest& fit_request = response->fit_request();
  ASSERT_EQ(fit_request.tracks_size(), 4);
  EXPECT_EQ(fit_request.tracks(3).target_id(), "T4");
  EXPECT_EQ(fit_request.nominal().beta_a_rad(), request.nominal().beta_a_rad());
  EXPECT_EQ(fit_request.tracks(0).range_m(0), first.fit_tracks[0].radar[0].range_m);
  EXPECT_EQ(fit_request.tracks(0).ref_east_m(0), first.fit_tracks[0].reference_m[0][2]);
  const auto fit = Fit(fit_request);
  ASSERT_TRUE(fit.ok()) << fit.error().message;
  EXPECT_EQ(fit->samples(), static_cast<std::uint32_t>(expected->rms_vs_time.back().samples));

  ASSERT_FALSE(progress.empty());
  EXPECT_EQ(progress.back(), std::make_pair(3, 3));
}

// --- Uncertainty ---------------------------------------------------------------------------

void SetNoise(const core::MeasurementNoise& n, v1::NoiseModel* out) {
  out->set_sigma_range_m(n.sigma_range_m);
  out->set_sigma_sin_phi_b(n.sigma_sin_phi_b);
  out->set_sigma_sin_phi_h(n.sigma_sin_phi_h);
}

// The paper's fit of the synthetic tracks, declared as made by `smoother` from kPaperNoise.
v1::FitRequest DeclaredRequest(v1::TracksSmoothedBy smoother) {
  v1::FitRequest r = ValidFitRequest();
  r.mutable_options()->set_tracks_smoothed_by(smoother);
  SetNoise(kPaperNoise, r.mutable_options()->mutable_noise());
  return r;
}

TEST(ApiUncertainty, EachInputKindGivesItsMethodAndTheSameBias) {
  struct Kind {
    std::string name;
    std::function<void(v1::FitOptions&)> declare;
    v1::UncertaintyMethod method;
  };
  const std::vector<Kind> kinds = {
      {"smoothed, by what not said", [](auto&) {}, v1::UNCERTAINTY_NONE},
      {"raw plots", [](auto& o) { o.set_input(v1::RAW); }, v1::SANDWICH},
      {"forward filter and its noise",
       [](auto& o) {
         o.set_tracks_smoothed_by(v1::SMOOTHER_FORWARD_FILTER);
         SetNoise(kPaperNoise, o.mutable_noise());
       },
       v1::SMOOTHER_PROPAGATION},
      {"RTS smoother, its noise and q",
       [](auto& o) {
         o.set_tracks_smoothed_by(v1::SMOOTHER_RTS);
         o.set_process_noise_m2_per_s3(1e-2);
         SetNoise(kPaperNoise, o.mutable_noise());
       },
       v1::SMOOTHER_PROPAGATION},
      {"declared smoother without its noise",
       [](auto& o) { o.set_tracks_smoothed_by(v1::SMOOTHER_RTS); }, v1::UNCERTAINTY_NONE},
  };
  const auto baseline = Fit(ValidFitRequest());
  ASSERT_TRUE(baseline.ok()) << baseline.error().message;
  for (const Kind& k : kinds) {
    SCOPED_TRACE(k.name);
    v1::FitRequest request = ValidFitRequest();
    k.declare(*request.mutable_options());
    const auto response = Fit(request);
    ASSERT_TRUE(response.ok()) << response.error().message;
    EXPECT_EQ(response->uncertainty(), k.method);
    // Only the uncertainty depends on how the tracks were made: the fit is the paper's.
    EXPECT_EQ(response->bias().SerializeAsString(), baseline->bias().SerializeAsString());
    EXPECT_EQ(response->estimates_size(), 0);
    const bool reported = k.method != v1::UNCERTAINTY_NONE;
    ASSERT_EQ(response->has_bias_stddev(), reported);
    if (reported) {
      EXPECT_GT(response->bias_stddev().epsilon_rad(), 0.0);
      EXPECT_GT(response->bias_stddev().beta_a_rad(), 0.0);
      EXPECT_EQ(response->warnings_size(), 0);
    } else {
      EXPECT_EQ(response->warnings_size(), 1);
    }
  }
}

TEST(ApiUncertainty, DeclaredSmootherReachesCore) {
  for (const auto& [smoother, origin] :
       {std::pair{v1::SMOOTHER_FORWARD_FILTER, core::SampleOrigin::kForwardFilter},
        std::pair{v1::SMOOTHER_RTS, core::SampleOrigin::kRtsSmoother}}) {
    SCOPED_TRACE(v1::TracksSmoothedBy_Name(smoother));
    v1::FitRequest request = DeclaredRequest(smoother);
    request.mutable_options()->set_process_noise_m2_per_s3(2e-6);
    core::FitOptions expected;
    expected.samples = origin;
    expected.smoother_noise = kPaperNoise;  // not core's noise: the fit stays in position space
    expected.smoother_process_noise_m2_per_s3 = 2e-6;
    ExpectFitMatchesCore(request, expected);
  }
  // Unset q is core's default, the tracker's 1e-6.
  core::FitOptions expected;
  expected.samples = core::SampleOrigin::kRtsSmoother;
  expected.smoother_noise = kPaperNoise;
  ExpectFitMatchesCore(DeclaredRequest(v1::SMOOTHER_RTS), expected);
}

TEST(ApiUncertainty, NoStddevIsNoMessageAndAWarningThatSaysWhatToAdd) {
  // Maximum likelihood on smoothed tracks of an undeclared smoother (the extended report).
  v1::FitRequest ml = ValidFitRequest();
  ml.mutable_options()->set_solver(v1::LEVENBERG_MARQUARDT);
  SetNoise(kPaperNoise, ml.mutable_options()->mutable_noise());
  auto response = Fit(ml);
  ASSERT_TRUE(response.ok()) << response.error().message;
  EXPECT_EQ(response->uncertainty(), v1::UNCERTAINTY_NONE);
  EXPECT_FALSE(response->has_bias_stddev());
  ASSERT_EQ(response->estimates_size(), 3);
  for (const v1::Estimate& e : response->estimates()) EXPECT_EQ(e.stddev(), 0.0);
  ASSERT_GE(response->warnings_size(), 1);
  EXPECT_EQ(response->warnings(0), kWarningSmootherUnknown);

  v1::FitRequest without_noise = ValidFitRequest();
  without_noise.mutable_options()->set_tracks_smoothed_by(v1::SMOOTHER_FORWARD_FILTER);
  response = Fit(without_noise);
  ASSERT_TRUE(response.ok()) << response.error().message;
  EXPECT_FALSE(response->has_bias_stddev());
  ASSERT_EQ(response->warnings_size(), 1);
  EXPECT_EQ(response->warnings(0), kWarningSmootherWithoutNoise);

  // Over JSON: no biasStddev and no uncertainty (its zero, UNCERTAINTY_NONE, is not printed).
  const auto json = PrintJson(*response);
  ASSERT_TRUE(json.ok());
  EXPECT_EQ(json->find("biasStddev"), std::string::npos) << *json;
  EXPECT_EQ(json->find("\"uncertainty\""), std::string::npos) << *json;
}

// Declared in full and still none: the declared filter cannot be rebuilt on a track whose start,
// extrapolated one step back, leaves the biconic domain.
TEST(ApiUncertainty, AStddevThatCannotBeComputedSaysSo) {
  v1::FitRequest request = DeclaredRequest(v1::SMOOTHER_FORWARD_FILTER);
  v1::Track* t = request.mutable_tracks(0);
  for (const auto& [k, sine] : {std::pair{0, 0.705}, std::pair{1, 0.69}}) {
    t->set_sin_phi_b(k, sine);
    t->set_sin_phi_h(k, sine);
  }
  const auto response = Fit(request);
  ASSERT_TRUE(response.ok()) << response.error().message;
  EXPECT_EQ(response->uncertainty(), v1::UNCERTAINTY_NONE);
  EXPECT_FALSE(response->has_bias_stddev());
  ASSERT_EQ(response->warnings_size(), 1);
  EXPECT_EQ(response->warnings(0),
            "bias_stddev: not reported: the uncertainty cannot be computed from these tracks (a "
            "track that starts at the edge of the biconic domain, where the declared smoother "
            "cannot be rebuilt, or no more residuals than estimated parameters)");
}

TEST(ApiUncertainty, DeclaredSmootherNeedsIncreasingStampsNamingTheTrack) {
  v1::FitRequest one_sample = DeclaredRequest(v1::SMOOTHER_FORWARD_FILTER);
  v1::Track* track = one_sample.mutable_tracks(1);
  for (auto* column :
       {track->mutable_time_s(), track->mutable_range_m(), track->mutable_sin_phi_b(),
        track->mutable_sin_phi_h(), track->mutable_ref_north_m(), track->mutable_ref_up_m(),
        track->mutable_ref_east_m()}) {
    column->Truncate(1);
  }
  auto response = Fit(one_sample);
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(response.error().message,
            "tracks[1].time_s: the declared smoother needs a stamp on every sample, >= 2 (1 "
            "stamps, 1 samples)");
  // Without the declaration the same tracks are fitted: one sample is a track for the paper.
  one_sample.mutable_options()->clear_tracks_smoothed_by();
  one_sample.mutable_options()->clear_noise();
  EXPECT_TRUE(Fit(one_sample).ok());

  v1::FitRequest repeated = DeclaredRequest(v1::SMOOTHER_RTS);
  repeated.mutable_tracks(2)->set_time_s(3, repeated.tracks(2).time_s(2));
  response = Fit(repeated);
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(response.error().message,
            "tracks[2].time_s[3]: not after the previous stamp (the declared smoother runs in time "
            "order)");
}

// Simulate's fit_request says how its tracks were made, so that fitting it reports the stddev
// that the Monte Carlo's fits reported on average.
TEST(ApiUncertainty, SimulateFitRequestDeclaresItsSmoother) {
  struct Case {
    std::string name;
    std::function<void(v1::SimulateRequest&)> mutate;
    v1::TracksSmoothedBy smoother;
    double q;
  };
  const std::vector<Case> cases = {
      {"forward filter, the defaults",
       [](auto& r) {
         r.clear_noise();
         r.clear_process_noise_m2_per_s3();
       },
       v1::SMOOTHER_FORWARD_FILTER, 1e-6},
      {"RTS smoother, its q",
       [](auto& r) {
         r.set_smoother(v1::RTS_SMOOTHER);
         r.set_process_noise_m2_per_s3(1e-4);
       },
       v1::SMOOTHER_RTS, 1e-4},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    v1::SimulateRequest request = SmallSimulateRequest();
    request.set_monte_carlo_runs(8);
    request.set_include_tracks(false);
    c.mutate(request);
    const auto simulated = Simulate(request);
    ASSERT_TRUE(simulated.ok()) << simulated.error().message;
    const v1::FitOptions& o = simulated->fit_request().options();
    EXPECT_EQ(o.input(), v1::SMOOTHED);
    EXPECT_EQ(o.tracks_smoothed_by(), c.smoother);
    EXPECT_EQ(o.process_noise_m2_per_s3(), c.q);
    EXPECT_EQ(o.noise().sigma_range_m(), 50.0);  // the scenario's: the request's or the default
    EXPECT_EQ(o.noise().sigma_sin_phi_b(), 0.002);
    EXPECT_EQ(o.noise().sigma_sin_phi_h(), 0.002);

    const auto fit = Fit(simulated->fit_request());
    ASSERT_TRUE(fit.ok()) << fit.error().message;
    EXPECT_EQ(fit->uncertainty(), v1::SMOOTHER_PROPAGATION);
    ASSERT_TRUE(fit->has_bias_stddev());
    // Run 0's stddev beside the mean over the runs at the last report time (the whole
    // duration): the same geometry, so within a factor of 2.
    const v1::RmsPoint& last = simulated->rms_vs_time(simulated->rms_vs_time_size() - 1);
    ASSERT_TRUE(last.has_mean_reported_stddev());
    const auto ratio = [](double got, double mean) { return got / mean; };
    for (const auto& [got, mean] :
         {std::pair{fit->bias_stddev().epsilon_rad(), last.mean_reported_stddev().epsilon_rad()},
          std::pair{fit->bias_stddev().tau_rad(), last.mean_reported_stddev().tau_rad()},
          std::pair{fit->bias_stddev().beta_a_rad(), last.mean_reported_stddev().beta_a_rad()}}) {
      EXPECT_GT(ratio(got, mean), 0.5) << got << " vs " << mean;
      EXPECT_LT(ratio(got, mean), 2.0) << got << " vs " << mean;
    }
    // The declaration changes only the stddev: the bias is that of the request's own options.
    v1::FitRequest undeclared = simulated->fit_request();
    *undeclared.mutable_options() = request.fit();
    const auto plain = Fit(undeclared);
    ASSERT_TRUE(plain.ok()) << plain.error().message;
    EXPECT_EQ(fit->bias().SerializeAsString(), plain->bias().SerializeAsString());
  }
}

TEST(ApiUncertainty, SimulateFitRequestKeepsTheOptionsOfRawPlotsAndMaximumLikelihood) {
  const std::pair<std::string, std::function<void(v1::SimulateRequest&)>> cases[] = {
      {"raw plots", [](auto& r) { r.mutable_fit()->set_input(v1::RAW); }},
      {"maximum likelihood on smoothed tracks",
       [](auto& r) {
         r.mutable_fit()->set_solver(v1::LEVENBERG_MARQUARDT);
         *r.mutable_fit()->mutable_noise() = r.noise();
       }},
  };
  for (const auto& [name, mutate] : cases) {
    SCOPED_TRACE(name);
    v1::SimulateRequest request = SmallSimulateRequest();
    request.set_include_tracks(false);
    mutate(request);
    const auto simulated = Simulate(request);
    ASSERT_TRUE(simulated.ok()) << simulated.error().message;
    EXPECT_EQ(simulated->fit_request().options().SerializeAsString(),
              request.fit().SerializeAsString());
  }
  // Maximum likelihood on smoothed tracks reports no stddev, so the points carry none.
  v1::SimulateRequest request = SmallSimulateRequest();
  cases[1].second(request);
  const auto simulated = Simulate(request);
  ASSERT_TRUE(simulated.ok()) << simulated.error().message;
  EXPECT_FALSE(simulated->rms_vs_time(0).has_mean_reported_stddev());
  EXPECT_FALSE(simulated->rms_vs_time(0).has_coverage_1sigma());
  ASSERT_EQ(simulated->rms_vs_time(0).parameters_size(), 3);
  EXPECT_EQ(simulated->rms_vs_time(0).parameters(0).mean_reported_stddev(), 0.0);
}

TEST(ApiConversion, TrackInputAndSmootherSelectTheSource) {
  const std::pair<std::function<void(v1::SimulateRequest&)>, core::TrackSource> cases[] = {
      {[](auto& r) { r.mutable_fit()->set_input(v1::RAW); }, core::TrackSource::kRaw},
      {[](auto& r) { r.set_smoother(v1::RTS_SMOOTHER); }, core::TrackSource::kSmoothed},
      {[](auto&) {}, core::TrackSource::kFiltered},
  };
  for (const auto& [mutate, source] : cases) {
    v1::SimulateRequest request = SmallSimulateRequest();
    request.set_include_tracks(false);
    mutate(request);
    const auto response = Simulate(request);
    ASSERT_TRUE(response.ok()) << response.error().message;
    EXPECT_EQ(response->tracks_size(), 0);

    core::Scenario scenario = ScenarioOf(request);
    scenario.targets = core::DrawTargets(4, scenario.nominal, 10.0, 1);
    core::MonteCarloOptions options;
    options.runs = 3;
    options.report_times_s = {5.0, 10.0};
    options.source = source;
    const auto expected = core::RunMonteCarlo(scenario, options);
    ASSERT_TRUE(expected.ok()) << expected.status().message();
    ExpectSameBias(response->rms_vs_time(1).rms_error(), expected->rms_vs_time[1].rms_error,
                   "rms_error");
  }
}

TEST(ApiConversion, SimulateInjectsTheExtendedTruth) {
  v1::SimulateRequest request = SmallSimulateRequest();
  request.mutable_fit()->set_input(v1::RAW);
  request.set_true_bias_epsilon_a_rad(40.0 / core::kArcsecPerRad);
  request.set_true_range_bias_m(30.0);
  request.set_true_range_gain(-150e-6);
  request.set_true_time_bias_s(0.04);
  request.mutable_true_site_offset_m()->set_north(9.0);
  request.mutable_true_site_offset_m()->set_up(-2.0);
  request.mutable_true_site_offset_m()->set_east(4.0);
  request.set_outlier_fraction(0.05);  // outlier_scale_m unset: 5 km
  const auto response = Simulate(request);
  ASSERT_TRUE(response.ok()) << response.error().message;

  core::Scenario scenario = ScenarioOf(request);
  scenario.sensor_bias = {.epsilon_a_rad = 40.0 / core::kArcsecPerRad,
                          .range_bias_m = 30.0,
                          .range_gain = -150e-6,
                          .time_bias_s = 0.04,
                          .site_offset_m = core::Vec3(9.0, -2.0, 4.0)};
  scenario.outliers = {.fraction = 0.05, .scale_m = 5e3};
  scenario.targets = core::DrawTargets(4, scenario.nominal, 10.0, 1);
  core::MonteCarloOptions options;
  options.runs = 3;
  options.report_times_s = {5.0, 10.0};
  options.source = core::TrackSource::kRaw;
  const auto expected = core::RunMonteCarlo(scenario, options);
  ASSERT_TRUE(expected.ok()) << expected.status().message();
  ExpectSameBias(response->rms_vs_time(1).rms_error(), expected->rms_vs_time[1].rms_error,
                 "rms_error");
  const core::FirstRun& first = expected->first_run;
  ASSERT_EQ(response->tracks_size(), 4);
  EXPECT_EQ(response->tracks(2).true_range_m(5), first.series[2].truth[5].range_m);
  EXPECT_EQ(response->tracks(2).measured_sin_phi_b(5), first.series[2].measured[5].sin_phi_b);
  // Run 0's Fit request carries the references as the reference source gave them, outliers too.
  int outliers = 0;
  for (int i = 0; i < 4; ++i) {
    const v1::Track& track = response->fit_request().tracks(i);
    const core::TargetSeries& series = first.series[i];
    ASSERT_EQ(track.ref_north_m_size(), static_cast<int>(series.reference_m.size()));
    for (int k = 0; k < track.ref_north_m_size(); ++k) {
      EXPECT_EQ(track.ref_north_m(k), series.reference_m[k][0]);
      EXPECT_EQ(track.ref_east_m(k), series.reference_m[k][2]);
    }
    for (const int k : series.outlier_samples) {
      const core::Vec3 moved = series.reference_m[k] - series.truth_site_m[k] -
                               0.04 * scenario.targets[i].velocity_mps;  // b(t) - b(t - dt)
      EXPECT_NEAR(moved.norm(), 5e3, 1e-6);
      ++outliers;
    }
  }
  EXPECT_GT(outliers, 0);  // 400 samples at 5%
}

TEST(ApiConversion, SimulateDefaults) {
  const auto response = Simulate(v1::SimulateRequest());
  ASSERT_TRUE(response.ok()) << response.error().message;
  EXPECT_EQ(response->monte_carlo_runs(), 1u);
  EXPECT_EQ(response->targets_size(), 4);
  ASSERT_EQ(response->rms_vs_time_size(), 1);
  EXPECT_EQ(response->rms_vs_time(0).time_s(), 100.0);
  EXPECT_EQ(response->tracks_size(), 0);
  EXPECT_EQ(response->fit_request().tracks_size(), 4);
}

TEST(ApiConversion, CancelledSimulateReportsCancelled) {
  const std::atomic<bool> cancel{true};
  SimulateControl control;
  control.cancel = &cancel;
  const auto response = Simulate(SmallSimulateRequest(), control);
  ASSERT_FALSE(response.ok());
  EXPECT_EQ(response.error().code, ErrorCode::kCancelled);
}

TEST(ApiConversion, PaperScenario) {
  const v1::SimulateRequest r = PaperScenario(20);
  EXPECT_EQ(r.monte_carlo_runs(), 20u);
  EXPECT_DOUBLE_EQ(r.nominal().beta_a_rad(), std::numbers::pi / 6);
  EXPECT_DOUBLE_EQ(r.nominal().epsilon_a_rad(), std::numbers::pi / 12);
  EXPECT_DOUBLE_EQ(r.true_bias().epsilon_rad() * 648000 / std::numbers::pi, 100.152);
  EXPECT_DOUBLE_EQ(r.true_bias().tau_rad() * 648000 / std::numbers::pi, -50.565);
  EXPECT_DOUBLE_EQ(r.true_bias().beta_a_rad() * 648000 / std::numbers::pi, -415.685);
  EXPECT_EQ(r.random_targets(), 4u);
  EXPECT_EQ(r.duration_s(), 100.0);
  EXPECT_EQ(r.rate_hz(), 10.0);
  EXPECT_TRUE(r.has_noise());
  EXPECT_EQ(r.noise().sigma_range_m(), 50.0);
  EXPECT_EQ(r.seed(), 1u);
  ASSERT_EQ(r.report_times_s_size(), 20);
  EXPECT_EQ(r.report_times_s(0), 5.0);
  EXPECT_EQ(r.report_times_s(19), 100.0);
  EXPECT_TRUE(r.include_tracks());
  EXPECT_EQ(r.fit().solver(), v1::NELDER_MEAD);
}

TEST(ApiJson, UnknownFieldsAreRefused) {
  auto parsed = ParseJsonAs<v1::FitRequest>(R"({"tracks": [{"timeS": [0]}, {"bogus": 1}]})");
  ASSERT_FALSE(parsed.ok());
  EXPECT_EQ(parsed.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(parsed.error().message.rfind("tracks[1].bogus: ", 0), 0u) << parsed.error().message;

  parsed = ParseJsonAs<v1::FitRequest>(R"({"nominal": {}, "tracs": []})");
  ASSERT_FALSE(parsed.ok());
  EXPECT_EQ(parsed.error().message.rfind("tracs: ", 0), 0u) << parsed.error().message;
}

TEST(ApiJson, BadValuesAndSyntaxGiveOneLine) {
  auto parsed = ParseJsonAs<v1::FitRequest>(R"({"tracks": [{"rangeM": [1, "x"]}]})");
  ASSERT_FALSE(parsed.ok());
  EXPECT_EQ(parsed.error().message.rfind("tracks[0].range_m[1]: ", 0), 0u)
      << parsed.error().message;

  for (const char* text : {R"({"tracks": [{"rangeM": [1,, 2]}]})", "", "{", "[1]"}) {
    parsed = ParseJsonAs<v1::FitRequest>(text);
    ASSERT_FALSE(parsed.ok()) << text;
    EXPECT_EQ(parsed.error().code, ErrorCode::kInvalidArgument);
    EXPECT_FALSE(parsed.error().message.empty());
    EXPECT_EQ(parsed.error().message.find('\n'), std::string::npos) << parsed.error().message;
  }
}

TEST(ApiJson, CamelAndSnakeCaseNamesParseAlike) {
  const auto camel = ParseJsonAs<v1::FitRequest>(
      R"({"nominal": {"betaARad": 0.5}, "includeResiduals": true,
          "tracks": [{"targetId": "A", "sinPhiB": [0.25], "refNorthM": [3]}],
          "options": {"initialStepRad": 0.002, "solver": "CLOSED_FORM"}})");
  const auto snake = ParseJsonAs<v1::FitRequest>(
      R"({"nominal": {"beta_a_rad": 0.5}, "include_residuals": true,
          "tracks": [{"target_id": "A", "sin_phi_b": [0.25], "ref_north_m": [3]}],
          "options": {"initial_step_rad": 0.002, "solver": "CLOSED_FORM"}})");
  ASSERT_TRUE(camel.ok()) << camel.error().message;
  ASSERT_TRUE(snake.ok()) << snake.error().message;
  EXPECT_EQ(camel->SerializeAsString(), snake->SerializeAsString());
  EXPECT_EQ(camel->nominal().beta_a_rad(), 0.5);
  EXPECT_TRUE(camel->include_residuals());
  EXPECT_EQ(camel->tracks(0).sin_phi_b(0), 0.25);
  EXPECT_EQ(camel->options().solver(), v1::CLOSED_FORM);
}

TEST(ApiJson, PrintParsesBackToTheSameMessage) {
  const v1::SimulateRequest request = PaperScenario(7);
  const auto json = PrintJson(request);
  ASSERT_TRUE(json.ok());
  EXPECT_NE(json->find("\"reportTimesS\""), std::string::npos);  // lowerCamelCase on the wire
  const auto back = ParseJsonAs<v1::SimulateRequest>(*json);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->SerializeAsString(), request.SerializeAsString());
}

// A vector file's "request", re-serialised from the generic JSON value into a FitRequest.
v1::FitRequest VectorRequest(const google::protobuf::Value& file) {
  const auto text = PrintJson(testing::Field(file, "request"), JsonStyle::kCompact);
  EXPECT_TRUE(text.ok());
  auto request = ParseJsonAs<v1::FitRequest>(*text);
  EXPECT_TRUE(request.ok()) << request.error().message;
  return request.ok() ? *request : v1::FitRequest();
}

double RelativeError(double got, double want) { return std::abs(got - want) / std::abs(want); }

void CheckVector(const std::string& name, double bias_tol_arcsec, bool noiseless) {
  const google::protobuf::Value file = testing::LoadJson(testing::VectorPath(name));
  const google::protobuf::Value& expected = testing::Field(file, "expected");
  const core::AngleBias want = testing::BiasOf(testing::Field(expected, "biasRad"));
  for (const v1::Solver solver : {v1::NELDER_MEAD, v1::CLOSED_FORM}) {
    SCOPED_TRACE(name + " with " + v1::Solver_Name(solver));
    v1::FitRequest request = VectorRequest(file);
    request.mutable_options()->set_solver(solver);
    const auto response = Fit(request);
    ASSERT_TRUE(response.ok()) << response.error().message;
    const core::AngleBias got(response->bias().epsilon_rad(), response->bias().tau_rad(),
                              response->bias().beta_a_rad());
    EXPECT_LT((got - want).cwiseAbs().maxCoeff() * core::kArcsecPerRad, bias_tol_arcsec)
        << "bias error [arcsec]: " << ((got - want) * core::kArcsecPerRad).transpose();
    EXPECT_EQ(response->samples(), testing::Number(expected, "samples"));
    EXPECT_LT(RelativeError(response->rms_before_m(), testing::Number(expected, "rmsBeforeM")),
              kFigureRelTol);
    if (noiseless) {
      EXPECT_LT(response->rms_after_m(), kNoiselessRmsAfter_m);
    } else {
      EXPECT_LT(RelativeError(response->rms_after_m(), testing::Number(expected, "rmsAfterM")),
                kFigureRelTol);
    }
  }
}

// The shared vectors' biases do not depend on how the tracks are declared, bit for bit: only
// the stddev does (and the default, smoothed by an undeclared smoother, reports none).
TEST(ApiVectors, TheDeclaredOriginChangesOnlyTheStddev) {
  for (const std::string name : {"fit_noiseless.json", "fit_noisy_raw.json"}) {
    SCOPED_TRACE(name);
    const v1::FitRequest request = VectorRequest(testing::LoadJson(testing::VectorPath(name)));
    const auto plain = Fit(request);
    ASSERT_TRUE(plain.ok()) << plain.error().message;
    EXPECT_FALSE(plain->has_bias_stddev());
    v1::FitRequest raw = request;
    raw.mutable_options()->set_input(v1::RAW);
    v1::FitRequest declared = request;
    declared.mutable_options()->set_tracks_smoothed_by(v1::SMOOTHER_FORWARD_FILTER);
    SetNoise(kPaperNoise, declared.mutable_options()->mutable_noise());
    for (const v1::FitRequest& r : {raw, declared}) {
      const auto response = Fit(r);
      ASSERT_TRUE(response.ok()) << response.error().message;
      EXPECT_EQ(response->bias().SerializeAsString(), plain->bias().SerializeAsString());
      EXPECT_TRUE(response->has_bias_stddev());
      EXPECT_EQ(response->rms_after_m(), plain->rms_after_m());
    }
  }
}

TEST(ApiVectors, NoiselessFitReachesTheTrueBias) {
  CheckVector("fit_noiseless.json", kNoiselessTol_arcsec, /*noiseless=*/true);
}

TEST(ApiVectors, NoisyFitReachesTheOptimum) {
  CheckVector("fit_noisy_raw.json", kNoisyTol_arcsec, /*noiseless=*/false);
}

TEST(ApiError, CodeNamesAreTheCanonicalOnes) {
  EXPECT_EQ(ErrorCodeName(ErrorCode::kInvalidArgument), "INVALID_ARGUMENT");
  EXPECT_EQ(ErrorCodeName(ErrorCode::kResourceExhausted), "RESOURCE_EXHAUSTED");
  EXPECT_EQ(ErrorCodeName(ErrorCode::kDeadlineExceeded), "DEADLINE_EXCEEDED");
}

}  // namespace
}  // namespace radalign::api
