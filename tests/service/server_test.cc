// One radalign-server in-process on free loopback ports: a real gRPC call and a real HTTP request
// give the API layer's answer, and a graceful shutdown cancels a Monte Carlo that outlives the
// drain time.
#include "service/server.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <chrono>
#include <future>
#include <memory>
#include <string>

#include "api/alignment_api.h"
#include "api/json/json.h"
#include "common/api_vectors.h"
#include "radalign/v1/alignment.grpc.pb.h"
#include "service/options.h"

namespace radalign::service {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
using tcp = boost::asio::ip::tcp;

using testing::VectorRequest;

std::unique_ptr<Server> StartServer(ServerOptions options = {}) {
  options.grpc_listen = "127.0.0.1:0";
  options.http_listen = "127.0.0.1:0";
  options.workers = 2;
  options.log_requests = false;
  auto server = Server::Start(options);
  EXPECT_TRUE(server.ok()) << server.error().message;
  return server.ok() ? std::move(server).value() : nullptr;
}

struct HttpAnswer {
  int status = 0;
  std::string content_type;
  std::string body;
};

HttpAnswer HttpCall(const std::string& address, http::verb method, const std::string& target,
                    const std::string& body = "") {
  const auto host_port = SplitHostPort(address, "address");
  boost::asio::io_context ioc;
  tcp::resolver resolver(ioc);
  beast::tcp_stream stream(ioc);
  stream.expires_after(std::chrono::seconds(10));
  stream.connect(resolver.resolve(host_port->host, host_port->port));
  http::request<http::string_body> request{method, target, 11};
  request.set(http::field::host, host_port->host);
  if (!body.empty()) {
    request.set(http::field::content_type, "application/json");
    request.body() = body;
  }
  request.prepare_payload();
  http::write(stream, request);
  beast::flat_buffer buffer;
  http::response<http::string_body> response;
  http::read(stream, buffer, response);
  return {static_cast<int>(response.result_int()), std::string(response[http::field::content_type]),
          response.body()};
}

TEST(Server, OneRealCallOverEachTransportGivesTheApiLayersAnswer) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  const v1::FitRequest request = VectorRequest("fit_noisy_raw.json");
  auto expected = api::Fit(request);
  ASSERT_TRUE(expected.ok()) << expected.error().message;

  auto channel = grpc::CreateChannel(server->grpc_address(), grpc::InsecureChannelCredentials());
  auto stub = v1::AlignmentService::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  v1::FitResponse from_grpc;
  const grpc::Status status = stub->Fit(&context, request, &from_grpc);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(from_grpc.SerializeAsString(), expected->SerializeAsString());

  auto json = api::PrintJson(request, api::JsonStyle::kCompact);
  ASSERT_TRUE(json.ok());
  const HttpAnswer answer =
      HttpCall(server->http_address(), http::verb::post, "/v1/alignment:fit", *json);
  ASSERT_EQ(answer.status, 200) << answer.body;
  EXPECT_EQ(answer.content_type, "application/json");
  auto from_http = api::ParseJsonAs<v1::FitResponse>(answer.body);
  ASSERT_TRUE(from_http.ok()) << from_http.error().message;
  EXPECT_EQ(from_http->bias().epsilon_rad(), expected->bias().epsilon_rad());
  EXPECT_EQ(from_http->bias().tau_rad(), expected->bias().tau_rad());
  EXPECT_EQ(from_http->bias().beta_a_rad(), expected->bias().beta_a_rad());

  // A bad field over gRPC: the mapped code and the field in the message.
  v1::FitRequest bad = request;
  bad.mutable_tracks(1)->set_range_m(3, -1.0);
  grpc::ClientContext bad_context;
  v1::FitResponse ignored;
  const grpc::Status refused = stub->Fit(&bad_context, bad, &ignored);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(refused.error_message().rfind("tracks[1].range_m[3]: ", 0), 0u)
      << refused.error_message();
  EXPECT_FALSE(refused.error_details().empty());

  const HttpAnswer ready = HttpCall(server->http_address(), http::verb::get, "/readyz");
  EXPECT_EQ(ready.status, 200);
  const HttpAnswer metrics = HttpCall(server->http_address(), http::verb::get, "/metrics");
  EXPECT_EQ(metrics.status, 200);
  EXPECT_EQ(metrics.content_type, "text/plain; version=0.0.4");
  EXPECT_NE(
      metrics.body.find(
          R"(grpc_server_handled_total{grpc_code="OK",grpc_method="Fit",grpc_service="radalign.v1.AlignmentService",grpc_type="unary"} 1)"),
      std::string::npos);
  EXPECT_NE(metrics.body.find(
                R"(http_requests_total{code="200",method="POST",route="/v1/alignment:fit"} 1)"),
            std::string::npos);
  server->Shutdown(std::chrono::seconds(1));
}

TEST(Server, ShutdownCancelsAMonteCarloThatOutlivesTheDrain) {
  ServerOptions uncapped;
  uncapped.max_request_cpu_s = 0;  // so that the study is admitted
  auto server = StartServer(uncapped);
  ASSERT_NE(server, nullptr);
  auto channel = grpc::CreateChannel(server->grpc_address(), grpc::InsecureChannelCredentials());
  auto stub = v1::AlignmentService::NewStub(channel);
  v1::SimulateRequest request;
  request.set_monte_carlo_runs(100'000);  // minutes of work
  request.set_random_targets(4);
  auto call = std::async(std::launch::async, [&] {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    v1::SimulateResponse response;
    return stub->Simulate(&context, request, &response);
  });
  // Wait until the call is in flight: then /metrics shows it.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < until &&
         HttpCall(server->http_address(), http::verb::get, "/metrics")
                 .body.find(R"(radalign_requests_in_flight{transport="grpc"} 1)") ==
             std::string::npos) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const auto start = std::chrono::steady_clock::now();
  server->Shutdown(std::chrono::milliseconds(100));
  const double shutdown_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const grpc::Status status = call.get();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
  // Not a timing assertion: without the cancellation the shutdown would wait for minutes.
  EXPECT_LT(shutdown_s, 30.0);
}

}  // namespace
}  // namespace radalign::service
