// The one mapping of api::Error per transport (STYLE.md "Service", API.md "Errors"): ToGrpcStatus
// and ToHttpReply. An api::ErrorCode's value is its gRPC code's number; the HTTP status follows
// from the code, or from the error's HttpStatusHint where HTTP has a more precise status.
//
//   api code             gRPC status             HTTP
//   kInvalidArgument     INVALID_ARGUMENT (3)    400 (415 kUnsupportedMediaType)
//   kFailedPrecondition  FAILED_PRECONDITION (9) 400
//   kResourceExhausted   RESOURCE_EXHAUSTED (8)  429 (413 kPayloadTooLarge)
//   kDeadlineExceeded    DEADLINE_EXCEEDED (4)   504 (408 kRequestTimeout)
//   kCancelled           CANCELLED (1)           503: over HTTP only the server cancels (draining)
//   kUnimplemented       UNIMPLEMENTED (12)      501 (405 kMethodNotAllowed, with Allow)
//   kInternal            INTERNAL (13)           500
//   kNotFound            NOT_FOUND (5)           404
//   kUnavailable         UNAVAILABLE (14)        503
//   kUnauthenticated     UNAUTHENTICATED (16)    401 (with WWW-Authenticate: Bearer)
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

// The same number (static_asserts in error_mapping.cc).
grpc::StatusCode GrpcCode(api::ErrorCode code);
// "INVALID_ARGUMENT", ...: the canonical name, for logs.
inline std::string_view GrpcCodeName(grpc::StatusCode code) {
  return api::CanonicalCodeName(static_cast<int>(code));
}

// The status of the code alone (the table above without the hints).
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

// An HTTP error answer; its Content-Type is application/json.
struct HttpErrorReply {
  int status = 500;
  std::string body;   // ErrorBody of the error's gRPC code and message
  std::string allow;  // the Allow header: set on a 405 only
};

// `allow`: the methods of the route, for a 405 (kMethodNotAllowed).
HttpErrorReply ToHttpReply(const api::Error& error, std::string_view allow = {});

// {"code": <gRPC code number>, "message": "...", "details": [...]}, compact, "details" always
// present.
std::string ErrorBody(grpc::StatusCode code, std::string_view message);

}  // namespace radalign::service
