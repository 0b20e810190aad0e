#include "service/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>
#include <sys/resource.h>

#include <algorithm>
#include <limits>
#include <thread>

#include "service/grpc_service.h"
#include "service/http_server.h"
#include "service/request_log.h"

namespace radalign::service {
namespace {

// After the drain time, how long the cancelled requests get to answer.
constexpr std::chrono::seconds kCancelGrace{5};

// gRPC 1.51 has no connection cap, and its acceptor stops for good after one EMFILE
// (README "Connections"): the HTTP cap leaves it most of the descriptors.
constexpr int kDefaultMaxHttpConnections = 10'000;
constexpr int kDescriptorsPerHttpShare = 3;  // HTTP by default: a third of the limit at most

int MaxHttpConnections(const ServerOptions& options) {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur == RLIM_INFINITY) {
    return options.max_http_connections > 0 ? options.max_http_connections
                                            : kDefaultMaxHttpConnections;
  }
  const auto share = static_cast<long long>(limit.rlim_cur) / kDescriptorsPerHttpShare;
  if (options.max_http_connections == 0) {
    return static_cast<int>(std::clamp<long long>(share, 1, kDefaultMaxHttpConnections));
  }
  if (options.max_http_connections > share) {
    LogEvent("warning", "--max-http-connections " + std::to_string(options.max_http_connections) +
                            " is over a third of the descriptor limit (" +
                            std::to_string(limit.rlim_cur) +
                            "): gRPC stops accepting for good if descriptors run out");
  }
  return options.max_http_connections;
}

int MillisecondsArg(double seconds) {
  return static_cast<int>(std::min<double>(seconds * 1e3, std::numeric_limits<int>::max()));
}

// Connections that hold a descriptor and no call are closed; clients that ping too often are
// told off (GOAWAY after two strikes); gRPC's buffers are bounded by one quota.
void SetConnectionLimits(const ServerOptions& options, grpc::ServerBuilder* builder) {
  builder->AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS,
                              MillisecondsArg(options.grpc_max_connection_idle_s));
  builder->AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS,
                              MillisecondsArg(options.grpc_max_connection_age_s));
  builder->AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS,
                              MillisecondsArg(options.grpc_max_connection_age_grace_s));
  // A connection that has not finished its HTTP/2 preface in the header time is closed.
  builder->AddChannelArgument(GRPC_ARG_SERVER_HANDSHAKE_TIMEOUT_MS,
                              MillisecondsArg(options.header_timeout_s));
  constexpr int kMinPingIntervalMs = 10'000;  // a client's keepalive time may be as short
  builder->AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                              kMinPingIntervalMs);
  builder->AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 2);
  grpc::ResourceQuota quota("radalign-grpc");
  quota.Resize(static_cast<std::size_t>(options.grpc_memory_quota_bytes));
  builder->SetResourceQuota(quota);
}

}  // namespace

Server::Server(const ServerOptions& options)
    : options_(options),
      log_(options.log_requests),
      pool_(options.workers, static_cast<std::size_t>(options.max_queued)),
      context_{pool_, in_flight_, metrics_, log_, compute_, ready_} {
  compute_.simulate_threads = options.simulate_threads;
}

api::Result<std::unique_ptr<Server>> Server::Start(const ServerOptions& options) {
  auto grpc_target = SplitHostPort(options.grpc_listen, "--grpc-listen");
  if (!grpc_target.ok()) return grpc_target.error();
  auto http_target = SplitHostPort(options.http_listen, "--http-listen");
  if (!http_target.ok()) return http_target.error();

  std::unique_ptr<Server> server(new Server(options));

  // Without these calls Debian's --as-needed link drops grpc++_reflection, and health stays off.
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  server->service_ = std::make_unique<AlignmentService>(server->context_);
  grpc::ServerBuilder builder;
  int grpc_port = 0;
  builder.AddListeningPort(options.grpc_listen, grpc::InsecureServerCredentials(), &grpc_port);
  builder.SetMaxReceiveMessageSize(static_cast<int>(options.max_message_bytes));
  // gRPC sets SO_REUSEPORT by default, which would let a second server share the port silently.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  SetConnectionLimits(options, &builder);
  builder.RegisterService(server->service_.get());
  server->grpc_server_ = builder.BuildAndStart();
  if (server->grpc_server_ == nullptr || grpc_port == 0) {
    server->pool_.Shutdown();
    return api::Error{api::ErrorCode::kInternal,
                      "--grpc-listen: cannot listen on " + options.grpc_listen};
  }
  server->grpc_address_ = JoinHostPort(grpc_target->host, grpc_port);

  HttpOptions http_options;
  http_options.body_limit_bytes = options.max_message_bytes;
  http_options.header_timeout =
      std::chrono::milliseconds(static_cast<long long>(options.header_timeout_s * 1e3));
  http_options.read_timeout =
      std::chrono::milliseconds(static_cast<long long>(options.read_timeout_s * 1e3));
  http_options.threads = options.http_threads;
  http_options.max_connections = MaxHttpConnections(options);
  http_options.body_bytes_in_flight = options.http_body_bytes_in_flight > 0
                                          ? options.http_body_bytes_in_flight
                                          : 4 * options.max_message_bytes;
  server->http_ = std::make_unique<HttpServer>(server->context_, http_options);
  auto http_port = server->http_->Listen(http_target->host, http_target->port);
  if (!http_port.ok()) {
    server->Shutdown(std::chrono::seconds(0));
    return api::Error{http_port.error().code, "--http-listen: " + http_port.error().message};
  }
  server->http_address_ = JoinHostPort(http_target->host, *http_port);

  server->ready_.store(true);
  server->http_->Start();
  auto* health = server->grpc_server_->GetHealthCheckService();
  health->SetServingStatus(true);
  health->SetServingStatus(std::string(kGrpcServiceName), true);
  return server;
}

Server::~Server() { Shutdown(std::chrono::seconds(0)); }

void Server::Shutdown(std::chrono::duration<double> drain) {
  if (shut_down_) return;
  shut_down_ = true;
  ready_.store(false);
  const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(drain);

  std::thread grpc_stop;
  if (grpc_server_ != nullptr) {
    grpc_server_->GetHealthCheckService()->SetServingStatus(false);
    // Refuses new calls at once, waits for those in flight until the deadline, then cancels them.
    const auto grpc_deadline =
        std::chrono::system_clock::now() +
        std::chrono::duration_cast<std::chrono::system_clock::duration>(drain);
    grpc_stop = std::thread([this, grpc_deadline] { grpc_server_->Shutdown(grpc_deadline); });
  }
  if (http_ != nullptr) http_->BeginDrain();

  if (!in_flight_.WaitIdle(until)) {
    in_flight_.CancelAll();  // a cancelled Monte Carlo stops after the run it is in
    // Bounded, so that a client slow to read its answer cannot hold the exit; what still runs on
    // the pool is joined below, and stopping the HTTP server closes its connections.
    in_flight_.WaitIdle(Clock::now() + kCancelGrace);
  }
  if (grpc_stop.joinable()) grpc_stop.join();
  pool_.Shutdown();
  if (http_ != nullptr) http_->Stop();
  http_.reset();
  grpc_server_.reset();
}

}  // namespace radalign::service
