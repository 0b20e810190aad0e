// The one protocol-neutral error of the API layer. The gRPC and HTTP adapters each map ErrorCode
// once (STYLE.md "Service"); the message is one line that names the offending field in proto field
// names and the reason, e.g. "tracks[2].sin_phi_b[17]: |value| > 1".
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace radalign::api {

// A subset of the gRPC canonical codes, with their meanings.
enum class ErrorCode {
  kInvalidArgument,     // malformed request: bad JSON, a field out of its domain
  kFailedPrecondition,  // well-formed but cannot be fitted (too few samples, degenerate geometry)
  kResourceExhausted,   // the request is over a configured limit (Limits)
  kDeadlineExceeded,    // the caller's deadline passed before the work finished
  kCancelled,           // stopped on request
  kUnimplemented,       // the operation or transport is not available
  kInternal,            // a failure that is not the caller's fault
  kNotFound,            // e.g. a request file or an HTTP route that does not exist
};

// The canonical upper-case name ("INVALID_ARGUMENT", ...), as gRPC spells it.
std::string_view ErrorCodeName(ErrorCode code);

struct Error {
  ErrorCode code = ErrorCode::kInternal;
  std::string message;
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
