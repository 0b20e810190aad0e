#include "service/grpc_timeout.h"

#include <cstdint>
#include <limits>

namespace radalign::service {

std::optional<std::chrono::nanoseconds> ParseGrpcTimeout(std::string_view value) {
  if (value.size() < 2 || value.size() > 9) return std::nullopt;
  std::int64_t count = 0;
  for (const char c : value.substr(0, value.size() - 1)) {
    if (c < '0' || c > '9') return std::nullopt;
    count = count * 10 + (c - '0');
  }
  std::int64_t unit_ns = 0;
  switch (value.back()) {
    case 'H':
      unit_ns = 3'600'000'000'000;
      break;
    case 'M':
      unit_ns = 60'000'000'000;
      break;
    case 'S':
      unit_ns = 1'000'000'000;
      break;
    case 'm':
      unit_ns = 1'000'000;
      break;
    case 'u':
      unit_ns = 1'000;
      break;
    case 'n':
      unit_ns = 1;
      break;
    default:
      return std::nullopt;
  }
  // 99999999H is 11,400 years, past int64 nanoseconds: longer than kLongestGrpcTimeout is no
  // bound at all, and is held there so that now + timeout cannot overflow.
  if (count > kLongestGrpcTimeout.count() / unit_ns) return kLongestGrpcTimeout;
  return std::chrono::nanoseconds(count * unit_ns);
}

}  // namespace radalign::service
