// How the CLI reaches the alignment service. A transport sends one request and returns the response
// or an api::Error; the commands do not know which one they use. --local calls the API layer
// in-process; --grpc HOST:PORT and --http URL are to follow (API.md "Operations").
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "api/alignment_api.h"
#include "api/error.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::client {

class Transport {
 public:
  virtual ~Transport() = default;
  virtual api::Result<v1::FitResponse> Fit(const v1::FitRequest& request) = 0;
  // `control` is a hint: a remote transport has no say over the server's threads.
  virtual api::Result<v1::SimulateResponse> Simulate(const v1::SimulateRequest& request,
                                                     const api::SimulateControl& control) = 0;
};

struct TransportSpec {
  enum class Kind { kLocal, kGrpc, kHttp };
  Kind kind = Kind::kLocal;
  std::string address;  // HOST:PORT for gRPC, a base URL for HTTP; empty for local
};

// kUnimplemented for a transport that this build does not have.
api::Result<std::unique_ptr<Transport>> MakeTransport(const TransportSpec& spec);

}  // namespace radalign::client
