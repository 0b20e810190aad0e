// What a request will cost before it runs (issue 11, "A budget for every request"): seconds of
// one core, the memory it holds while it runs and the size of its answer, estimated from the
// request alone (its sample counts, runs x targets x samples x report times, include_tracks,
// include_residuals and the fit's model). The constants are calibrated on measured requests
// (cost.cc); an estimate is meant to be right within a factor of about two, which is what a cap
// and an admission budget need.
//
// The service refuses a request whose estimate is over a Limits cap (CheckRequestCost) and admits
// by the sum of the estimates in flight. api::Fit and api::Simulate do not check it themselves:
// the CLI's --local runs on its caller's own machine, where a long study is the caller's choice.
#pragma once

#include <cstdint>
#include <optional>

#include "api/alignment_api.h"
#include "api/error.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api {

struct RequestCost {
  double cpu_s = 0.0;               // seconds of one core for the whole request
  std::int64_t working_bytes = 0;   // memory held at the peak, beside the request's own bytes
  std::int64_t response_bytes = 0;  // the answer in proto3 JSON (binary protobuf is smaller)
  std::int64_t work_items = 0;      // Fit: samples; Simulate: runs x samples x report times
};

RequestCost EstimateCost(const v1::FitRequest& request);
// The same for `samples` samples in all (e.g. sized from a request's bytes before it is decoded).
// largest_track: the samples of the largest track (unset: all of them), which bounds the RTS
// propagation's memory.
RequestCost EstimateFitCost(double samples, const v1::FitOptions& options, bool include_residuals,
                            std::optional<double> largest_track = std::nullopt);
// Of a request that ValidateSimulateRequest accepts; zero fields take their defaults.
RequestCost EstimateCost(const v1::SimulateRequest& request);

// RESOURCE_EXHAUSTED naming the cap and the request's figure when an estimate is over one of
// limits' cost caps (max_request_cpu_s, max_request_working_bytes, max_response_bytes).
std::optional<Error> CheckRequestCost(const RequestCost& cost, const Limits& limits);

}  // namespace radalign::api
