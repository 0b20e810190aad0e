#include "service/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include <algorithm>
#include <thread>

#include "service/grpc_service.h"
#include "service/http_server.h"

namespace radalign::service {
namespace {

// At the end of the drain, how long the cancelled requests get to answer: this much, or a quarter
// of the drain time if that is shorter, before the drain ends.
constexpr std::chrono::seconds kCancelGrace{2};

int Workers(int workers) {
  return workers > 0 ? workers : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

AdmissionBudget Budget(const ServerOptions& options, const WorkerPool& pool) {
  return {.cpu_s = options.budget_cpu_s,
          .memory_bytes = static_cast<std::int64_t>(options.budget_memory_bytes),
          .study_share = static_cast<double>(pool.study_threads()) / pool.threads(),
          .workers = pool.threads()};
}

}  // namespace

Server::Server(const ServerOptions& options)
    : options_(options),
      log_(options.log_requests),
      pool_(Workers(options.workers), static_cast<std::size_t>(options.max_queued),
            options.fit_workers),
      admission_(Budget(options, pool_)),
      context_{pool_, admission_, in_flight_, metrics_, log_, compute_, ready_} {
  compute_.simulate_threads = options.simulate_threads;
  compute_.limits.max_request_cpu_s = options.max_request_cpu_s;
  compute_.limits.max_request_working_bytes =
      static_cast<std::int64_t>(options.max_request_memory_bytes);
  compute_.limits.max_response_bytes = static_cast<std::int64_t>(options.max_response_bytes);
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

  if (!in_flight_.WaitIdle(cancel_at)) {
    in_flight_.CancelAll();  // a cancelled Monte Carlo stops after the run it is in
    // Bounded, so that a client slow to read its answer cannot hold the exit; stopping the HTTP
    // server closes its connections.
    const auto abandon_at = cancel_at + (until - cancel_at) / 2;
    if (!in_flight_.WaitIdle(abandon_at) && in_flight_.AbandonRunning() > 0) {
      // A Fit cannot be interrupted yet: its caller gets UNAVAILABLE, written in the time left.
      std::this_thread::sleep_until(until);
    }
  }
  if (grpc_stop.joinable()) grpc_stop.join();
  const bool clean = pool_.Shutdown(until);
  if (http_ != nullptr) http_->Stop();
  if (!clean) return false;  // a worker may still touch the adapters: leave them to the exit
  http_.reset();
  grpc_server_.reset();
  return true;
}

}  // namespace radalign::service
