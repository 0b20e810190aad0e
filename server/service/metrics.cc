#include "service/metrics.h"

#include <prometheus/text_serializer.h>

#include <algorithm>
#include <string>
#include <vector>

namespace radalign::service {
namespace {

using prometheus::BuildCounter;
using prometheus::BuildGauge;
using prometheus::BuildHistogram;
using prometheus::Histogram;

// From 0.5 ms (a small fit) to a minute (a long Monte Carlo).
const Histogram::BucketBoundaries& LatencyBuckets() {
  static const Histogram::BucketBoundaries buckets = {
      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60};
  return buckets;
}

// Stages run from microseconds (encoding a small response) up.
const Histogram::BucketBoundaries& StageBuckets() {
  static const Histogram::BucketBoundaries buckets = {
      0.00001, 0.000025, 0.00005, 0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01,
      0.025,   0.05,     0.1,     0.25,   0.5,     1,      2.5,   5,      10,    60};
  return buckets;
}

// 1, 2.5, 5 per decade from 10 to 1e7.
Histogram::BucketBoundaries Decades(double from, double to) {
  Histogram::BucketBoundaries buckets;
  for (double decade = from; decade <= to; decade *= 10) {
    for (double step : {1.0, 2.5, 5.0}) {
      if (decade * step <= to) buckets.push_back(decade * step);
    }
  }
  return buckets;
}

constexpr std::array<std::string_view, 3> kStageNames = {"decode", "compute", "encode"};

// The methods each route answers, and the statuses it can give them; everything else is a 405 (or
// a 404 for kUnmatched) and is resolved on first use.
struct RouteShape {
  HttpRoute route;
  std::vector<HttpMethod> methods;
  std::vector<int> statuses;
};

std::vector<RouteShape> RouteShapes() {
  const std::vector<int> compute = {200, 400, 401, 408, 413, 415, 429, 500, 501, 503, 504};
  return {
      {HttpRoute::kFit, {HttpMethod::kPost}, compute},
      {HttpRoute::kSimulate, {HttpMethod::kPost}, compute},
      {HttpRoute::kHealthz, {HttpMethod::kGet}, {200}},
      {HttpRoute::kReadyz, {HttpMethod::kGet}, {200, 503}},
      {HttpRoute::kMetrics, {HttpMethod::kGet}, {200, 500}},
      {HttpRoute::kUnmatched, {HttpMethod::kGet, HttpMethod::kPost}, {404}},
  };
}

}  // namespace

std::string_view TransportName(Transport transport) {
  return transport == Transport::kGrpc ? "grpc" : "http";
}

Metrics::Metrics() : registry_(std::make_shared<prometheus::Registry>()) {
  AddGrpcFamilies();
  AddHttpFamilies();
  AddWorkFamilies();
}

void Metrics::AddGrpcFamilies() {
  const std::string service(kGrpcServiceName);

  grpc_started_family_ = &BuildCounter()
                              .Name("grpc_server_started_total")
                              .Help("Total number of RPCs started on the server.")
                              .Register(*registry_);
  grpc_handled_family_ =
      &BuildCounter()
           .Name("grpc_server_handled_total")
           .Help("Total number of RPCs completed on the server, regardless of success or failure.")
           .Register(*registry_);
  auto& grpc_seconds = BuildHistogram()
                           .Name("grpc_server_handling_seconds")
                           .Help(
                               "Histogram of response latency (seconds) of gRPC that had been "
                               "application-level handled by the server.")
                           .Register(*registry_);
  auto& grpc_received = BuildCounter()
                            .Name("grpc_server_msg_received_total")
                            .Help("Total number of RPC stream messages received on the server.")
                            .Register(*registry_);
  auto& grpc_sent = BuildCounter()
                        .Name("grpc_server_msg_sent_total")
                        .Help("Total number of gRPC stream messages sent by the server.")
                        .Register(*registry_);
  for (int m = 0; m < kApiMethods; ++m) {
    const prometheus::Labels labels = {{"grpc_service", service},
                                       {"grpc_method", std::string(ApiMethodName(ApiMethod(m)))},
                                       {"grpc_type", "unary"}};
    grpc_started_[m] = &grpc_started_family_->Add(labels);
    grpc_seconds_[m] = &grpc_seconds.Add(labels, LatencyBuckets());
    grpc_received_[m] = &grpc_received.Add(labels);
    grpc_sent_[m] = &grpc_sent.Add(labels);
    for (int code = 0; code < api::kCanonicalCodes; ++code) {
      prometheus::Labels with_code = labels;
      with_code.emplace("grpc_code", std::string(api::CanonicalCodeLabel(code)));
      grpc_handled_[m][code] = &grpc_handled_family_->Add(with_code);
    }
  }
}

void Metrics::AddHttpFamilies() {
  http_requests_family_ = &BuildCounter()
                               .Name("http_requests_total")
                               .Help("HTTP requests answered, by method, route and status code.")
                               .Register(*registry_);
  http_duration_family_ =
      &BuildHistogram()
           .Name("http_request_duration_seconds")
           .Help("Time from a request's header to its response written, by method and route.")
           .Register(*registry_);
  for (const RouteShape& shape : RouteShapes()) {
    const int r = static_cast<int>(shape.route);
    for (HttpMethod method : shape.methods) {
      const int m = static_cast<int>(method);
      const prometheus::Labels labels = {{"method", std::string(HttpMethodName(method))},
                                         {"route", std::string(HttpRoutePath(shape.route))}};
      http_seconds_[r][m] = &http_duration_family_->Add(labels, LatencyBuckets());
      for (int status : shape.statuses) {
        const auto s =
            std::find(kHttpStatuses.begin(), kHttpStatuses.end(), status) - kHttpStatuses.begin();
        prometheus::Labels with_code = labels;
        with_code.emplace("code", std::to_string(status));
        http_requests_[r][m][s] = &http_requests_family_->Add(with_code);
      }
    }
  }
}

void Metrics::AddWorkFamilies() {
  fit_samples_ = &BuildHistogram()
                      .Name("radalign_fit_samples")
                      .Help("Samples per successful fit (over all tracks).")
                      .Register(*registry_)
                      .Add({}, Decades(10, 1e7));
  fit_evaluations_ = &BuildHistogram()
                          .Name("radalign_fit_evaluations")
                          .Help("Objective evaluations per successful fit.")
                          .Register(*registry_)
                          .Add({}, Decades(1, 1e7));
  simulate_runs_ = &BuildHistogram()
                        .Name("radalign_simulate_runs")
                        .Help("Monte Carlo runs per successful simulation.")
                        .Register(*registry_)
                        .Add({}, Decades(1, 1e5));
  auto& in_flight = BuildGauge()
                        .Name("radalign_requests_in_flight")
                        .Help("Fit and Simulate requests accepted and not yet answered.")
                        .Register(*registry_);
  auto& stages = BuildHistogram()
                     .Name("radalign_request_stage_seconds")
                     .Help(
                         "Time per request in each stage: decode (bytes to message), compute "
                         "(validate and fit or simulate), encode (message to bytes).")
                     .Register(*registry_);
  for (int t = 0; t < kTransports; ++t) {
    const std::string transport(TransportName(Transport(t)));
    in_flight_[t] = &in_flight.Add({{"transport", transport}});
    for (int s = 0; s < 3; ++s) {
      stage_seconds_[t][s] = &stages.Add(
          {{"transport", transport}, {"stage", std::string(kStageNames[s])}}, StageBuckets());
    }
  }
}

void Metrics::GrpcStarted(ApiMethod method) {
  grpc_started_[static_cast<int>(method)]->Increment();
  grpc_received_[static_cast<int>(method)]->Increment();
}

void Metrics::GrpcHandled(ApiMethod method, grpc::StatusCode code, double seconds,
                          bool sent_message) {
  const int m = static_cast<int>(method);
  const int c = static_cast<int>(code);
  if (c >= 0 && c < api::kCanonicalCodes) {
    grpc_handled_[m][c]->Increment();
  } else {
    grpc_handled_family_
        ->Add({{"grpc_service", std::string(kGrpcServiceName)},
               {"grpc_method", std::string(ApiMethodName(method))},
               {"grpc_type", "unary"},
               {"grpc_code", std::string(api::CanonicalCodeLabel(c))}})
        .Increment();
  }
  grpc_seconds_[m]->Observe(seconds);
  if (sent_message) grpc_sent_[m]->Increment();
}

void Metrics::HttpHandled(HttpMethod method, HttpRoute route, int status, double seconds) {
  const int r = static_cast<int>(route);
  const int m = static_cast<int>(method);
  const prometheus::Labels labels = {{"method", std::string(HttpMethodName(method))},
                                     {"route", std::string(HttpRoutePath(route))}};
  const auto s =
      std::find(kHttpStatuses.begin(), kHttpStatuses.end(), status) - kHttpStatuses.begin();
  prometheus::Counter* counter = nullptr;
  if (s < static_cast<std::ptrdiff_t>(kHttpStatuses.size())) {
    counter = http_requests_[r][m][s].load(std::memory_order_acquire);
    if (counter == nullptr) {
      prometheus::Labels with_code = labels;
      with_code.emplace("code", std::to_string(status));
      counter = &http_requests_family_->Add(with_code);  // returns the same series every time
      http_requests_[r][m][s].store(counter, std::memory_order_release);
    }
  } else {
    prometheus::Labels with_code = labels;
    with_code.emplace("code", std::to_string(status));
    counter = &http_requests_family_->Add(with_code);
  }
  counter->Increment();

  prometheus::Histogram* histogram = http_seconds_[r][m].load(std::memory_order_acquire);
  if (histogram == nullptr) {
    histogram = &http_duration_family_->Add(labels, LatencyBuckets());
    http_seconds_[r][m].store(histogram, std::memory_order_release);
  }
  histogram->Observe(seconds);
}

void Metrics::Record(Transport transport, ApiMethod method, const CallReport& report, bool ok) {
  const auto& stages = stage_seconds_[static_cast<int>(transport)];
  const double seconds[3] = {report.decode_s, report.compute_s, report.encode_s};
  for (int s = 0; s < report.stages && s < 3; ++s) stages[s]->Observe(seconds[s]);
  if (!ok) return;
  if (method == ApiMethod::kFit) {
    fit_samples_->Observe(static_cast<double>(report.samples));
    fit_evaluations_->Observe(static_cast<double>(report.evaluations));
  } else {
    simulate_runs_->Observe(static_cast<double>(report.runs));
  }
}

std::string Metrics::Serialize() const {
  return prometheus::TextSerializer().Serialize(registry_->Collect());
}

}  // namespace radalign::service
