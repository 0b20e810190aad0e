// One structured line per request on stderr, in logfmt (key=value, values with spaces quoted):
//   ts=2024-05-01T12:00:00.123Z transport=http method=POST route=/v1/alignment:fit status=200
//   code=OK duration_ms=3.412 samples=1200 evaluations=311 bytes_in=151234 bytes_out=712
// Lines are written with one write(2) each, so that concurrent requests do not interleave. Values
// come from clients too: bytes that are not printable UTF-8 are escaped (\x00, \n, \"), and a value
// is cut after 512 bytes of escaped text, with its length noted ("...(16384 bytes)").
#pragma once

#include <string>
#include <string_view>

namespace radalign::service {

class LogLine {
 public:
  LogLine();  // starts with ts=
  LogLine& Add(std::string_view key, std::string_view value);
  LogLine& Add(std::string_view key, long long value);
  LogLine& AddMs(std::string_view key, double seconds);  // milliseconds, 3 decimals
  const std::string& text() const { return text_; }      // without the newline

 private:
  std::string text_;
};

// Writes `line` and a newline to stderr (or `fd`) when enabled.
class RequestLog {
 public:
  explicit RequestLog(bool enabled, int fd = 2) : enabled_(enabled), fd_(fd) {}
  bool enabled() const { return enabled_; }
  void Write(const LogLine& line) const;

 private:
  bool enabled_;
  int fd_;
};

// Writes one line to stderr with ts= and level= (start-up and shutdown messages).
void LogEvent(std::string_view level, std::string_view message);

}  // namespace radalign::service
