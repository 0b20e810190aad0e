// --grpc HOST:PORT: radalign.v1.AlignmentService and grpc.health.v1.Health, over TLS when a --tls-*
// flag is given (SslCredentials), with the bearer token in every call's metadata.
#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <stop_token>
#include <string>
#include <thread>
#include <utility>

#include "grpc/health/v1/health.grpc.pb.h"
#include "radalign/v1/alignment.grpc.pb.h"
#include "transport.h"

namespace radalign::client {
namespace {

// How often a call in flight looks at the cancel flag (Ctrl-C).
constexpr std::chrono::milliseconds kCancelPollPeriod{50};

class GrpcTransport final : public Transport {
 public:
  GrpcTransport(std::string address, double deadline_s, const Credentials& credentials)
      : address_(std::move(address)), deadline_s_(deadline_s), token_(credentials.token) {
    grpc::ChannelArguments args;
    // A Simulate response with run 0's tracks, or a Fit with residuals, passes gRPC's 4 MiB
    // default; the client takes what its server chose to send.
    args.SetMaxReceiveMessageSize(-1);
    std::shared_ptr<grpc::ChannelCredentials> channel_credentials =
        grpc::InsecureChannelCredentials();
    if (credentials.tls) {
      grpc::SslCredentialsOptions ssl;
      ssl.pem_root_certs = credentials.ca_pem;  // empty: gRPC's default roots
      ssl.pem_cert_chain = credentials.cert_pem;
      ssl.pem_private_key = credentials.key_pem;
      channel_credentials = grpc::SslCredentials(ssl);
    }
    channel_ = grpc::CreateCustomChannel(address_, channel_credentials, args);
    alignment_ = v1::AlignmentService::NewStub(channel_);
    health_ = grpc::health::v1::Health::NewStub(channel_);
  }

  api::Result<v1::FitResponse> Fit(const v1::FitRequest& request) override {
    grpc::ClientContext context;
    SetDeadline(context);
    v1::FitResponse response;
    const grpc::Status status = alignment_->Fit(&context, request, &response);
    if (!status.ok()) return ToError(status);
    return response;
  }

  api::Result<v1::SimulateResponse> Simulate(const v1::SimulateRequest& request,
                                             const api::SimulateControl& control) override {
    grpc::ClientContext context;
    SetDeadline(context);
    v1::SimulateResponse response;
    grpc::Status status;
    {
      CancelWatch watch(control.cancel, context);
      status = alignment_->Simulate(&context, request, &response);
    }
    if (!status.ok()) return ToError(status);
    return response;
  }

  api::Result<HealthReport> Health() override {
    grpc::ClientContext context;
    SetDeadline(context);
    grpc::health::v1::HealthCheckRequest request;  // service "": the server as a whole
    grpc::health::v1::HealthCheckResponse response;
    const grpc::Status status = health_->Check(&context, request, &response);
    if (!status.ok()) return ToError(status);
    const std::string name =
        grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
    return HealthReport{
        response.status() == grpc::health::v1::HealthCheckResponse::SERVING,
        address_ + ": " + (name.empty() ? "status " + std::to_string(response.status()) : name)};
  }

 private:
  // Cancels `context` when `*cancel` becomes true, until destroyed.
  class CancelWatch {
   public:
    CancelWatch(const std::atomic<bool>* cancel, grpc::ClientContext& context) {
      if (cancel == nullptr) return;
      thread_ = std::jthread([this, cancel, &context](std::stop_token stop) {
        std::unique_lock lock(mutex_);
        while (!stop.stop_requested()) {
          if (cancel->load()) {
            context.TryCancel();
            return;
          }
          wake_.wait_for(lock, stop, kCancelPollPeriod, [] { return false; });
        }
      });
    }

   private:
    std::mutex mutex_;
    std::condition_variable_any wake_;
    std::jthread thread_;  // last: joined before the members it uses are destroyed
  };

  // And the token: every call goes through here first.
  void SetDeadline(grpc::ClientContext& context) const {
    if (!token_.empty()) context.AddMetadata("authorization", "Bearer " + token_);
    if (deadline_s_ <= 0) return;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::duration_cast<std::chrono::system_clock::duration>(
                             std::chrono::duration<double>(deadline_s_)));
  }

  api::Error ToError(const grpc::Status& status) const {
    std::string message = status.error_message();
    if (status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
      message += " (--deadline-s " + FormatSeconds(deadline_s_) + ")";
    }
    return ErrorFromGrpcCode(status.error_code(), std::move(message), "--grpc " + address_);
  }

  std::string address_;
  double deadline_s_;
  std::string token_;  // empty: none sent
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::AlignmentService::Stub> alignment_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

}  // namespace

api::Result<std::unique_ptr<Transport>> MakeGrpcTransport(const TransportSpec& spec,
                                                          Credentials credentials) {
  if (spec.address.empty())
    return api::InvalidArgument("--grpc: empty address, expected HOST:PORT");
  return std::unique_ptr<Transport>(
      std::make_unique<GrpcTransport>(spec.address, spec.deadline_s, credentials));
}

}  // namespace radalign::client
