#include "radalign/core/fit_options.h"

#include <gtest/gtest.h>

#include <functional>
#include <string>
#include <vector>

#include "radalign/core/fit_summary.h"

namespace radalign::core {
namespace {

TEST(FitOptions, DefaultsAreValidAndThePapers) {
  const FitOptions o;
  EXPECT_TRUE(o.Validate().ok()) << o.Validate().message();
  EXPECT_TRUE(o.IsPaperModel());
  EXPECT_FALSE(o.ReportsExtended());
}

TEST(FitOptions, IsPaperModelDecidesTheRoute) {
  FitOptions o;
  o.parameters = {Parameter::kBetaA, Parameter::kEpsilon, Parameter::kTau};
  EXPECT_TRUE(o.IsPaperModel());
  EXPECT_TRUE(o.ReportsExtended());  // named: the extended report around the paper's fit
  o.solver = Solver::kClosedForm;
  EXPECT_TRUE(o.IsPaperModel());
  for (const std::function<void(FitOptions&)>& change :
       std::vector<std::function<void(FitOptions&)>>{
           [](FitOptions& x) { x.solver = Solver::kLevenbergMarquardt; },
           [](FitOptions& x) { x.loss = Loss::kHuber; },
           [](FitOptions& x) { x.noise = MeasurementNoise{}; },
           [](FitOptions& x) { x.initial[Index(Parameter::kRangeBias)] = 1.0; },
           [](FitOptions& x) { x.parameters.push_back(Parameter::kRangeBias); },
           [](FitOptions& x) {
             x.parameters = {Parameter::kEpsilon, Parameter::kTau};
           }}) {
    FitOptions x;
    change(x);
    EXPECT_FALSE(x.IsPaperModel());
    EXPECT_TRUE(x.ReportsExtended());
  }
}

TEST(FitOptions, ValidateNamesEachBadField) {
  struct Case {
    std::function<void(FitOptions&)> spoil;
    std::string field;
  };
  const std::vector<Case> cases = {
      {[](FitOptions& o) {
         o.parameters = {Parameter::kTau, Parameter::kTau};
       },
       "parameters"},
      {[](FitOptions& o) { o.initial[0] = NAN; }, "initial"},
      {[](FitOptions& o) { o.initial[Index(Parameter::kRangeGain)] = -1.0; }, "RANGE_GAIN"},
      {[](FitOptions& o) {
         o.loss = Loss::kCauchy;
         o.loss_scale = INFINITY;
       },
       "loss_scale"},
      {[](FitOptions& o) {
         o.noise = MeasurementNoise{1.0, 0.0, 0.002};
       },
       "noise.sigma_sin_phi_b"},
      {[](FitOptions& o) { o.paper_initial_step_rad = 0.0; }, "paper_initial_step_rad"},
      {[](FitOptions& o) { o.paper_x_tolerance_rad = -1.0; }, "paper_x_tolerance_rad"},
      {[](FitOptions& o) { o.paper_f_tolerance_rel = -1.0; }, "paper_f_tolerance_rel"},
      {[](FitOptions& o) { o.paper_max_evaluations = 0; }, "paper_max_evaluations"},
      {[](FitOptions& o) { o.min_inverse_condition = 1.0; }, "min_inverse_condition"},
      {[](FitOptions& o) { o.max_iterations = 0; }, "max_iterations"},
      {[](FitOptions& o) { o.parameter_tolerance = 0.0; }, "parameter_tolerance"},
      {[](FitOptions& o) { o.function_tolerance = -1.0; }, "function_tolerance"},
      {[](FitOptions& o) { o.initial_damping = 0.0; }, "initial_damping"},
      {[](FitOptions& o) { o.damping_factor = 1.0; }, "damping_factor"},
      {[](FitOptions& o) { o.paper_function_tolerance = NAN; }, "paper_function_tolerance"},
      {[](FitOptions& o) { o.initial_step = 0.0; }, "initial_step"},
      {[](FitOptions& o) { o.x_tolerance = 0.0; }, "x_tolerance"},
      {[](FitOptions& o) { o.f_tolerance_rel = -1.0; }, "f_tolerance_rel"},
      {[](FitOptions& o) { o.max_evaluations = -5; }, "max_evaluations"},
      {[](FitOptions& o) { o.max_restarts = 0; }, "max_restarts"},
      {[](FitOptions& o) { o.restart_step_shrink = 1.5; }, "restart_step_shrink"},
      {[](FitOptions& o) { o.refuse_condition = 0.0; }, "refuse_condition"},
      {[](FitOptions& o) { o.warn_condition = NAN; }, "warn_condition"},
      {[](FitOptions& o) { o.dependent_component = 0.0; }, "dependent_component"},
      {[](FitOptions& o) { o.direction_component = 1.0; }, "direction_component"},
      {[](FitOptions& o) { o.outlier_weight = 1.0; }, "outlier_weight"},
      {[](FitOptions& o) { o.flagged_track_fraction = 0.0; }, "flagged_track_fraction"},
  };
  for (const Case& c : cases) {
    FitOptions o;
    c.spoil(o);
    const Status s = o.Validate();
    ASSERT_FALSE(s.ok()) << c.field;
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << c.field;
    EXPECT_NE(s.message().find(c.field), std::string::npos) << c.field << ": " << s.message();
  }
}

// The names go on the wire: today's strings exactly.
TEST(FitSummary, TerminationNamesAreTheWireStrings) {
  const std::vector<std::pair<Termination, std::string>> names = {
      {Termination::kConvergedParameter, "CONVERGED_PARAMETER"},
      {Termination::kConvergedFunction, "CONVERGED_FUNCTION"},
      {Termination::kNoFurtherDecrease, "NO_FURTHER_DECREASE"},
      {Termination::kMaxIterations, "MAX_ITERATIONS"},
      {Termination::kSuccess, "SUCCESS"},
      {Termination::kStopvalReached, "STOPVAL_REACHED"},
      {Termination::kFtolReached, "FTOL_REACHED"},
      {Termination::kXtolReached, "XTOL_REACHED"},
      {Termination::kMaxevalReached, "MAXEVAL_REACHED"},
      {Termination::kMaxtimeReached, "MAXTIME_REACHED"},
      {Termination::kRoundoffLimited, "ROUNDOFF_LIMITED"},
      {Termination::kForcedStop, "FORCED_STOP"},
      {Termination::kFailure, "FAILURE"},
      {Termination::kClosedForm, "CLOSED_FORM"},
  };
  for (const auto& [t, name] : names) EXPECT_EQ(TerminationName(t), name);
}

TEST(FitSummary, UsableUnlessFailedOrStopped) {
  FitSummary s;
  s.termination = Termination::kXtolReached;
  EXPECT_TRUE(s.usable());
  s.termination = Termination::kRoundoffLimited;
  EXPECT_TRUE(s.usable());
  s.termination = Termination::kForcedStop;
  EXPECT_FALSE(s.usable());
  s.termination = Termination::kFailure;
  EXPECT_FALSE(s.usable());
  s.termination = Termination::kConvergedParameter;
  s.value[0] = NAN;
  EXPECT_FALSE(s.usable());
}

}  // namespace
}  // namespace radalign::core
