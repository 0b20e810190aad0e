// The JSON codec's number reader: pure functions on the text of number tokens and numeric strings,
// read as protobuf 3.21 reads them (the checks) and rounded as C strtod rounds them (the values).
// No simdjson iterator and no reflection: the descriptor walker (descriptor_walker.cc) gives them
// the raw text. The hot path is ScanDoubles, a column of plain numbers read straight from the
// text; its tokens are rounded by RoundDecimal, simdjson's own last step (CMakeLists.txt pins the
// simdjson version for it). Tested on their own in tests/api/json/number_reader_test.cc.
#pragma once

#include <google/protobuf/repeated_field.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string_view>
#include <type_traits>

namespace radalign::api::json {

// JSON's whitespace.
inline bool IsSpace(char c) { return c == ' ' || c == '\n' || c == '\r' || c == '\t'; }

inline std::string_view TrimSpaces(std::string_view token) {
  while (!token.empty() && IsSpace(token.back())) token.remove_suffix(1);
  return token;
}

// RFC 8259's number: -?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?
bool IsJsonNumber(std::string_view s);

// C strtod in the "C" locale, whatever the process's locale.
double StrtodC(const char* text, char** end);

// A numeric string in a double field, read as protobuf 3.21 reads it (DataPiece::ToDouble,
// safe_strtod): no space at either end, then C strtod over the whole string up to a NUL, trailing
// whitespace allowed, the result finite. "NaN", "Infinity" and "-Infinity" are the caller's.
bool StringToDouble(std::string_view text, double* out);

// A decimal integer string as protobuf 3.21 reads one (safe_strto32 and friends): an optional sign
// (unsigned types refuse '-'), then digits only.
template <class T>
bool StringToInteger(std::string_view text, T* out) {
  bool negative = false;
  if (!text.empty() && (text.front() == '+' || text.front() == '-')) {
    negative = text.front() == '-';
    text.remove_prefix(1);
  }
  if (text.empty() || (negative && std::is_unsigned_v<T>)) return false;
  for (const char c : text) {
    if (c < '0' || c > '9') return false;
  }
  std::uint64_t magnitude = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), magnitude);
  if (ec != std::errc() || end != text.data() + text.size()) return false;
  if (negative) {
    const std::uint64_t limit = std::uint64_t{1} << 63;
    if (magnitude > limit) return false;
    const std::int64_t value = magnitude == limit ? std::numeric_limits<std::int64_t>::min()
                                                  : -static_cast<std::int64_t>(magnitude);
    if (value < static_cast<std::int64_t>(std::numeric_limits<T>::min())) return false;
    *out = static_cast<T>(value);
    return true;
  }
  if (magnitude > static_cast<std::uint64_t>(std::numeric_limits<T>::max())) return false;
  *out = static_cast<T>(magnitude);
  return true;
}

// A JSON number as protobuf's tokenizer sees it: an integer that fits 64 bits, or a double.
struct Number {
  enum class Kind { kInt64, kUint64, kDouble } kind = Kind::kDouble;
  std::int64_t i = 0;
  std::uint64_t u = 0;
  double d = 0;
  std::string_view text;
};

// A token that IsJsonNumber accepts, read as protobuf's tokenizer reads it
// (JsonStreamParser::ParseNumberHelper): integer tokens as 64-bit integers where they fit,
// everything else as a double by strtod, which may be infinite (the caller refuses that).
Number ReadNumberToken(std::string_view token);

// The integer a JSON number stands for, as protobuf 3.21 converts it (DataPiece::ToInt32 and
// friends): an integer token if it is in range, a double token if it is integral and in range.
template <class T>
bool NumberToInteger(const Number& n, T* out) {
  switch (n.kind) {
    case Number::Kind::kInt64:
      if (n.i < static_cast<std::int64_t>(std::numeric_limits<T>::min())) return false;
      if (n.i > 0 && static_cast<std::uint64_t>(n.i) >
                         static_cast<std::uint64_t>(std::numeric_limits<T>::max())) {
        return false;
      }
      *out = static_cast<T>(n.i);
      return true;
    case Number::Kind::kUint64:
      if (n.u > static_cast<std::uint64_t>(std::numeric_limits<T>::max())) return false;
      *out = static_cast<T>(n.u);
      return true;
    case Number::Kind::kDouble: {
      // [min, max + 1) as doubles; both bounds are powers of two, so exact.
      const double lower = static_cast<double>(std::numeric_limits<T>::min());
      const double upper = 2.0 * static_cast<double>(std::numeric_limits<T>::max() / 2 + 1);
      if (!(n.d >= lower && n.d < upper) || std::trunc(n.d) != n.d) return false;
      *out = static_cast<T>(n.d);
      return true;
    }
  }
  return false;
}

// The significant digits of a number token (leading zeros are not), up to its exponent.
int SignificantDigits(std::string_view token);

// mantissa x 10^exponent as simdjson rounds it after its digit loop (Clinger's fast path, else
// Eisel-Lemire). A zero keeps its sign only with a fraction or an exponent (`integer` false):
// protobuf reads "-0" as the integer zero. False outside simdjson's tables, or where Eisel-Lemire
// cannot decide.
bool RoundDecimal(std::uint64_t mantissa, std::int64_t exponent, bool negative, bool integer,
                  double* out);

// RFC 8259's number at p: of at most 19 significant digits and a decimal exponent simdjson's
// tables cover, rounded by RoundDecimal. Returns where the number ends, or nullptr for anything
// else (not an error: strtod reads those).
const char* ReadPlainNumber(const char* p, const char* end, double* out);

// A plain token, all of it (see ReadPlainNumber).
inline bool PlainDouble(std::string_view token, double* out) {
  return ReadPlainNumber(token.data(), token.data() + token.size(), out) ==
         token.data() + token.size();
}

// The common token of a column, -?(0|[1-9][0-9]*)(\.[0-9]+)? of at most 19 digits right before its
// ',' or ']', by SSE2 where there is SSE2. Returns the separator's position, or nullptr for any
// other token (ReadPlainNumber reads those). Reads 33 bytes from p: the text must be padded.
const char* ReadShortNumber(const char* p, const char* end, double* out);

// A column of plain numbers read straight from the text at its '[' to its ']', each value as
// ReadShortNumber or ReadPlainNumber gives it. False, with the column as it was, at anything else
// (another token, a number neither takes): the caller then reads the array element by element,
// which names the element and the reason. The text must be padded as for ReadShortNumber.
bool ScanDoubles(const char* p, const char* end, google::protobuf::RepeatedField<double>* column);

}  // namespace radalign::api::json
