// The adapters' whole per-request work as pure functions, bytes in and bytes out: decode, compute
// (ComputeFit / ComputeSimulate), encode, with each stage timed into the CallReport. The gRPC
// adapter decodes binary protobuf, the HTTP adapter proto3 JSON (api::ParseJsonAs); both run these
// on the worker pool, and the tests call them without a server.
#pragma once

#include <grpcpp/support/byte_buffer.h>

#include <string>
#include <string_view>

#include "api/error.h"
#include "service/call.h"
#include "service/routes.h"

namespace radalign::service {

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
