#include "transport.h"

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

}  // namespace

api::Error ErrorFromGrpcCode(grpc::StatusCode grpc_code, std::string message,
                             std::string_view where) {
  using api::ErrorCode;
  ErrorCode code = ErrorCode::kInternal;
  bool callers = false;  // the caller's request was wrong: the message names the field
  switch (grpc_code) {
    case grpc::StatusCode::CANCELLED:
      code = ErrorCode::kCancelled;
      break;
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
      code = ErrorCode::kInvalidArgument;
      callers = true;
      break;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      code = ErrorCode::kDeadlineExceeded;
      break;
    case grpc::StatusCode::NOT_FOUND:
      code = ErrorCode::kNotFound;
      break;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      code = ErrorCode::kResourceExhausted;
      callers = true;
      break;
    case grpc::StatusCode::FAILED_PRECONDITION:
      code = ErrorCode::kFailedPrecondition;
      callers = true;
      break;
    case grpc::StatusCode::UNIMPLEMENTED:
      code = ErrorCode::kUnimplemented;
      break;
    case grpc::StatusCode::UNAVAILABLE:
      code = ErrorCode::kUnavailable;
      break;
    case grpc::StatusCode::UNAUTHENTICATED:
      code = ErrorCode::kUnauthenticated;
      break;
    default:
      break;  // UNKNOWN, INTERNAL, DATA_LOSS, ...: not the caller's fault
  }
  if (callers) return {code, std::move(message)};
  const int number = static_cast<int>(grpc_code);
  const std::string name = number >= 0 && number < api::kCanonicalCodes
                               ? std::string(api::CanonicalCodeName(number))
                               : "code " + std::to_string(number);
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
    case TransportSpec::Kind::kGrpc: {
      auto credentials = LoadCredentials(spec.security, false);
      if (!credentials.ok()) return credentials.error();
      return MakeGrpcTransport(spec, std::move(credentials.value()));
    }
    case TransportSpec::Kind::kHttp:
      return MakeHttpTransport(spec, spec.security);
  }
  return api::Error{api::ErrorCode::kInternal, "unknown transport"};
}

}  // namespace radalign::client
