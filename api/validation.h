// The API's checks of a request before core sees it (alignment_api.h: ValidateFitRequest,
// ValidateSimulateRequest), in the pieces that Fit runs apart. An error names the field in proto
// field names with its index; internal to radalign::api.
#pragma once

#include <optional>
#include <string>

#include "api/alignment_api.h"
#include "api/error.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::core {
class Status;
}  // namespace radalign::core

namespace radalign::api::internal {

// The shortest text that reads back as the same double, as error messages print numbers.
std::string Num(double value);

// Everything of a FitRequest but the values of its samples.
std::optional<Error> CheckFitRequestShape(const v1::FitRequest& request, const Limits& limits);
// The values of every sample; the first bad one is reported.
std::optional<Error> CheckFitRequestValues(const v1::FitRequest& request);
// The checks of CheckFitRequestValues that the paper's fit does not make itself: every time finite
// and none decreasing.
bool TimesValid(const v1::FitRequest& request);
// Core's refusal of the request's samples (core::SampleLocation) as the schema's field path, with
// the message of the same check in ValidateFitRequest; other errors as they are.
Error NameSampleError(const core::Status& status, const v1::FitRequest& request);

}  // namespace radalign::api::internal
