// Observability of a parameter set (fit.h "Observability"): the condition number of the
// column-normalised normal matrix N~ = D N D, D = diag(N)^-1/2, decides whether a set is refused,
// warned about or fitted; the weakest direction names the parameters involved.
#pragma once

#include <string>
#include <vector>

#include "bias_model_internal.h"
#include "radalign/core/fit_options.h"
#include "radalign/core/status.h"

namespace radalign::core::internal {

struct Conditioning {
  double condition = 0.0;
  std::vector<Parameter> dependent;  // the most involved in the weakest direction(s)
  std::string direction;             // the weakest direction, for messages
};

// N~'s condition number and weak directions; FailedPrecondition naming a parameter with a zero
// column. Reads refuse_condition, dependent_component and direction_component.
StatusOr<Conditioning> Condition(const ParameterMatrix& h, const Columns& cols,
                                 const FitOptions& options);

// FailedPrecondition above refuse_condition; a warning above warn_condition.
Status CheckObservability(const Conditioning& c, const FitOptions& options,
                          std::vector<std::string>* warnings);

// FailedPrecondition when the set holds EPSILON_A with EPSILON, TAU and BETA_A: a fourth rotation.
Status CheckFourthRotation(const Columns& cols, const Conditioning& c);

}  // namespace radalign::core::internal
