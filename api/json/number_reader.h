// The JSON codec's number reader: pure functions on the text of number tokens and numeric strings,
// read as protobuf 3.21 reads them (the checks) and rounded as C strtod rounds them (the values).
// No simdjson iterator and no reflection: the descriptor walker (descriptor_walker.cc) gives them
// the raw text. The hot path is ScanDoubles, a column of plain numbers read straight from the
// text; its tokens are rounded by RoundDecimal, simdjson's own last step (CMakeLists.txt pins the
// simdjson version for it). Tested on their own in tests/api/json/number_reader_test.cc.
#pragma once

#include <google/protobuf/repeated_field.h>
#include <simdjson.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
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

// ---- The column reader ---------------------------------------------------------------------
// Inline, as one hot path: the walker's column loop gets the digit paths and the rounding in place.

namespace number_reader_detail {

inline bool IsDigit(char c) { return c >= '0' && c <= '9'; }

// Eight ASCII digits at p, by SWAR: each byte 0x30..0x39.
inline bool EightDigits(const char* p) {
  std::uint64_t v;
  std::memcpy(&v, p, sizeof v);
  return ((v & 0xF0F0F0F0F0F0F0F0) | (((v + 0x0606060606060606) & 0xF0F0F0F0F0F0F0F0) >> 4)) ==
         0x3333333333333333;
}

// Their value: pairs, then quads, then the eight (little-endian bytes: the first digit lowest).
inline std::uint64_t EightDigitsValue(const char* p) {
  std::uint64_t v;
  std::memcpy(&v, p, sizeof v);
  v = (v & 0x0F0F0F0F0F0F0F0F) * 2561 >> 8;
  v = (v & 0x00FF00FF00FF00FF) * 6553601 >> 16;
  return (v & 0x0000FFFF0000FFFF) * 42949672960001 >> 32;
}

// Appends the digits from p to the mantissa (wrapping past 19 digits: the caller counts them).
inline const char* ReadDigits(const char* p, const char* end, std::uint64_t* mantissa) {
  while (end - p >= 8 && EightDigits(p)) {
    *mantissa = *mantissa * 100000000 + EightDigitsValue(p);
    p += 8;
  }
  while (p != end && IsDigit(*p)) *mantissa = *mantissa * 10 + static_cast<unsigned>(*p++ - '0');
  return p;
}

}  // namespace number_reader_detail

// mantissa x 10^exponent as simdjson rounds it after its digit loop (Clinger's fast path, else
// Eisel-Lemire). A zero keeps its sign only with a fraction or an exponent (`integer` false):
// protobuf reads "-0" as the integer zero. False outside simdjson's tables, or where Eisel-Lemire
// cannot decide.
inline bool RoundDecimal(std::uint64_t mantissa, std::int64_t exponent, bool negative, bool integer,
                         double* out) {
  if (mantissa == 0) {
    *out = negative && !integer ? -0.0 : 0.0;
    return true;
  }
  if (exponent < simdjson::internal::smallest_power ||
      exponent > simdjson::internal::largest_power) {
    return false;
  }
  return simdjson::builtin::numberparsing::compute_float_64(exponent, mantissa, negative, *out);
}

// RFC 8259's number at p: of at most 19 significant digits and a decimal exponent simdjson's
// tables cover, rounded by RoundDecimal. Returns where the number ends, or nullptr for anything
// else (not an error: strtod reads those).
inline const char* ReadPlainNumber(const char* p, const char* const end, double* out) {
  const bool negative = p != end && *p == '-';
  p += negative;
  if (p == end) return nullptr;
  std::uint64_t mantissa = 0;
  std::int64_t digits = 0, exponent = 0;
  bool integer = true;
  if (*p == '0') {
    ++p;
  } else if (number_reader_detail::IsDigit(*p)) {
    const char* start = p;
    p = number_reader_detail::ReadDigits(p, end, &mantissa);
    digits = p - start;
  } else {
    return nullptr;
  }
  if (p != end && *p == '.') {
    integer = false;
    const char* fraction = ++p;
    if (digits == 0) {
      while (p != end && *p == '0') ++p;  // 0.000ddd: the zeros only scale
    }
    const char* significant = p;
    p = number_reader_detail::ReadDigits(p, end, &mantissa);
    if (p == fraction) return nullptr;
    digits += p - significant;
    exponent = -(p - fraction);
  }
  if (p != end && (*p == 'e' || *p == 'E')) {
    integer = false;
    ++p;
    const bool exponent_negative = p != end && *p == '-';
    p += p != end && (*p == '-' || *p == '+');
    const char* start = p;
    std::int64_t e = 0;
    while (p != end && number_reader_detail::IsDigit(*p) && p - start < 4)
      e = e * 10 + (*p++ - '0');
    if (p == start || (p != end && number_reader_detail::IsDigit(*p)))
      return nullptr;  // no digits, or more than 4
    exponent += exponent_negative ? -e : e;
  }
  if (digits > 19 || !RoundDecimal(mantissa, exponent, negative, integer, out)) return nullptr;
  return p;
}

// The common token of a column, -?(0|[1-9][0-9]*)(\.[0-9]+)? of at most 19 digits right before its
// ',' or ']', by SSE2 where there is SSE2. Returns the separator's position, or nullptr for any
// other token (ReadPlainNumber reads those). Reads 33 bytes from p: the text must be padded.
#if defined(__SSE2__)
// Without a loop or a branch per digit: the digits are gathered (each byte from the dot on taken
// from one further), left-aligned to 19 and multiplied out in pairs, quads and octets; the decimal
// exponent takes the alignment's zeros, and RoundDecimal rounds it as for ReadPlainNumber.
inline const char* ReadShortNumber(const char* p, const char* end, double* out) {
  const auto load = [](const char* at) {
    return _mm_loadu_si128(reinterpret_cast<const __m128i*>(at));
  };
  const auto digit_bytes = [](__m128i v) {  // 0xFF where v holds '0'..'9'
    const __m128i d = _mm_sub_epi8(v, _mm_set1_epi8('0'));
    return _mm_cmpeq_epi8(_mm_min_epu8(d, _mm_set1_epi8(9)), d);
  };
  const auto bits = [](__m128i low, __m128i high) {
    return static_cast<std::uint64_t>(static_cast<unsigned>(_mm_movemask_epi8(low))) |
           static_cast<std::uint64_t>(static_cast<unsigned>(_mm_movemask_epi8(high))) << 16;
  };
  const bool negative = *p == '-';
  const char* const q = p + negative;
  const __m128i a0 = load(q), a1 = load(q + 16);
  const std::uint64_t digits = bits(digit_bytes(a0), digit_bytes(a1));
  const std::uint64_t dots =
      bits(_mm_cmpeq_epi8(a0, _mm_set1_epi8('.')), _mm_cmpeq_epi8(a1, _mm_set1_epi8('.')));
  const int length = std::countr_one(digits | dots);  // digits and dots from q
  const int int_len = std::countr_one(digits);
  const char* const stop = q + length;
  const int frac_len = length > int_len ? length - int_len - 1 : 0;
  const int n = int_len + frac_len;
  const std::uint64_t token_dots = dots & ((std::uint64_t{1} << length) - 1);
  if (stop >= end || (*stop != ',' && *stop != ']') || int_len == 0 || n > 19 ||
      (token_dots != 0 && frac_len == 0) || (token_dots & (token_dots - 1)) != 0 ||
      (int_len > 1 && *q == '0')) {
    return nullptr;
  }
  // Byte i of the digits: q[i] before the dot, q[i + 1] from it on; zero past the last.
  const __m128i index0 = _mm_setr_epi8(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m128i index1 = _mm_add_epi8(index0, _mm_set1_epi8(16));
  const auto gather = [&](__m128i index, __m128i here, __m128i next) {
    const __m128i before_dot = _mm_cmplt_epi8(index, _mm_set1_epi8(static_cast<char>(int_len)));
    const __m128i text =
        _mm_or_si128(_mm_and_si128(before_dot, here), _mm_andnot_si128(before_dot, next));
    const __m128i used = _mm_cmplt_epi8(index, _mm_set1_epi8(static_cast<char>(n)));
    return _mm_and_si128(used, _mm_sub_epi8(text, _mm_set1_epi8('0')));
  };
  const __m128i d0 = gather(index0, a0, load(q + 1));
  const __m128i d1 = gather(index1, a1, load(q + 17));
  // Digits 0..15: pairs, quads, octets (pmaddwd on 16-bit lanes), then the two octets.
  const __m128i zero = _mm_setzero_si128();
  const __m128i pairs =
      _mm_packs_epi32(_mm_madd_epi16(_mm_unpacklo_epi8(d0, zero), _mm_set1_epi32(0x0001000A)),
                      _mm_madd_epi16(_mm_unpackhi_epi8(d0, zero), _mm_set1_epi32(0x0001000A)));
  const __m128i quads = _mm_madd_epi16(pairs, _mm_set1_epi32(0x00010064));
  const __m128i octets = _mm_madd_epi16(_mm_packs_epi32(quads, quads), _mm_set1_epi32(0x00012710));
  const std::uint64_t first16 =
      static_cast<std::uint64_t>(_mm_cvtsi128_si32(octets)) * 100000000 +
      static_cast<std::uint32_t>(_mm_cvtsi128_si32(_mm_srli_si128(octets, 4)));
  const std::uint32_t last3 = static_cast<std::uint32_t>(_mm_cvtsi128_si32(d1));
  const std::uint64_t mantissa =
      first16 * 1000 + (last3 & 0xFF) * 100 + (last3 >> 8 & 0xFF) * 10 + (last3 >> 16 & 0xFF);
  const bool integer = length == int_len;
  if (!RoundDecimal(mantissa, -frac_len - (19 - n), negative, integer, out)) return nullptr;
  return stop;
}
#else
inline const char* ReadShortNumber(const char*, const char*, double*) { return nullptr; }
#endif

// A plain token, all of it (see ReadPlainNumber).
inline bool PlainDouble(std::string_view token, double* out) {
  return ReadPlainNumber(token.data(), token.data() + token.size(), out) ==
         token.data() + token.size();
}

// A column of plain numbers read straight from the text at its '[' to its ']', each value as
// ReadShortNumber or ReadPlainNumber gives it. False, with the column as it was, at anything else
// (another token, a number neither takes): the caller then reads the array element by element,
// which names the element and the reason. The text must be padded as for ReadShortNumber.
inline bool ScanDoubles(const char* p, const char* end,
                        google::protobuf::RepeatedField<double>* column) {
  const int size_before = column->size();
  const auto skip_spaces = [&] {
    while (p != end && IsSpace(*p)) ++p;
  };
  ++p;  // '['
  skip_spaces();
  if (p != end && *p == ']') return true;
  for (;;) {
    double v;
    if (const char* stop = ReadShortNumber(p, end, &v)) {
      p = stop;
    } else {
      p = ReadPlainNumber(p, end, &v);
      if (p == nullptr) break;
      skip_spaces();
    }
    column->Add(v);
    if (p == end) break;
    if (*p == ']') return true;
    if (*p != ',') break;
    ++p;
    skip_spaces();
  }
  column->Truncate(size_before);
  return false;
}

}  // namespace radalign::api::json
