// The one protocol-neutral error of the API layer. The gRPC and HTTP adapters each map it once
// (STYLE.md "Service"); the message is one line that names the offending field in proto field
// names and the reason, e.g. "tracks[2].sin_phi_b[17]: |value| > 1".
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace radalign::api {

// The gRPC canonical codes (grpc/status.h, google/rpc/code.proto) that radalign raises, with
// their meanings. Each value is the code's number, so a transport maps it without a table.
enum class ErrorCode {
  kCancelled = 1,          // stopped on request
  kInvalidArgument = 3,    // malformed request: bad JSON, a field out of its domain
  kDeadlineExceeded = 4,   // the caller's deadline passed before the work finished
  kNotFound = 5,           // e.g. a request file or an HTTP route that does not exist
  kResourceExhausted = 8,  // over a configured limit (Limits, the body size) or the queue full
  kFailedPrecondition =
      9,                  // well-formed but cannot be fitted (too few samples, degenerate geometry)
  kUnimplemented = 12,    // the operation, transport or HTTP method is not available
  kInternal = 13,         // a failure that is not the caller's fault
  kUnavailable = 14,      // the server takes no calls now (draining); retry on another replica
  kUnauthenticated = 16,  // no bearer token, or not one of the server's (--auth-tokens-file)
};

// The canonical codes are numbered 0 (OK) to 16 (UNAUTHENTICATED).
inline constexpr int kCanonicalCodes = 17;
// "INVALID_ARGUMENT" for 3, ...: the canonical name as gRPC spells it; "UNKNOWN" outside [0, 17).
std::string_view CanonicalCodeName(int code);
// "InvalidArgument" for 3, "Canceled" for 1, ...: Go's codes.Code.String(), which
// go-grpc-prometheus puts in its grpc_code label; "Unknown" outside [0, 17).
std::string_view CanonicalCodeLabel(int code);
inline std::string_view ErrorCodeName(ErrorCode code) {
  return CanonicalCodeName(static_cast<int>(code));
}

// Where HTTP has a status more precise than the code's own (405, 413, 415, 408, 414, 431); gRPC
// sends the code alone. Only a transport sets it, for its own refusals of a request.
enum class HttpStatusHint {
  kNone,
  kMethodNotAllowed,      // 405, kUnimplemented: the route exists, not with this method
  kPayloadTooLarge,       // 413, kResourceExhausted: the body is over the limit
  kUnsupportedMediaType,  // 415, kInvalidArgument: the body is not declared JSON
  kRequestTimeout,        // 408, kDeadlineExceeded: the body did not arrive in time
  kUriTooLong,            // 414, kResourceExhausted: the request line is over the header limit
  kHeaderFieldsTooLarge,  // 431, kResourceExhausted: the header is over the header limit
};

struct Error {
  ErrorCode code = ErrorCode::kInternal;
  std::string message;
  HttpStatusHint http_hint = HttpStatusHint::kNone;
};

inline Error InvalidArgument(std::string message) {
  return {ErrorCode::kInvalidArgument, std::move(message)};
}
inline Error ResourceExhausted(std::string message) {
  return {ErrorCode::kResourceExhausted, std::move(message)};
}

// A value or the error that stopped it; the API's return type.
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : state_(std::in_place_index<0>, std::move(value)) {}      // NOLINT: implicit
  Result(Error error) : state_(std::in_place_index<1>, std::move(error)) {}  // NOLINT: implicit

  bool ok() const { return state_.index() == 0; }
  const T& value() const& { return std::get<0>(state_); }
  T& value() & { return std::get<0>(state_); }
  T&& value() && { return std::get<0>(std::move(state_)); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }
  const T& operator*() const& { return value(); }
  // Only when !ok().
  const Error& error() const { return std::get<1>(state_); }

 private:
  std::variant<T, Error> state_;
};

}  // namespace radalign::api
