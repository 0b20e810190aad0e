#include "service/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/resource_quota.h>
#include <grpcpp/security/server_credentials.h>
#include <sys/resource.h>

#include <algorithm>
#include <limits>
#include <thread>

#include "service/grpc_service.h"
#include "service/http_server.h"
#include "service/request_log.h"

namespace radalign::service {
namespace {

// At the end of the drain, how long the cancelled requests get to answer: this much, or a quarter
// of the drain time if that is shorter, before the drain ends.
constexpr std::chrono::seconds kCancelGrace{2};

int Workers(int workers) { return workers > 0 ? workers : UsableCores(); }

AdmissionBudget Budget(const ServerOptions& options, const WorkerPool& pool) {
  return {.cpu_s = options.budget_cpu_s,
          .memory_bytes = static_cast<std::int64_t>(options.budget_memory_bytes),
          .study_share = static_cast<double>(pool.study_threads()) / pool.threads(),
          .workers = pool.threads()};
}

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

std::shared_ptr<grpc::ServerCredentials> GrpcCredentials(const std::optional<TlsFiles>& tls) {
  if (!tls) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions ssl(
      tls->client_ca_pem.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                 : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  ssl.pem_root_certs = tls->client_ca_pem;
  ssl.pem_key_cert_pairs.push_back({tls->key_pem, tls->cert_pem});
  return grpc::SslServerCredentials(ssl);
}

HttpOptions MakeHttpOptions(const ServerOptions& options) {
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
  return http_options;
}

// Binds `server` to `address` (flag: its flag's name); the bound HOST:PORT.
api::Result<std::string> Bind(HttpServer& server, const std::string& address,
                              const std::string& flag) {
  auto target = SplitHostPort(address, flag);
  if (!target.ok()) return target.error();
  auto port = server.Listen(target->host, target->port);
  if (!port.ok()) return api::Error{port.error().code, flag + ": " + port.error().message};
  return JoinHostPort(target->host, *port);
}

}  // namespace

Server::Server(const ServerOptions& options, Security security)
    : options_(options),
      log_(options.log_requests),
      security_(std::move(security)),
      pool_(Workers(options.workers), static_cast<std::size_t>(options.max_queued),
            options.fit_workers),
      admission_(Budget(options, pool_)),
      context_{pool_, admission_, in_flight_, metrics_, log_, compute_, ready_} {
  compute_.simulate_threads = options.simulate_threads;
  compute_.limits.max_request_cpu_s = options.max_request_cpu_s;
  compute_.limits.max_request_working_bytes =
      static_cast<std::int64_t>(options.max_request_memory_bytes);
  compute_.limits.max_response_bytes = static_cast<std::int64_t>(options.max_response_bytes);
  if (security_.tokens) context_.tokens = &*security_.tokens;
}

api::Result<Security> Server::LoadSecurity(const ServerOptions& options) {
  Security security;
  if (!options.auth_tokens_file.empty()) {
    auto tokens = BearerTokens::Load(options.auth_tokens_file);
    if (!tokens.ok()) return tokens.error();
    security.tokens = std::move(tokens.value());
  }
  auto tls = ReadTlsFiles(options);
  if (!tls.ok()) return tls.error();
  if (*tls) {
    if (auto context = MakeTlsContext(**tls); !context.ok()) return context.error();
  }
  security.tls = std::move(tls.value());
  return security;
}

api::Result<std::unique_ptr<Server>> Server::Start(const ServerOptions& options) {
  auto security = LoadSecurity(options);
  if (!security.ok()) return security.error();
  return Start(options, std::move(security.value()));
}

api::Result<std::unique_ptr<Server>> Server::Start(const ServerOptions& options,
                                                   Security security) {
  for (const auto& [address, flag] : {std::pair{options.grpc_listen, "--grpc-listen"},
                                      std::pair{options.http_listen, "--http-listen"}}) {
    if (auto split = SplitHostPort(address, flag); !split.ok()) return split.error();
  }
  std::unique_ptr<Server> server(new Server(options, std::move(security)));
  if (auto failed = server->StartGrpc()) {
    server->pool_.Shutdown();
    return *failed;
  }
  if (auto failed = server->StartHttp()) {
    server->Shutdown(std::chrono::seconds(0));
    return *failed;
  }
  server->ready_.store(true);
  server->http_->Start();
  if (server->metrics_http_ != nullptr) server->metrics_http_->Start();
  auto* health = server->grpc_server_->GetHealthCheckService();
  health->SetServingStatus(true);
  health->SetServingStatus(std::string(kGrpcServiceName), true);
  return server;
}

std::optional<api::Error> Server::StartGrpc() {
  // Without these calls Debian's --as-needed link drops grpc++_reflection, and health stays off.
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  service_ = std::make_unique<AlignmentService>(context_);
  grpc::ServerBuilder builder;
  int grpc_port = 0;
  builder.AddListeningPort(options_.grpc_listen, GrpcCredentials(security_.tls), &grpc_port);
  builder.SetMaxReceiveMessageSize(static_cast<int>(options_.max_message_bytes));
  // gRPC sets SO_REUSEPORT by default, which would let a second server share the port silently.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  SetConnectionLimits(options_, &builder);
  builder.RegisterService(service_.get());
  grpc_server_ = builder.BuildAndStart();
  if (grpc_server_ == nullptr || grpc_port == 0) {
    return api::Error{api::ErrorCode::kInternal,
                      "--grpc-listen: cannot listen on " + options_.grpc_listen};
  }
  grpc_address_ = JoinHostPort(SplitHostPort(options_.grpc_listen, "")->host, grpc_port);
  return std::nullopt;
}

std::optional<api::Error> Server::StartHttp() {
  HttpOptions http_options = MakeHttpOptions(options_);
  const bool separate_metrics = !options_.metrics_listen.empty();
  http_options.metrics_route = !separate_metrics;
  http_ = std::make_unique<HttpServer>(context_, http_options);
  if (security_.tls) {
    if (auto refused = http_->SetTls(*security_.tls)) return refused;
  }
  auto bound = Bind(*http_, options_.http_listen, "--http-listen");
  if (!bound.ok()) return bound.error();
  http_address_ = std::move(bound.value());
  if (!separate_metrics) return std::nullopt;

  // Plain HTTP, with the probes beside /metrics: a kubelet or Prometheus need no client
  // certificate there.
  http_options.api_routes = false;
  http_options.metrics_route = true;
  http_options.threads = 1;
  metrics_http_ = std::make_unique<HttpServer>(context_, http_options);
  bound = Bind(*metrics_http_, options_.metrics_listen, "--metrics-listen");
  if (!bound.ok()) return bound.error();
  metrics_address_ = std::move(bound.value());
  return std::nullopt;
}

std::optional<api::Error> Server::ReloadTls() {
  if (!security_.tls || http_ == nullptr) return std::nullopt;
  auto tls = ReadTlsFiles(options_);
  if (!tls.ok()) return tls.error();
  return http_->SetTls(**tls);
}

Server::~Server() {
  // A task still running uses the adapters: it ends before they go.
  if (!Shutdown(std::chrono::seconds(0))) pool_.Shutdown();
}

bool Server::Shutdown(std::chrono::duration<double> drain) {
  if (shut_down_) return true;
  shut_down_ = true;
  ready_.store(false);
  const auto drain_steady = std::chrono::duration_cast<Clock::duration>(drain);
  const auto until = Clock::now() + drain_steady;
  const auto cancel_at = until - std::min<Clock::duration>(kCancelGrace, drain_steady / 4);

  std::thread grpc_stop;
  if (grpc_server_ != nullptr) {
    grpc_server_->GetHealthCheckService()->SetServingStatus(false);
    // Refuses new calls at once, waits for those in flight until the deadline, then cancels them;
    // ours are cancelled before (at cancel_at), so that they answer UNAVAILABLE themselves.
    const auto grpc_deadline =
        std::chrono::system_clock::now() +
        std::chrono::duration_cast<std::chrono::system_clock::duration>(drain);
    grpc_stop = std::thread([this, grpc_deadline] { grpc_server_->Shutdown(grpc_deadline); });
  }
  if (http_ != nullptr) http_->BeginDrain();
  if (metrics_http_ != nullptr) metrics_http_->BeginDrain();

  if (!in_flight_.WaitIdle(cancel_at)) {
    // A cancelled Monte Carlo stops after the run it is in, a Fit within a block of samples.
    in_flight_.CancelAll();
    // Bounded, so that a client slow to read its answer cannot hold the exit; stopping the HTTP
    // server closes its connections.
    const auto abandon_at = cancel_at + (until - cancel_at) / 2;
    if (!in_flight_.WaitIdle(abandon_at) && in_flight_.AbandonRunning() > 0) {
      // Work still running (a long Monte Carlo run): its caller gets UNAVAILABLE, written in the
      // time left.
      std::this_thread::sleep_until(until);
    }
  }
  if (grpc_stop.joinable()) grpc_stop.join();
  const bool clean = pool_.Shutdown(until);
  if (http_ != nullptr) http_->Stop();
  if (metrics_http_ != nullptr) metrics_http_->Stop();
  if (!clean) return false;  // a worker may still touch the adapters: leave them to the exit
  http_.reset();
  metrics_http_.reset();
  grpc_server_.reset();
  return true;
}

}  // namespace radalign::service
