// The service's Prometheus metrics (prometheus-cpp core; served by our HTTP server on /metrics with
// the text format 0.0.4). Families and their label sets are resolved once at start-up, so a request
// only bumps pointers; a label set that start-up did not foresee (an odd HTTP method or status) is
// added on first use.
//
//   grpc_server_started_total{grpc_service,grpc_method,grpc_type}        as go-grpc-prometheus
//   grpc_server_handled_total{grpc_service,grpc_method,grpc_type,grpc_code}
//   grpc_server_handling_seconds{grpc_service,grpc_method,grpc_type}     histogram
//   grpc_server_msg_received_total, grpc_server_msg_sent_total
//   http_requests_total{method,route,code}, http_request_duration_seconds{method,route}
//   radalign_fit_samples, radalign_fit_evaluations, radalign_simulate_runs   histograms
//   radalign_requests_in_flight{transport}                                    gauge
//   radalign_request_stage_seconds{transport,stage}   decode / compute / encode, histogram
#pragma once

#include <grpcpp/support/status.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <array>
#include <atomic>
#include <memory>
#include <string>
#include <string_view>

#include "api/error.h"
#include "service/call.h"
#include "service/routes.h"

namespace radalign::service {

enum class Transport { kGrpc, kHttp };
inline constexpr int kTransports = 2;
std::string_view TransportName(Transport transport);

class Metrics {
 public:
  Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  void GrpcStarted(ApiMethod method);
  void GrpcHandled(ApiMethod method, grpc::StatusCode code, double seconds, bool sent_message);
  void HttpHandled(HttpMethod method, HttpRoute route, int status, double seconds);
  // Stage timings and the work done (samples, evaluations, runs) of a call that computed.
  void Record(Transport transport, ApiMethod method, const CallReport& report, bool ok);
  prometheus::Gauge& in_flight(Transport transport) {
    return *in_flight_[static_cast<int>(transport)];
  }

  // The text exposition format 0.0.4.
  std::string Serialize() const;

 private:
  static constexpr std::array<int, 13> kHttpStatuses = {200, 400, 401, 404, 405, 408, 413,
                                                        415, 429, 500, 501, 503, 504};

  // The constructor's parts: the families of each kind, with their label sets.
  void AddGrpcFamilies();
  void AddHttpFamilies();
  void AddWorkFamilies();

  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Counter>* grpc_started_family_;
  prometheus::Family<prometheus::Counter>* grpc_handled_family_;
  prometheus::Family<prometheus::Counter>* http_requests_family_;
  prometheus::Family<prometheus::Histogram>* http_duration_family_;

  std::array<prometheus::Counter*, kApiMethods> grpc_started_{};
  std::array<std::array<prometheus::Counter*, api::kCanonicalCodes>, kApiMethods> grpc_handled_{};
  std::array<prometheus::Histogram*, kApiMethods> grpc_seconds_{};
  std::array<prometheus::Counter*, kApiMethods> grpc_received_{};
  std::array<prometheus::Counter*, kApiMethods> grpc_sent_{};

  // [route][method][status index]; null until first use for the combinations start-up left out.
  std::array<
      std::array<std::array<std::atomic<prometheus::Counter*>, kHttpStatuses.size()>, kHttpMethods>,
      kHttpRoutes>
      http_requests_{};
  std::array<std::array<std::atomic<prometheus::Histogram*>, kHttpMethods>, kHttpRoutes>
      http_seconds_{};

  prometheus::Histogram* fit_samples_;
  prometheus::Histogram* fit_evaluations_;
  prometheus::Histogram* simulate_runs_;
  std::array<prometheus::Gauge*, kTransports> in_flight_{};
  std::array<std::array<prometheus::Histogram*, 3>, kTransports> stage_seconds_{};
};

}  // namespace radalign::service
