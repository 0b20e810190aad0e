#include "service/error_mapping.h"

#include <google/protobuf/util/json_util.h>

#include <cctype>
#include <string>

#include "google/rpc/error_details.pb.h"

namespace radalign::service {

namespace {

// An api::ErrorCode is its gRPC code's number.
constexpr bool SameNumber(api::ErrorCode code, grpc::StatusCode grpc_code) {
  return static_cast<int>(code) == static_cast<int>(grpc_code);
}

}  // namespace

static_assert(SameNumber(api::ErrorCode::kCancelled, grpc::StatusCode::CANCELLED));
static_assert(SameNumber(api::ErrorCode::kInvalidArgument, grpc::StatusCode::INVALID_ARGUMENT));
static_assert(SameNumber(api::ErrorCode::kDeadlineExceeded, grpc::StatusCode::DEADLINE_EXCEEDED));
static_assert(SameNumber(api::ErrorCode::kNotFound, grpc::StatusCode::NOT_FOUND));
static_assert(SameNumber(api::ErrorCode::kResourceExhausted, grpc::StatusCode::RESOURCE_EXHAUSTED));
static_assert(SameNumber(api::ErrorCode::kFailedPrecondition,
                         grpc::StatusCode::FAILED_PRECONDITION));
static_assert(SameNumber(api::ErrorCode::kUnimplemented, grpc::StatusCode::UNIMPLEMENTED));
static_assert(SameNumber(api::ErrorCode::kInternal, grpc::StatusCode::INTERNAL));
static_assert(SameNumber(api::ErrorCode::kUnavailable, grpc::StatusCode::UNAVAILABLE));
static_assert(SameNumber(api::ErrorCode::kUnauthenticated, grpc::StatusCode::UNAUTHENTICATED));
static_assert(api::kCanonicalCodes == grpc::StatusCode::UNAUTHENTICATED + 1);

grpc::StatusCode GrpcCode(api::ErrorCode code) { return static_cast<grpc::StatusCode>(code); }

int HttpStatus(api::ErrorCode code) {
  switch (code) {
    case api::ErrorCode::kInvalidArgument:
    case api::ErrorCode::kFailedPrecondition:
      return 400;
    case api::ErrorCode::kResourceExhausted:
      return 429;
    case api::ErrorCode::kDeadlineExceeded:
      return 504;
    case api::ErrorCode::kCancelled:
    case api::ErrorCode::kUnavailable:
      return 503;
    case api::ErrorCode::kUnimplemented:
      return 501;
    case api::ErrorCode::kInternal:
      return 500;
    case api::ErrorCode::kNotFound:
      return 404;
    case api::ErrorCode::kUnauthenticated:
      return 401;
  }
  return 500;
}

namespace {

bool IsIdentifierStart(char c) { return std::isalpha(static_cast<unsigned char>(c)) || c == '_'; }
bool IsIdentifierChar(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; }

// Length of the path `name([digits])*(.name([digits])*)*` at the start of `text`, or 0.
std::size_t FieldPathLength(std::string_view text) {
  std::size_t i = 0;
  for (;;) {
    if (i >= text.size() || !IsIdentifierStart(text[i])) return 0;
    while (i < text.size() && IsIdentifierChar(text[i])) ++i;
    while (i < text.size() && text[i] == '[') {
      const std::size_t digits = i + 1;
      std::size_t j = digits;
      while (j < text.size() && std::isdigit(static_cast<unsigned char>(text[j]))) ++j;
      if (j == digits || j >= text.size() || text[j] != ']') return 0;
      i = j + 1;
    }
    if (i < text.size() && text[i] == '.') {
      ++i;
      continue;
    }
    return i;
  }
}

}  // namespace

std::optional<FieldViolation> SplitFieldViolation(std::string_view message) {
  const std::size_t length = FieldPathLength(message);
  if (length == 0 || message.substr(length, 2) != ": ") return std::nullopt;
  // "request: ..." is the JSON parser's name for the root, not a field.
  if (message.substr(0, length) == "request") return std::nullopt;
  return FieldViolation{std::string(message.substr(0, length)),
                        std::string(message.substr(length + 2))};
}

google::rpc::Status RpcStatus(grpc::StatusCode code, std::string_view message) {
  google::rpc::Status status;
  status.set_code(static_cast<int>(code));
  status.set_message(std::string(message));
  if (code == grpc::StatusCode::INVALID_ARGUMENT) {
    if (auto violation = SplitFieldViolation(message)) {
      google::rpc::BadRequest bad_request;
      auto* field = bad_request.add_field_violations();
      field->set_field(std::move(violation->field));
      field->set_description(std::move(violation->description));
      status.add_details()->PackFrom(bad_request);
    }
  }
  return status;
}

grpc::Status ToGrpcStatus(const api::Error& error) {
  const grpc::StatusCode code = GrpcCode(error.code);
  const google::rpc::Status status = RpcStatus(code, error.message);
  if (status.details_size() == 0) return grpc::Status(code, error.message);
  return grpc::Status(code, error.message, status.SerializeAsString());
}

HttpErrorReply ToHttpReply(const api::Error& error, std::string_view allow) {
  HttpErrorReply reply;
  switch (error.http_hint) {
    case api::HttpStatusHint::kNone:
      reply.status = HttpStatus(error.code);
      break;
    case api::HttpStatusHint::kMethodNotAllowed:
      reply.status = 405;
      reply.allow = std::string(allow);
      break;
    case api::HttpStatusHint::kPayloadTooLarge:
      reply.status = 413;
      break;
    case api::HttpStatusHint::kUnsupportedMediaType:
      reply.status = 415;
      break;
    case api::HttpStatusHint::kRequestTimeout:
      reply.status = 408;
      break;
    case api::HttpStatusHint::kUriTooLong:
      reply.status = 414;
      break;
    case api::HttpStatusHint::kHeaderFieldsTooLarge:
      reply.status = 431;
      break;
  }
  reply.body = ErrorBody(GrpcCode(error.code), error.message);
  return reply;
}

std::string ErrorBody(grpc::StatusCode code, std::string_view message) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;  // "details": [] when there are none
  std::string body;
  const auto printed =
      google::protobuf::util::MessageToJsonString(RpcStatus(code, message), &body, options);
  if (!printed.ok()) {
    // Only a broken type registry gets here; keep the contract's shape without details.
    google::rpc::Status plain;
    plain.set_code(static_cast<int>(code));
    plain.set_message(std::string(message));
    body.clear();
    (void)google::protobuf::util::MessageToJsonString(plain, &body, options);
  }
  return body;
}

}  // namespace radalign::service
