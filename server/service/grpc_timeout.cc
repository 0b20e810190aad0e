#include "service/grpc_timeout.h"

#include <cstdint>

namespace radalign::service {

std::optional<std::chrono::nanoseconds> ParseGrpcTimeout(std::string_view value) {
  if (value.size() < 2 || value.size() > 9) return std::nullopt;
  std::int64_t count = 0;
  for (const char c : value.substr(0, value.size() - 1)) {
    if (c < '0' || c > '9') return std::nullopt;
    count = count * 10 + (c - '0');
  }
  using std::chrono::duration_cast;
  using std::chrono::nanoseconds;
  switch (value.back()) {
    case 'H':
      return duration_cast<nanoseconds>(std::chrono::hours(count));
    case 'M':
      return duration_cast<nanoseconds>(std::chrono::minutes(count));
    case 'S':
      return duration_cast<nanoseconds>(std::chrono::seconds(count));
    case 'm':
      return duration_cast<nanoseconds>(std::chrono::milliseconds(count));
    case 'u':
      return duration_cast<nanoseconds>(std::chrono::microseconds(count));
    case 'n':
      return nanoseconds(count);
    default:
      return std::nullopt;
  }
}

}  // namespace radalign::service
