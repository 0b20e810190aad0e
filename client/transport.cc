#include "transport.h"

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
};

}  // namespace

api::Result<std::unique_ptr<Transport>> MakeTransport(const TransportSpec& spec) {
  switch (spec.kind) {
    case TransportSpec::Kind::kLocal:
      return std::unique_ptr<Transport>(std::make_unique<LocalTransport>());
    case TransportSpec::Kind::kGrpc:
      return api::Error{api::ErrorCode::kUnimplemented,
                        "--grpc: not available in this build yet; use --local"};
    case TransportSpec::Kind::kHttp:
      return api::Error{api::ErrorCode::kUnimplemented,
                        "--http: not available in this build yet; use --local"};
  }
  return api::Error{api::ErrorCode::kInternal, "unknown transport"};
}

}  // namespace radalign::client
