#include "service/request_log.h"

#include <google/protobuf/stubs/logging.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <string>
#include <utility>

namespace radalign::service {
namespace {

std::string Timestamp() {
  const auto now = std::chrono::system_clock::now();
  const std::time_t seconds = std::chrono::system_clock::to_time_t(now);
  const auto millis =
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char buffer[32];
  const std::size_t n = std::strftime(buffer, sizeof buffer, "%Y-%m-%dT%H:%M:%S", &utc);
  std::snprintf(buffer + n, sizeof buffer - n, ".%03dZ", static_cast<int>(millis));
  return buffer;
}

// Client strings (a URL, a method, a content type in an error) are cut once their escaped text
// reaches this many bytes, so that a 16 KB URL cannot make a 16 KB line.
constexpr std::size_t kMaxValueBytes = 512;

// The length of the well-formed UTF-8 sequence (RFC 3629) at the start of `text`, or 0.
std::size_t Utf8SequenceLength(std::string_view text) {
  const auto byte = [&](std::size_t i) { return static_cast<unsigned char>(text[i]); };
  const unsigned char lead = byte(0);
  if (lead < 0x80) return 1;
  std::size_t length = 0;
  unsigned char low = 0x80, high = 0xbf;  // the second byte's range
  if (lead >= 0xc2 && lead <= 0xdf) {
    length = 2;
  } else if (lead >= 0xe0 && lead <= 0xef) {
    length = 3;
    if (lead == 0xe0) low = 0xa0;   // no overlong forms
    if (lead == 0xed) high = 0x9f;  // no surrogates
  } else if (lead >= 0xf0 && lead <= 0xf4) {
    length = 4;
    if (lead == 0xf0) low = 0x90;
    if (lead == 0xf4) high = 0x8f;  // nothing past U+10FFFF
  } else {
    return 0;
  }
  if (text.size() < length || byte(1) < low || byte(1) > high) return 0;
  for (std::size_t i = 2; i < length; ++i) {
    if ((byte(i) & 0xc0) != 0x80) return 0;
  }
  return length;
}

void AppendHexByte(std::string& out, unsigned char byte) {
  constexpr char kHex[] = "0123456789abcdef";
  out += "\\x";
  out += kHex[byte >> 4];
  out += kHex[byte & 0xf];
}

// `value` as one logfmt value: control characters, quotes, backslashes and bytes that are not
// UTF-8 escaped (\n, \", \xff), quoted when it needs it, cut at kMaxValueBytes of escaped text.
void AppendValue(std::string& out, std::string_view value) {
  std::string escaped;
  bool quote = value.empty();
  std::size_t i = 0;
  for (; i < value.size() && escaped.size() < kMaxValueBytes;) {
    const char c = value[i];
    const std::size_t length = Utf8SequenceLength(value.substr(i));
    if (length > 1) {
      escaped.append(value, i, length);
      i += length;
      continue;
    }
    ++i;
    if (c == ' ' || c == '=') quote = true;
    if (c == '"' || c == '\\') {
      escaped += '\\';
      escaped += c;
    } else if (c == '\n') {
      escaped += "\\n";
    } else if (c == '\r') {
      escaped += "\\r";
    } else if (c == '\t') {
      escaped += "\\t";
    } else if (length == 0 || static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      AppendHexByte(escaped, static_cast<unsigned char>(c));
    } else {
      escaped += c;
      continue;
    }
    quote = true;
  }
  if (i < value.size()) {
    escaped += "...(" + std::to_string(value.size()) + " bytes)";
    quote = true;
  }
  if (!quote) {
    out += escaped;
    return;
  }
  out += '"';
  out += escaped;
  out += '"';
}

void WriteLine(std::string text, int fd = STDERR_FILENO) {
  text += '\n';
  const char* data = text.data();
  std::size_t left = text.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, data, left);
    if (n <= 0) return;  // nowhere to report a failing stderr
    data += n;
    left -= static_cast<std::size_t>(n);
  }
}

}  // namespace

std::string ValidUtf8(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size();) {
    const std::size_t length = Utf8SequenceLength(text.substr(i));
    if (length == 0) {
      AppendHexByte(out, static_cast<unsigned char>(text[i++]));
      continue;
    }
    out.append(text, i, length);
    i += length;
  }
  return out;
}

LogLine::LogLine() { text_ = "ts=" + Timestamp(); }

LogLine& LogLine::Add(std::string_view key, std::string_view value) {
  text_ += ' ';
  text_ += key;
  text_ += '=';
  AppendValue(text_, value);
  return *this;
}

LogLine& LogLine::Add(std::string_view key, long long value) {
  return Add(key, std::to_string(value));
}

LogLine& LogLine::AddMs(std::string_view key, double seconds) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.3f", seconds * 1e3);
  return Add(key, buffer);
}

void RequestLog::Write(const LogLine& line) const {
  if (enabled_) WriteLine(line.text(), fd_);
}

void LogEvent(std::string_view level, std::string_view message) {
  LogLine line;
  line.Add("level", level).Add("msg", message);
  WriteLine(line.text());
}

std::int64_t LogRateLimit::Admit(std::chrono::steady_clock::time_point now) {
  std::lock_guard lock(mutex_);
  if (written_ == 0 || now - window_start_ >= window_) {
    window_start_ = now;
    written_ = 0;
  }
  if (written_ >= burst_) {
    ++dropped_;
    return -1;
  }
  ++written_;
  return std::exchange(dropped_, 0);
}

namespace {

void ProtobufLogLine(google::protobuf::LogLevel level, const char* filename, int line,
                     const std::string& message) {
  static LogRateLimit limit(kProtobufLogBurst, std::chrono::minutes(1));
  const bool fatal = level == google::protobuf::LOGLEVEL_FATAL;
  const std::int64_t dropped = limit.Admit(std::chrono::steady_clock::now());
  if (dropped < 0 && !fatal) return;
  constexpr std::string_view kLevels[] = {"info", "warning", "error", "fatal"};
  LogLine text;
  text.Add("level", kLevels[std::min<int>(level, 3)])
      .Add("msg", "protobuf: " + message)
      .Add("source", std::string(filename) + ":" + std::to_string(line));
  if (dropped > 0) text.Add("suppressed", dropped);
  WriteLine(text.text());
}

}  // namespace

void RouteProtobufLog() { google::protobuf::SetLogHandler(&ProtobufLogLine); }

}  // namespace radalign::service
