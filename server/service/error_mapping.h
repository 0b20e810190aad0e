// The one mapping of api::Error per transport (STYLE.md "Service", API.md "Errors").
//
//   api code             gRPC status            HTTP
//   kInvalidArgument     INVALID_ARGUMENT (3)   400
//   kFailedPrecondition  FAILED_PRECONDITION (9) 400
//   kResourceExhausted   RESOURCE_EXHAUSTED (8) 429 (413 when the body is over the limit)
//   kDeadlineExceeded    DEADLINE_EXCEEDED (4)  504
//   kCancelled           CANCELLED (1)          503: over HTTP only the server cancels (draining)
//   kUnimplemented       UNIMPLEMENTED (12)     501
//   kInternal            INTERNAL (13)          500
//   kNotFound            NOT_FOUND (5)          404
//
// Both transports carry a google.rpc.Status: over gRPC as the status details
// (grpc-status-details-bin), over HTTP as the body {"code", "message", "details"}. An
// INVALID_ARGUMENT whose message starts with a field path ("tracks[2].sin_phi_b[17]: |value| > 1")
// gets a google.rpc.BadRequest detail with that field and the reason.
#pragma once

#include <grpcpp/support/status.h>

#include <optional>
#include <string>
#include <string_view>

#include "api/error.h"
#include "google/rpc/status.pb.h"

namespace radalign::service {

grpc::StatusCode GrpcCode(api::ErrorCode code);
int HttpStatus(api::ErrorCode code);

struct FieldViolation {
  std::string field;        // "tracks[2].sin_phi_b[17]"
  std::string description;  // "|value| > 1"
};

// The field path at the head of "path: reason", if the message has one.
std::optional<FieldViolation> SplitFieldViolation(std::string_view message);

// google.rpc.Status with the BadRequest detail where it applies.
google::rpc::Status RpcStatus(grpc::StatusCode code, std::string_view message);

grpc::Status ToGrpcStatus(const api::Error& error);

// An HTTP error answer: the status line's code and the JSON body.
struct HttpError {
  int http_status = 500;
  grpc::StatusCode code = grpc::StatusCode::INTERNAL;
  std::string message;
};

HttpError ToHttpError(const api::Error& error);

// {"code": <gRPC code number>, "message": "...", "details": [...]}, compact, "details" always
// present.
std::string ErrorBody(grpc::StatusCode code, std::string_view message);

}  // namespace radalign::service
