// The adapters' whole per-request work as pure functions, bytes in and bytes out: decode, compute
// (ComputeFit / ComputeSimulate), encode, with each stage timed into the CallReport. The gRPC
// adapter decodes binary protobuf, the HTTP adapter proto3 JSON (api::ParseJsonAs); both run these
// on the worker pool, and the tests call them without a server.
#pragma once

#include <grpcpp/support/byte_buffer.h>

#include <string>
#include <string_view>

#include "api/cost.h"
#include "api/error.h"
#include "service/call.h"
#include "service/routes.h"

namespace radalign::service {

// A request's cost from its bytes, for admission before a worker decodes it: a SimulateRequest of
// up to kDecodedForAdmissionMax_bytes (a study's request is small) is decoded here, and a
// FitRequest is sized from its bytes. Zero when they do not decode: the worker names the error.
inline constexpr std::size_t kDecodedForAdmissionMax_bytes = 1 << 20;
api::RequestCost AdmissionCost(ApiMethod method, const grpc::ByteBuffer& request);
api::RequestCost AdmissionCost(ApiMethod method, const std::string& json);

// After a large request (its estimated working set, its bytes and its answer's over 64 MiB),
// hands the freed memory back to the kernel: the worker calls it when the call is done, the
// transport again once it has sent the answer. main() has glibc keep freed memory for the speed of
// ordinary requests.
void HandBackMemoryAfter(const CallReport& report);

api::Result<grpc::ByteBuffer> GrpcFit(const grpc::ByteBuffer& request, CallToken& token,
                                      const ComputeOptions& options, CallReport* report);
api::Result<grpc::ByteBuffer> GrpcSimulate(const grpc::ByteBuffer& request, CallToken& token,
                                           const ComputeOptions& options, CallReport* report);

api::Result<std::string> JsonFit(const std::string& request, CallToken& token,
                                 const ComputeOptions& options, CallReport* report);
api::Result<std::string> JsonSimulate(const std::string& request, CallToken& token,
                                      const ComputeOptions& options, CallReport* report);
// JsonFit or JsonSimulate, as `method` says: the HTTP adapter's two API routes.
api::Result<std::string> JsonCall(ApiMethod method, const std::string& request, CallToken& token,
                                  const ComputeOptions& options, CallReport* report);

}  // namespace radalign::service
