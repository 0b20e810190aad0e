#include "service/error_mapping.h"

#include <google/protobuf/util/json_util.h>

#include <cctype>
#include <string>

#include "google/rpc/error_details.pb.h"

namespace radalign::service {

grpc::StatusCode GrpcCode(api::ErrorCode code) {
  switch (code) {
    case api::ErrorCode::kInvalidArgument:
      return grpc::StatusCode::INVALID_ARGUMENT;
    case api::ErrorCode::kFailedPrecondition:
      return grpc::StatusCode::FAILED_PRECONDITION;
    case api::ErrorCode::kResourceExhausted:
      return grpc::StatusCode::RESOURCE_EXHAUSTED;
    case api::ErrorCode::kDeadlineExceeded:
      return grpc::StatusCode::DEADLINE_EXCEEDED;
    case api::ErrorCode::kCancelled:
      return grpc::StatusCode::CANCELLED;
    case api::ErrorCode::kUnimplemented:
      return grpc::StatusCode::UNIMPLEMENTED;
    case api::ErrorCode::kInternal:
      return grpc::StatusCode::INTERNAL;
    case api::ErrorCode::kNotFound:
      return grpc::StatusCode::NOT_FOUND;
  }
  return grpc::StatusCode::UNKNOWN;
}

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
      return 503;
    case api::ErrorCode::kUnimplemented:
      return 501;
    case api::ErrorCode::kInternal:
      return 500;
    case api::ErrorCode::kNotFound:
      return 404;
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

HttpError ToHttpError(const api::Error& error) {
  return {HttpStatus(error.code), GrpcCode(error.code), error.message};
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
