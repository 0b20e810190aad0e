// How the CLI reaches the alignment service. A transport sends one request and returns the response
// or an api::Error; the commands do not know which one they use (API.md "Operations"):
//   --local           the API layer in-process;
//   --grpc HOST:PORT  radalign.v1.AlignmentService over gRPC (the default transport);
//   --http URL        POST /v1/alignment:fit and /v1/scenarios:simulate with proto3 JSON bodies.
// Remote errors come back as the api::Error the server raised: the same code, and the message
// that names the field, so a bad request reads the same over every transport.
#pragma once

#include <grpcpp/support/status_code_enum.h>

#include <memory>
#include <string>
#include <string_view>

#include "api/alignment_api.h"
#include "api/error.h"
#include "radalign/v1/alignment.pb.h"
#include "security.h"

namespace radalign::client {

// What a health check found: serving or not, and one line saying what was asked and answered.
struct HealthReport {
  bool serving = false;
  std::string detail;  // e.g. "127.0.0.1:50051: SERVING"
};

class Transport {
 public:
  virtual ~Transport() = default;
  virtual api::Result<v1::FitResponse> Fit(const v1::FitRequest& request) = 0;
  // `control.threads` is a hint that a remote transport cannot pass on; `control.cancel` stops
  // the call (a remote one is cancelled, so the server stops its Monte Carlo too).
  virtual api::Result<v1::SimulateResponse> Simulate(const v1::SimulateRequest& request,
                                                     const api::SimulateControl& control) = 0;
  // An error when the server cannot be asked at all (unreachable, timed out); a report with
  // serving = false when it answers that it is not serving.
  virtual api::Result<HealthReport> Health() = 0;
};

// The gRPC address when neither --local, --grpc nor --http is given (overridden by
// RADALIGN_ADDRESS).
inline constexpr const char* kDefaultGrpcAddress = "127.0.0.1:50051";
inline constexpr double kDefaultDeadlineS = 60.0;

struct TransportSpec {
  enum class Kind { kLocal, kGrpc, kHttp };
  Kind kind = Kind::kGrpc;
  std::string address = kDefaultGrpcAddress;  // HOST:PORT for gRPC, a base URL for HTTP
  double deadline_s = kDefaultDeadlineS;      // per remote call, from sending to the last byte
  SecuritySpec security;                      // TLS and the token, for the remote transports
};

// kInvalidArgument for an address or URL that cannot be used, or a security file that cannot be
// read (naming the flag).
api::Result<std::unique_ptr<Transport>> MakeTransport(const TransportSpec& spec);

// The api::Error for a gRPC status code (over HTTP, the error body's code number). Request errors
// keep the server's message, which names the field; the others are prefixed with `where` and the
// code's name ("127.0.0.1:50051: UNAVAILABLE: ...").
api::Error ErrorFromGrpcCode(grpc::StatusCode grpc_code, std::string message,
                             std::string_view where);

// "60", "0.5": seconds for messages.
std::string FormatSeconds(double seconds);

// Per transport (grpc_transport.cc, http_transport.cc).
api::Result<std::unique_ptr<Transport>> MakeGrpcTransport(const TransportSpec& spec,
                                                          Credentials credentials);
api::Result<std::unique_ptr<Transport>> MakeHttpTransport(const TransportSpec& spec,
                                                          const SecuritySpec& security);

}  // namespace radalign::client
