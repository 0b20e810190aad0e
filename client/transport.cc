#include "transport.h"

#include <array>
#include <cstdio>
#include <string>
#include <utility>

namespace radalign::client {
namespace {

// In-process: the same API functions that the server's adapters call.
class LocalTransport final : public Transport {
 public:
  api::Result<v1::FitResponse> Fit(const v1::FitRequest& request) override {
    return api::Fit(request);
  }
  api::Result<v1::SimulateResponse> Simulate(const v1::SimulateRequest& request,
                                             const api::SimulateControl& control) override {
    return api::Simulate(request, control);
  }
  api::Result<HealthReport> Health() override {
    return api::Error{api::ErrorCode::kUnimplemented,
                      "--local: health checks a server; use --grpc HOST:PORT or --http URL"};
  }
};

// The canonical names, indexed by code number (grpc/status.h).
constexpr std::array<std::string_view, 17> kGrpcCodeNames = {
    "OK",        "CANCELLED",      "UNKNOWN",           "INVALID_ARGUMENT",   "DEADLINE_EXCEEDED",
    "NOT_FOUND", "ALREADY_EXISTS", "PERMISSION_DENIED", "RESOURCE_EXHAUSTED", "FAILED_PRECONDITION",
    "ABORTED",   "OUT_OF_RANGE",   "UNIMPLEMENTED",     "INTERNAL",           "UNAVAILABLE",
    "DATA_LOSS", "UNAUTHENTICATED"};

}  // namespace

api::Error ErrorFromGrpcCode(int grpc_code, std::string message, std::string_view where) {
  using api::ErrorCode;
  ErrorCode code = ErrorCode::kInternal;
  bool callers = false;  // the caller's request was wrong: the message names the field
  switch (grpc_code) {
    case 1:
      code = ErrorCode::kCancelled;
      break;
    case 3:
    case 11:  // OUT_OF_RANGE
      code = ErrorCode::kInvalidArgument;
      callers = true;
      break;
    case 4:
      code = ErrorCode::kDeadlineExceeded;
      break;
    case 5:
      code = ErrorCode::kNotFound;
      break;
    case 8:
      code = ErrorCode::kResourceExhausted;
      callers = true;
      break;
    case 9:
      code = ErrorCode::kFailedPrecondition;
      callers = true;
      break;
    case 12:
      code = ErrorCode::kUnimplemented;
      break;
    default:
      break;  // UNKNOWN, UNAVAILABLE, INTERNAL, ...: not the caller's fault
  }
  if (callers) return {code, std::move(message)};
  const std::string name = grpc_code >= 0 && grpc_code < static_cast<int>(kGrpcCodeNames.size())
                               ? std::string(kGrpcCodeNames[grpc_code])
                               : "code " + std::to_string(grpc_code);
  return {code, std::string(where) + ": " + name + (message.empty() ? "" : ": " + message)};
}

std::string FormatSeconds(double seconds) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", seconds);
  return buffer;
}

api::Result<std::unique_ptr<Transport>> MakeTransport(const TransportSpec& spec) {
  switch (spec.kind) {
    case TransportSpec::Kind::kLocal:
      return std::unique_ptr<Transport>(std::make_unique<LocalTransport>());
    case TransportSpec::Kind::kGrpc:
      return MakeGrpcTransport(spec);
    case TransportSpec::Kind::kHttp:
      return MakeHttpTransport(spec);
  }
  return api::Error{api::ErrorCode::kInternal, "unknown transport"};
}

}  // namespace radalign::client
