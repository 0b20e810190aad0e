// The gRPC adapter: radalign.v1.AlignmentService on gRPC's callback API. A handler only queues the
// raw request bytes on the worker pool and returns, so gRPC's own threads never decode or fit; the
// worker runs GrpcFit / GrpcSimulate (handlers.h) and finishes the call. A full queue is
// RESOURCE_EXHAUSTED at once; the caller's deadline and cancellation reach the Monte Carlo through
// the call's token, and end as DEADLINE_EXCEEDED / CANCELLED.
#pragma once

#include <grpcpp/grpcpp.h>

#include "radalign/v1/alignment.grpc.pb.h"
#include "service/context.h"

namespace radalign::service {

class AlignmentService final
    : public v1::AlignmentService::WithRawCallbackMethod_Fit<
          v1::AlignmentService::WithRawCallbackMethod_Simulate<v1::AlignmentService::Service>> {
 public:
  explicit AlignmentService(const ServiceContext& context) : context_(context) {}

  grpc::ServerUnaryReactor* Fit(grpc::CallbackServerContext* call, const grpc::ByteBuffer* request,
                                grpc::ByteBuffer* response) override;
  grpc::ServerUnaryReactor* Simulate(grpc::CallbackServerContext* call,
                                     const grpc::ByteBuffer* request,
                                     grpc::ByteBuffer* response) override;

 private:
  const ServiceContext& context_;
};

}  // namespace radalign::service
