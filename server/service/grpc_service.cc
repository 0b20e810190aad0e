#include "service/grpc_service.h"

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "service/error_mapping.h"
#include "service/handlers.h"
#include "service/routes.h"

namespace radalign::service {
namespace {

// gRPC's retry pushback (gRFC A6): how long the client should wait before it retries.
constexpr std::string_view kRetryPushbackHeader = "grpc-retry-pushback-ms";

using Handler = api::Result<grpc::ByteBuffer> (*)(const grpc::ByteBuffer&, CallToken&,
                                                  const ComputeOptions&, CallReport*);

// gRPC gives the deadline on the system clock; the token runs on the steady one.
Clock::time_point SteadyDeadline(std::chrono::system_clock::time_point deadline) {
  const auto now = std::chrono::system_clock::now();
  if (deadline >= now + std::chrono::hours(24 * 365)) return Clock::time_point::max();
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(deadline - now);
}

class Reactor final : public grpc::ServerUnaryReactor {
 public:
  Reactor(std::shared_ptr<CallToken> token, grpc::ByteBuffer* response, WorkerPool* pool)
      : token_(std::move(token)), response_(response), pool_(pool) {}
  void OnCancel() override {
    token_->Cancel();
    pool_->Wake();
  }
  void OnDone() override {
    // The answer has been sent: its bytes go before the memory is handed back.
    response_->Clear();
    HandBackMemoryAfter(report_);
    delete this;
  }
  // Before Finish: what the call did, for OnDone.
  void Keep(const CallReport& report) { report_ = report; }

 private:
  std::shared_ptr<CallToken> token_;  // in flight until gRPC is done with the call
  grpc::ByteBuffer* response_;        // the call's, valid until OnDone returns
  WorkerPool* pool_;
  CallReport report_;
};

struct Call {
  const ServiceContext* context;
  ApiMethod method;
  Clock::time_point start;
  std::string peer;
  Reactor* reactor;
};

void Finish(const Call& call, grpc::Status status, const CallReport& report) {
  // A call torn down while the server drains (its message never arrived, or gRPC cancelled it)
  // is answered as the drain answers, not as if its client had cancelled.
  if (status.error_code() == grpc::StatusCode::CANCELLED && !call.context->ready.load()) {
    status = ToGrpcStatus(ShuttingDown());
  }
  const double seconds = SecondsSince(call.start);
  call.context->metrics.GrpcHandled(call.method, status.error_code(), seconds, status.ok());
  call.context->metrics.in_flight(Transport::kGrpc).Decrement();
  if (call.context->log.enabled()) {
    LogLine line;
    line.Add("transport", "grpc")
        .Add("method", ApiMethodName(call.method))
        .Add("code", GrpcCodeName(status.error_code()))
        .AddMs("duration_ms", seconds);
    if (call.method == ApiMethod::kFit) {
      line.Add("samples", report.samples).Add("evaluations", report.evaluations);
    } else {
      line.Add("runs", report.runs);
    }
    line.Add("bytes_in", static_cast<long long>(report.request_bytes))
        .Add("bytes_out", static_cast<long long>(report.response_bytes))
        .Add("peer", call.peer);
    if (!status.ok()) line.Add("error", status.error_message());
    call.context->log.Write(line);
  }
  call.reactor->Keep(report);
  call.reactor->Finish(status);
}

// The bearer token of the call's metadata, when the server asks for one.
std::optional<api::Error> Unauthenticated(const ServiceContext& context,
                                          const grpc::CallbackServerContext& server_context) {
  if (context.tokens == nullptr) return std::nullopt;
  const auto& metadata = server_context.client_metadata();
  const auto found = metadata.find("authorization");
  if (found == metadata.end()) return context.tokens->Check({});
  return context.tokens->Check(std::string_view(found->second.data(), found->second.size()));
}

grpc::ServerUnaryReactor* Start(const ServiceContext& context, ApiMethod method,
                                grpc::CallbackServerContext* server_context,
                                const grpc::ByteBuffer* request, grpc::ByteBuffer* response,
                                Handler handler) {
  auto token = context.in_flight.Begin(SteadyDeadline(server_context->deadline()));
  auto* reactor = new Reactor(token, response, &context.pool);
  const Call call{&context, method, Clock::now(), server_context->peer(), reactor};
  context.metrics.GrpcStarted(method);
  context.metrics.in_flight(Transport::kGrpc).Increment();

  if (const auto refused = Unauthenticated(context, *server_context)) {
    server_context->AddTrailingMetadata("www-authenticate", std::string(kBearerChallenge));
    Finish(call, ToGrpcStatus(*refused), CallReport{});
    return reactor;
  }

  const auto refuse = [&](const api::Error& error, int retry_after_ms) {
    if (retry_after_ms > 0) {
      server_context->AddTrailingMetadata(std::string(kRetryPushbackHeader),
                                          std::to_string(retry_after_ms));
    }
    Finish(call, ToGrpcStatus(error), CallReport{});
  };
  const bool study = method == ApiMethod::kSimulate;
  AdmissionDecision admitted =
      Admit(context.admission, context.compute.limits, AdmissionCost(method, *request), study);
  if (admitted.error) {
    refuse(*admitted.error, admitted.retry_after_ms);
    return reactor;
  }
  // The drain's answer, if it gives up on the call; the reactor lives until one Finish.
  token->SetAbandon([call] { Finish(call, ToGrpcStatus(ShuttingDown()), CallReport{}); });
  // The request and response buffers stay valid until Finish.
  const bool queued = context.pool.TrySubmit(
      [call, token, request, response, handler, ticket = std::move(admitted.ticket)] {
        CallReport report;
        auto result = handler(*request, *token, call.context->compute, &report);
        call.context->metrics.Record(Transport::kGrpc, call.method, report, result.ok());
        if (!token->ClaimAnswer()) return;  // the drain has answered it (and freed the buffers)
        if (!result.ok()) return Finish(call, ToGrpcStatus(result.error()), report);
        response->Swap(&result.value());
        Finish(call, grpc::Status::OK, report);
      },
      study ? Lane::kStudy : Lane::kFit, token->flag());
  if (!queued) {
    refuse(ServerBusy(context.pool.threads(), context.pool.max_queued()), kQueueFullRetryAfterMs);
  }
  return reactor;
}

}  // namespace

grpc::ServerUnaryReactor* AlignmentService::Fit(grpc::CallbackServerContext* call,
                                                const grpc::ByteBuffer* request,
                                                grpc::ByteBuffer* response) {
  return Start(context_, ApiMethod::kFit, call, request, response, &GrpcFit);
}

grpc::ServerUnaryReactor* AlignmentService::Simulate(grpc::CallbackServerContext* call,
                                                     const grpc::ByteBuffer* request,
                                                     grpc::ByteBuffer* response) {
  return Start(context_, ApiMethod::kSimulate, call, request, response, &GrpcSimulate);
}

}  // namespace radalign::service
