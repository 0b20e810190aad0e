#include "api/json/number_reader.h"

#include <locale.h>

#include <clocale>
#include <cstdlib>
#include <string>

namespace radalign::api::json {

bool IsJsonNumber(std::string_view s) {
  std::size_t i = 0;
  const auto digits = [&] {
    const std::size_t start = i;
    while (i < s.size() && s[i] >= '0' && s[i] <= '9') ++i;
    return i > start;
  };
  if (i < s.size() && s[i] == '-') ++i;
  if (i < s.size() && s[i] == '0') {
    ++i;
  } else if (!digits()) {
    return false;
  }
  if (i < s.size() && s[i] == '.') {
    ++i;
    if (!digits()) return false;
  }
  if (i < s.size() && (s[i] == 'e' || s[i] == 'E')) {
    ++i;
    if (i < s.size() && (s[i] == '+' || s[i] == '-')) ++i;
    if (!digits()) return false;
  }
  return i == s.size();
}

double StrtodC(const char* text, char** end) {
  static const locale_t c_locale = newlocale(LC_ALL_MASK, "C", locale_t{});
  return strtod_l(text, end, c_locale);
}

bool StringToDouble(std::string_view text, double* out) {
  if (text.empty() || text.front() == ' ' || text.back() == ' ') return false;
  const std::string copy(text);
  char* end = nullptr;
  const double value = StrtodC(copy.c_str(), &end);
  if (end == copy.c_str()) return false;
  while (*end == ' ' || (*end >= '\t' && *end <= '\r')) ++end;
  if (*end != '\0' || !std::isfinite(value)) return false;
  *out = value;
  return true;
}

Number ReadNumberToken(std::string_view token) {
  Number out;
  out.text = token;
  const char* end = token.data() + token.size();
  if (token.find_first_of(".eE") == std::string_view::npos) {
    const auto parsed = token.front() == '-' ? std::from_chars(token.data(), end, out.i)
                                             : std::from_chars(token.data(), end, out.u);
    if (parsed.ec == std::errc()) {
      out.kind = token.front() == '-' ? Number::Kind::kInt64 : Number::Kind::kUint64;
      return out;
    }
  }
  out.kind = Number::Kind::kDouble;
  out.d = StrtodC(std::string(token).c_str(), nullptr);
  return out;
}

int SignificantDigits(std::string_view token) {
  int digits = 0;
  for (const char c : token) {
    if (c == 'e' || c == 'E') break;
    if (c >= '1' && c <= '9') {
      ++digits;
    } else if (c == '0' && digits > 0) {
      ++digits;
    }
  }
  return digits;
}

}  // namespace radalign::api::json
