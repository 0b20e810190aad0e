// The `grpc-timeout` header of the gRPC over HTTP/2 protocol (PROTOCOL-HTTP2.md: TimeoutValue of
// at most 8 ASCII digits, then a unit H, M, S, m, u or n), which the HTTP adapter also takes so
// that an HTTP call is bounded as a gRPC deadline bounds a gRPC call.
#pragma once

#include <chrono>
#include <optional>
#include <string_view>

namespace radalign::service {

inline constexpr std::string_view kGrpcTimeoutHeader = "grpc-timeout";

// About a century: a timeout at least this long is this long (8 digits of hours would overflow a
// deadline in nanoseconds).
inline constexpr std::chrono::nanoseconds kLongestGrpcTimeout{100LL * 365 * 24 * 3'600'000'000'000};

// The timeout, or std::nullopt when `value` is not in that format.
std::optional<std::chrono::nanoseconds> ParseGrpcTimeout(std::string_view value);

}  // namespace radalign::service
