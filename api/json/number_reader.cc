#include "api/json/number_reader.h"

#include <locale.h>
#include <simdjson.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <bit>
#include <clocale>
#include <cstdlib>
#include <cstring>
#include <string>

namespace radalign::api::json {
namespace {

using google::protobuf::RepeatedField;

bool IsDigit(char c) { return c >= '0' && c <= '9'; }

// Eight ASCII digits at p, by SWAR: each byte 0x30..0x39.
bool EightDigits(const char* p) {
  std::uint64_t v;
  std::memcpy(&v, p, sizeof v);
  return ((v & 0xF0F0F0F0F0F0F0F0) | (((v + 0x0606060606060606) & 0xF0F0F0F0F0F0F0F0) >> 4)) ==
         0x3333333333333333;
}

// Their value: pairs, then quads, then the eight (little-endian bytes: the first digit lowest).
std::uint64_t EightDigitsValue(const char* p) {
  std::uint64_t v;
  std::memcpy(&v, p, sizeof v);
  v = (v & 0x0F0F0F0F0F0F0F0F) * 2561 >> 8;
  v = (v & 0x00FF00FF00FF00FF) * 6553601 >> 16;
  return (v & 0x0000FFFF0000FFFF) * 42949672960001 >> 32;
}

// Appends the digits from p to the mantissa (wrapping past 19 digits: the caller counts them).
const char* ReadDigits(const char* p, const char* end, std::uint64_t* mantissa) {
  while (end - p >= 8 && EightDigits(p)) {
    *mantissa = *mantissa * 100000000 + EightDigitsValue(p);
    p += 8;
  }
  while (p != end && IsDigit(*p)) *mantissa = *mantissa * 10 + static_cast<unsigned>(*p++ - '0');
  return p;
}

}  // namespace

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

bool RoundDecimal(std::uint64_t mantissa, std::int64_t exponent, bool negative, bool integer,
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

const char* ReadPlainNumber(const char* p, const char* const end, double* out) {
  const bool negative = p != end && *p == '-';
  p += negative;
  if (p == end) return nullptr;
  std::uint64_t mantissa = 0;
  std::int64_t digits = 0, exponent = 0;
  bool integer = true;
  if (*p == '0') {
    ++p;
  } else if (IsDigit(*p)) {
    const char* start = p;
    p = ReadDigits(p, end, &mantissa);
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
    p = ReadDigits(p, end, &mantissa);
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
    while (p != end && IsDigit(*p) && p - start < 4) e = e * 10 + (*p++ - '0');
    if (p == start || (p != end && IsDigit(*p))) return nullptr;  // no digits, or more than 4
    exponent += exponent_negative ? -e : e;
  }
  if (digits > 19 || !RoundDecimal(mantissa, exponent, negative, integer, out)) return nullptr;
  return p;
}

#if defined(__SSE2__)
// The common token of a column, -?(0|[1-9][0-9]*)(\.[0-9]+)? of at most 19 digits and right
// before its ',' or ']', by SSE2 (x86-64's baseline) without a loop or a branch per digit: the
// digits are gathered (each byte from the dot on taken from one further), left-aligned to 19
// and multiplied out in pairs, quads and octets; the decimal exponent takes the alignment's
// zeros, and RoundDecimal rounds it as for PlainDouble. Returns the separator's
// position, or nullptr for any other token (not an error: ReadPlainNumber reads those). Reads 33
// bytes from p, within the parser's padding.
const char* ReadShortNumber(const char* p, const char* end, double* out) {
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
const char* ReadShortNumber(const char*, const char*, double*) { return nullptr; }
#endif

// Flattened: the token readers inline into the loop, as one hot path.
[[gnu::flatten]] bool ScanDoubles(const char* p, const char* end, RepeatedField<double>* column) {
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
