// One structured line per request on stderr, in logfmt (key=value, values with spaces quoted):
//   ts=2024-05-01T12:00:00.123Z transport=http method=POST route=/v1/alignment:fit status=200
//   code=OK duration_ms=3.412 samples=1200 evaluations=311 bytes_in=151234 bytes_out=712
// Lines are written with one write(2) each, so that concurrent requests do not interleave. Values
// come from clients too: bytes that are not printable UTF-8 are escaped (\x00, \n, \"), and a value
// is cut after 512 bytes of escaped text, with its length noted ("...(16384 bytes)").
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>
#include <string_view>

namespace radalign::service {

// `text` with each byte that is not part of well-formed UTF-8 written as \xNN and the rest as it
// is: for an answer that quotes a client's bytes and must be UTF-8 (protobuf's JSON printer would
// drop those bytes, and log an error each time).
std::string ValidUtf8(std::string_view text);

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

// At most `burst` lines in a window of `window`, for a log that a client can make write: past
// that, lines are counted and dropped until the window ends, and the next line written says how
// many were.
class LogRateLimit {
 public:
  LogRateLimit(int burst, std::chrono::steady_clock::duration window)
      : burst_(burst), window_(window) {}
  // -1: drop this line; else write it, with the number dropped since the last one written.
  std::int64_t Admit(std::chrono::steady_clock::time_point now);

 private:
  const int burst_;
  const std::chrono::steady_clock::duration window_;
  std::mutex mutex_;
  std::chrono::steady_clock::time_point window_start_{};
  int written_ = 0;  // in this window
  std::int64_t dropped_ = 0;
};

// Sends libprotobuf's own log through LogEvent's lines, escaped and limited to
// kProtobufLogBurst lines a minute (its FATAL lines always): protobuf logs an ERROR for every
// message with a string field that is not UTF-8 ("String field ... contains invalid UTF-8
// data"), so a client could otherwise write to stderr at its own rate. Once, at start-up.
inline constexpr int kProtobufLogBurst = 10;
void RouteProtobufLog();

}  // namespace radalign::service
