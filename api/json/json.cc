#include "api/json/json.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/reflection.h>
#include <google/protobuf/stubs/strutil.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/type_resolver.h>
#include <google/protobuf/util/type_resolver_util.h>
#include <locale.h>
#include <simdjson.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <bit>
#include <charconv>
#include <clocale>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "api/json/well_known_json.h"

namespace radalign::api {
namespace {

namespace od = simdjson::ondemand;
using google::protobuf::Descriptor;
using google::protobuf::EnumDescriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;
using google::protobuf::RepeatedField;

// protobuf 3.21 refuses a document with more than 100 nested objects (json_stream_parser.cc,
// kDefaultMaxRecursionDepth); the root object is depth 1 and arrays do not count.
constexpr int kMaxObjectDepth = 100;
// Documents up to this size reuse a parser per thread: a new parser's index (4 bytes per input
// byte, touched per token) is fresh pages, ~1,400 faults for a 100,000-sample request. Larger ones
// get their own, so a thread does not keep the buffers of the largest request it ever saw.
constexpr std::size_t kReusedParserMax_bytes = std::size_t{16} << 20;
// protobuf's JSON code resolves types by URL.
constexpr std::string_view kTypeUrlPrefix = "type.googleapis.com";
// How much of an offending value an error message quotes.
constexpr std::size_t kQuoteMax_chars = 40;

bool IsValueMessage(const FieldDescriptor* field) {
  return field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE &&
         field->message_type()->full_name() == "google.protobuf.Value";
}
bool IsNullValueEnum(const FieldDescriptor* field) {
  return field->cpp_type() == FieldDescriptor::CPPTYPE_ENUM &&
         field->enum_type()->full_name() == "google.protobuf.NullValue";
}

// Both names of the mapping: the lowerCamelCase json_name and the proto field name.
const FieldDescriptor* FindField(const Descriptor* type, std::string_view key) {
  for (int i = 0; i < type->field_count(); ++i) {
    const FieldDescriptor* field = type->field(i);
    if (field->json_name() == key || field->name() == key) return field;
  }
  return nullptr;
}

// JSON's whitespace.
bool IsSpace(char c) { return c == ' ' || c == '\n' || c == '\r' || c == '\t'; }

std::string_view TrimSpaces(std::string_view token) {
  while (!token.empty() && IsSpace(token.back())) token.remove_suffix(1);
  return token;
}

// Quotes `text` for an error message, shortened (at a UTF-8 character boundary) and with control
// characters escaped.
std::string Quote(std::string_view text) {
  std::size_t length = std::min(text.size(), kQuoteMax_chars);
  while (length < text.size() && length > 0 && (text[length] & 0xc0) == 0x80) --length;
  std::string out = "\"";
  for (const char ch : text.substr(0, length)) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += ch;
    } else if (c < 0x20) {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\u00";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    } else {
      out += ch;
    }
  }
  if (length < text.size()) out += "...";
  return out + "\"";
}

// RFC 8259's number: -?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?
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

// C strtod in the "C" locale, whatever the process's locale.
double StrtodC(const char* text, char** end) {
  static const locale_t c_locale = newlocale(LC_ALL_MASK, "C", locale_t{});
  return strtod_l(text, end, c_locale);
}

// A numeric string in a double or float field, read as protobuf 3.21 reads it (DataPiece::ToDouble,
// safe_strtod): no space at either end, then C strtod over the whole string up to a NUL, trailing
// whitespace allowed, the result finite. "NaN", "Infinity" and "-Infinity" are handled before this.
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

// A JSON number as the tokenizer saw it: an integer that fits 64 bits, or a double.
struct Number {
  enum class Kind { kInt64, kUint64, kDouble } kind = Kind::kDouble;
  std::int64_t i = 0;
  std::uint64_t u = 0;
  double d = 0;
  std::string_view text;
};

std::string_view CppTypeName(FieldDescriptor::CppType type) {
  switch (type) {
    case FieldDescriptor::CPPTYPE_INT32:
      return "int32";
    case FieldDescriptor::CPPTYPE_INT64:
      return "int64";
    case FieldDescriptor::CPPTYPE_UINT32:
      return "uint32";
    case FieldDescriptor::CPPTYPE_UINT64:
      return "uint64";
    case FieldDescriptor::CPPTYPE_DOUBLE:
      return "double";
    case FieldDescriptor::CPPTYPE_FLOAT:
      return "float";
    default:
      return "number";
  }
}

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

// The error text of a simdjson failure, shorter than simdjson's own.
std::string_view JsonErrorText(simdjson::error_code error) {
  switch (error) {
    case simdjson::TAPE_ERROR:
    case simdjson::INCORRECT_TYPE:
      return "malformed JSON (a missing or extra comma, colon, brace, bracket or key)";
    case simdjson::INCOMPLETE_ARRAY_OR_OBJECT:
      // simdjson checks up front that the input ends where the top-level object closes.
      return "truncated JSON or trailing content (the input does not end where the top-level "
             "object closes)";
    case simdjson::UNCLOSED_STRING:
      return "truncated JSON (a string is not closed)";
    case simdjson::STRING_ERROR:
      return "invalid string (a bad escape or an unpaired surrogate)";
    case simdjson::UNESCAPED_CHARS:
      return "a control character in a string must be escaped";
    case simdjson::UTF8_ERROR:
      return "the input is not valid UTF-8";
    case simdjson::EMPTY:
      return "empty input";
    case simdjson::T_ATOM_ERROR:
    case simdjson::F_ATOM_ERROR:
    case simdjson::N_ATOM_ERROR:
      return "invalid literal (expected true, false or null)";
    case simdjson::DEPTH_ERROR:
      return "nested too deeply";
    case simdjson::CAPACITY:
      return "the document is too large";
    default:
      return simdjson::error_message(error);
  }
}

// Fills a message from an on-demand simdjson document, driven by the message's descriptor. Each
// function returns false after recording the error; the callers on the way out add their path
// segment, so the hot path never builds a path.
class Parser {
 public:
  Parser(od::document& doc, std::string_view input) : doc_(doc), input_(input) {}

  bool ParseRoot(Message* message) {
    od::json_type type;
    if (auto e = doc_.type().get(type)) return FailJson(e);
    if (type != od::json_type::object) {
      return Fail("the top level must be a JSON object (" + std::string(message->GetTypeName()) +
                  ")");
    }
    od::object object;
    if (auto e = doc_.get_object().get(object)) return FailJson(e);
    if (!ParseObject(object, message, 1)) return false;
    if (!doc_.current_location().error()) {
      // There is input left after the top-level object.
      return FailJson(simdjson::TRAILING_CONTENT, "trailing content after the top-level object");
    }
    return true;
  }

  // "tracks[1].foo: unknown field"
  std::string ErrorMessage() const {
    std::string path;
    for (auto it = path_.rbegin(); it != path_.rend(); ++it) path += *it;
    if (path.starts_with('.')) path.erase(0, 1);
    return path.empty() ? reason_ : path + ": " + reason_;
  }

 private:
  bool Fail(std::string reason) {
    reason_ = std::move(reason);
    return false;
  }
  bool FailJson(simdjson::error_code error, std::string_view text = {}) {
    std::string reason = "invalid JSON";
    const auto location = doc_.current_location();
    if (!location.error()) {
      reason += " at byte " + std::to_string(location.value_unsafe() - input_.data());
    }
    reason_ = reason + ": " + std::string(text.empty() ? JsonErrorText(error) : text);
    return false;
  }
  // Add a path segment on the way out of an error.
  bool In(std::string_view field_name) { return Segment(".", field_name, ""); }
  bool InIndex(std::size_t index) { return Segment("[", std::to_string(index), "]"); }
  bool InKey(std::string_view key) { return Segment("[", Quote(key), "]"); }
  bool Segment(std::string_view open, std::string_view name, std::string_view close) {
    std::string& segment = path_.emplace_back();
    segment.append(open).append(name).append(close);
    return false;
  }

  // What a value is, for "expected X, got Y".
  std::string Describe(od::value& value) {
    const std::string_view token = TrimSpaces(value.raw_json_token());
    od::json_type type;
    if (value.type().get(type)) return "an invalid token";
    switch (type) {
      case od::json_type::object:
        return "an object";
      case od::json_type::array:
        return "an array";
      case od::json_type::string: {
        std::string_view text;
        if (value.get_string().get(text)) return "an invalid string";
        return "the string " + Quote(text);
      }
      case od::json_type::number:
        return "the number " + std::string(token.substr(0, kQuoteMax_chars));
      case od::json_type::boolean:
      case od::json_type::null:
        return std::string(token.substr(0, 5));
    }
    return "a value";
  }
  // A value of the wrong JSON type; a simdjson error if the value is not valid JSON at all.
  bool FailType(od::value& value, std::string_view expected) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    return Fail("expected " + std::string(expected) + ", got " + Describe(value));
  }

  bool IsNull(od::value& value, bool* is_null) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    *is_null = false;
    if (type != od::json_type::null) return true;
    if (auto e = value.is_null().get(*is_null)) return FailJson(e);
    if (!*is_null) return FailJson(simdjson::N_ATOM_ERROR);
    return true;
  }

  // Integer tokens as 64-bit integers where they fit, everything else as a double, as protobuf's
  // tokenizer reads them (JsonStreamParser::ParseNumberHelper). Only cold paths come here.
  bool ReadNumber(od::value& value, Number* out) {
    out->text = TrimSpaces(value.raw_json_token());
    const std::string_view token = out->text;
    if (!IsJsonNumber(token)) return Fail("invalid number " + Quote(token));
    const char* end = token.data() + token.size();
    if (token.find_first_of(".eE") == std::string_view::npos) {
      const auto parsed = token.front() == '-' ? std::from_chars(token.data(), end, out->i)
                                               : std::from_chars(token.data(), end, out->u);
      if (parsed.ec == std::errc()) {
        out->kind = token.front() == '-' ? Number::Kind::kInt64 : Number::Kind::kUint64;
        return true;
      }
    }
    out->kind = Number::Kind::kDouble;
    out->d = StrtodC(std::string(token).c_str(), nullptr);
    if (!std::isfinite(out->d)) {
      return Fail("the number " + Quote(token) + " exceeds a double's range");
    }
    return true;
  }

  // The hot path's double. A plain token of up to 19 significant digits is read by PlainDouble;
  // anything else by simdjson, except that simdjson 3.0.1 misreads numbers with more than 19
  // significant digits (0.1000000000000000055511151231257827 gives 4.1e-16), so those go to strtod.
  // Up to 19 digits simdjson agrees with strtod bit for bit (checked on 2e6 random tokens). False
  // when the value is not a plain JSON number that fits a double.
  static bool FastDouble(od::value& value, double* out) {
    const std::string_view token = TrimSpaces(value.raw_json_token());
    if (PlainDouble(token, out)) return true;
    if (value.get_double().get(*out)) return false;
    // A token of up to 19 characters cannot hold 20 digits.
    if (token.size() > 19 && SignificantDigits(token) > 19) {
      *out = StrtodC(std::string(token).c_str(), nullptr);
    }
    // protobuf's tokenizer reads "-0" as the integer 0, so +0.0; "-0.0" stays negative.
    if (*out == 0 && std::signbit(*out) && token.find_first_of(".eE") == std::string_view::npos) {
      *out = 0.0;
    }
    return true;
  }

  static bool IsDigit(char c) { return c >= '0' && c <= '9'; }

  // Eight ASCII digits at p, by SWAR: each byte 0x30..0x39.
  static bool EightDigits(const char* p) {
    std::uint64_t v;
    std::memcpy(&v, p, sizeof v);
    return ((v & 0xF0F0F0F0F0F0F0F0) | (((v + 0x0606060606060606) & 0xF0F0F0F0F0F0F0F0) >> 4)) ==
           0x3333333333333333;
  }

  // Their value: pairs, then quads, then the eight (little-endian bytes: the first digit lowest).
  static std::uint64_t EightDigitsValue(const char* p) {
    std::uint64_t v;
    std::memcpy(&v, p, sizeof v);
    v = (v & 0x0F0F0F0F0F0F0F0F) * 2561 >> 8;
    v = (v & 0x00FF00FF00FF00FF) * 6553601 >> 16;
    return (v & 0x0000FFFF0000FFFF) * 42949672960001 >> 32;
  }

  // Appends the digits from p to the mantissa (wrapping past 19 digits: the caller counts them).
  static const char* ReadDigits(const char* p, const char* end, std::uint64_t* mantissa) {
    while (end - p >= 8 && EightDigits(p)) {
      *mantissa = *mantissa * 100000000 + EightDigitsValue(p);
      p += 8;
    }
    while (p != end && IsDigit(*p)) *mantissa = *mantissa * 10 + static_cast<unsigned>(*p++ - '0');
    return p;
  }

  // A plain token, all of it (see ReadPlainNumber).
  static bool PlainDouble(std::string_view token, double* out) {
    return ReadPlainNumber(token.data(), token.data() + token.size(), out) ==
           token.data() + token.size();
  }

  // RFC 8259's number, -?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)?, at p: of at most 19
  // significant digits and a decimal exponent simdjson's tables cover, rounded as simdjson rounds
  // it after its digit-by-digit loop (Clinger's fast path, else Eisel-Lemire). Returns where the
  // number ends, or nullptr for anything else.
  static const char* ReadPlainNumber(const char* p, const char* const end, double* out) {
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

  // mantissa x 10^exponent as simdjson rounds it after its digit loop (Clinger's fast path, else
  // Eisel-Lemire). A zero keeps its sign only with a fraction or an exponent: protobuf reads "-0"
  // as the integer zero. False outside simdjson's tables, or where Eisel-Lemire cannot decide.
  static bool RoundDecimal(std::uint64_t mantissa, std::int64_t exponent, bool negative,
                           bool integer, double* out) {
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

#if defined(__SSE2__)
  // The common token of a column, -?(0|[1-9][0-9]*)(\.[0-9]+)? of at most 19 digits and right
  // before its ',' or ']', by SSE2 (x86-64's baseline) without a loop or a branch per digit: the
  // digits are gathered (each byte from the dot on taken from one further), left-aligned to 19
  // and multiplied out in pairs, quads and octets; the decimal exponent takes the alignment's
  // zeros, and RoundDecimal rounds it as for PlainDouble. Returns the separator's
  // position, or nullptr for any other token (not an error: ReadPlainNumber reads those). Reads 33
  // bytes from p, within the parser's padding.
  static const char* ReadShortNumber(const char* p, const char* end, double* out) {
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
    const __m128i octets =
        _mm_madd_epi16(_mm_packs_epi32(quads, quads), _mm_set1_epi32(0x00012710));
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
  static const char* ReadShortNumber(const char*, const char*, double*) { return nullptr; }
#endif

  // A column of plain numbers read straight from the text at '[', to its ']': the values that
  // FastDouble gives each element, without simdjson's walk per element. False, with the column as
  // it was, at anything else (another token, a number PlainDouble does not take): the caller then
  // reads the array element by element, which names the element and the reason.
  static bool ScanDoubles(const char* p, const char* end, RepeatedField<double>* column) {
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

  static int SignificantDigits(std::string_view token) {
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

  bool ReadDouble(od::value& value, double* out) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type == od::json_type::string) {
      std::string_view text;
      if (auto e = value.get_string().get(text)) return FailJson(e);
      if (text == "NaN") {
        *out = std::numeric_limits<double>::quiet_NaN();
      } else if (text == "Infinity") {
        *out = std::numeric_limits<double>::infinity();
      } else if (text == "-Infinity") {
        *out = -std::numeric_limits<double>::infinity();
      } else if (!StringToDouble(text, out)) {
        return Fail("invalid number " + Quote(text));
      }
      return true;
    }
    if (type != od::json_type::number) return FailType(value, "a number");
    if (FastDouble(value, out)) return true;
    Number n;
    if (!ReadNumber(value, &n)) return false;
    switch (n.kind) {
      case Number::Kind::kInt64:
        *out = static_cast<double>(n.i);
        break;
      case Number::Kind::kUint64:
        *out = static_cast<double>(n.u);
        break;
      case Number::Kind::kDouble:
        *out = n.d;
        break;
    }
    return true;
  }

  // As protobuf 3.21 bounds a float: a finite number must not round to infinity, a numeric string
  // must not exceed FLT_MAX (DataPiece::ToFloat).
  bool ReadFloat(od::value& value, float* out) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    double d;
    if (!ReadDouble(value, &d)) return false;
    const bool out_of_range =
        type == od::json_type::string
            ? std::isfinite(d) && std::abs(d) > std::numeric_limits<float>::max()
            : std::isfinite(d) && std::isinf(static_cast<float>(d));
    if (out_of_range) {
      return Fail(std::string(TrimSpaces(value.raw_json_token()).substr(0, kQuoteMax_chars)) +
                  " exceeds a float's range");
    }
    *out = static_cast<float>(d);
    return true;
  }

  template <class T>
  bool ReadInteger(od::value& value, FieldDescriptor::CppType cpp_type, T* out) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type == od::json_type::string) {
      std::string_view text;
      if (auto e = value.get_string().get(text)) return FailJson(e);
      if (StringToInteger(text, out)) return true;
      return Fail("invalid " + std::string(CppTypeName(cpp_type)) + " " + Quote(text));
    }
    if (type != od::json_type::number) return FailType(value, "an integer");
    Number n;
    if (!ReadNumber(value, &n)) return false;
    if (NumberToInteger(n, out)) return true;
    if (n.kind == Number::Kind::kDouble && std::trunc(n.d) != n.d) {
      return Fail("expected an integer, got " + std::string(n.text.substr(0, kQuoteMax_chars)));
    }
    return Fail(std::string(n.text.substr(0, kQuoteMax_chars)) + " is out of range for " +
                std::string(CppTypeName(cpp_type)));
  }

  bool ReadBool(od::value& value, bool* out) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type != od::json_type::boolean) return FailType(value, "true or false");
    if (auto e = value.get_bool().get(*out)) return FailJson(e);
    return true;
  }

  bool ReadString(od::value& value, std::string_view* out) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type != od::json_type::string) return FailType(value, "a string");
    if (auto e = value.get_string().get(*out)) return FailJson(e);
    return true;
  }

  // Base64, URL-safe or standard, padding optional, and nothing a re-encoding would not give
  // back (protobuf's DataPiece::DecodeBase64 in its strict mode, which JSON parsing uses).
  bool ReadBytes(od::value& value, std::string* out) {
    std::string_view text;
    if (!ReadString(value, &text)) return false;
    const google::protobuf::StringPiece piece(text.data(), text.size());
    std::string_view unpadded = text;
    if (unpadded.ends_with('=')) {
      const auto last = unpadded.find_last_not_of('=');
      unpadded = unpadded.substr(0, last == std::string_view::npos ? 0 : last + 1);
    }
    std::string encoded;
    if (google::protobuf::WebSafeBase64Unescape(piece, out)) {
      google::protobuf::WebSafeBase64Escape(*out, &encoded);
      if (encoded == unpadded) return true;
    } else if (google::protobuf::Base64Unescape(piece, out)) {
      google::protobuf::Base64Escape(reinterpret_cast<const unsigned char*>(out->data()),
                                     static_cast<int>(out->size()), &encoded, false);
      if (encoded == unpadded) return true;
    }
    return Fail("invalid base64 " + Quote(text));
  }

  // By name, or by number: any int32 as a JSON number (proto3 enums are open), a declared one as a
  // numeric string.
  bool ReadEnum(od::value& value, const EnumDescriptor* type, int* out) {
    od::json_type json_type;
    if (auto e = value.type().get(json_type)) return FailJson(e);
    if (json_type == od::json_type::string) {
      std::string_view text;
      if (auto e = value.get_string().get(text)) return FailJson(e);
      if (const auto* v = type->FindValueByName(std::string(text))) {
        *out = v->number();
        return true;
      }
      std::int32_t number;
      if (StringToInteger(text, &number) && type->FindValueByNumber(number) != nullptr) {
        *out = number;
        return true;
      }
      return Fail("unknown value " + Quote(text) + " of enum " + type->full_name());
    }
    if (json_type != od::json_type::number) return FailType(value, "an enum name or number");
    Number n;
    if (!ReadNumber(value, &n)) return false;
    std::int32_t number;
    if (!NumberToInteger(n, &number)) {
      return Fail("invalid value " + std::string(n.text.substr(0, kQuoteMax_chars)) + " of enum " +
                  type->full_name());
    }
    *out = number;
    return true;
  }

  bool ParseObject(od::object object, Message* message, int depth) {
    if (depth > kMaxObjectDepth) {
      return Fail("more than " + std::to_string(kMaxObjectDepth) + " nested objects");
    }
    const Descriptor* type = message->GetDescriptor();
    // Oneofs given a non-null value in this object: protobuf refuses a second one.
    std::vector<bool> oneof_seen;
    for (auto entry : object) {
      od::field field;
      if (auto e = std::move(entry).get(field)) return FailJson(e);
      std::string_view key;
      if (auto e = field.unescaped_key().get(key)) return FailJson(e);
      const FieldDescriptor* descriptor = FindField(type, key);
      if (descriptor == nullptr) {
        // A key that is not a plain name is quoted, so the message stays one readable line.
        const bool plain = !key.empty() && std::all_of(key.begin(), key.end(), [](char c) {
          return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                 c == '_';
        });
        plain ? In(key) : InKey(key);
        return Fail("unknown field");
      }
      od::value value = field.value();
      if (const auto* oneof = descriptor->containing_oneof()) {
        od::json_type json_type;
        if (auto e = value.type().get(json_type)) return FailJson(e) || In(descriptor->name());
        if (json_type != od::json_type::null || IsValueMessage(descriptor)) {
          if (oneof_seen.empty()) oneof_seen.resize(type->oneof_decl_count());
          if (oneof_seen[oneof->index()]) {
            In(descriptor->name());
            return Fail("another field of oneof " + oneof->name() + " is already set");
          }
          oneof_seen[oneof->index()] = true;
        }
      }
      if (!ParseField(value, message, descriptor, depth)) return In(descriptor->name());
    }
    return true;
  }

  bool ParseField(od::value& value, Message* message, const FieldDescriptor* field, int depth) {
    if (field->is_map()) return ParseMap(value, message, field, depth);
    if (field->is_repeated()) return ParseRepeated(value, message, field, depth);
    bool is_null;
    if (!IsNull(value, &is_null)) return false;
    if (is_null) {
      // null is the default, except that a google.protobuf.Value holds it.
      if (IsValueMessage(field))
        return SetNullValue(message->GetReflection()->MutableMessage(message, field));
      return true;
    }
    return ParseSingular(value, message, field, depth);
  }

  static bool SetNullValue(Message* value) {
    const FieldDescriptor* null_value = value->GetDescriptor()->FindFieldByName("null_value");
    value->GetReflection()->SetEnumValue(value, null_value, 0);
    return true;
  }

  bool ParseSingular(od::value& value, Message* message, const FieldDescriptor* field, int depth) {
    const Reflection* reflection = message->GetReflection();
    switch (field->cpp_type()) {
      case FieldDescriptor::CPPTYPE_DOUBLE: {
        double v;
        if (!ReadDouble(value, &v)) return false;
        reflection->SetDouble(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_FLOAT: {
        float v;
        if (!ReadFloat(value, &v)) return false;
        reflection->SetFloat(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_INT32: {
        std::int32_t v;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        reflection->SetInt32(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_INT64: {
        std::int64_t v;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        reflection->SetInt64(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_UINT32: {
        std::uint32_t v;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        reflection->SetUInt32(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_UINT64: {
        std::uint64_t v;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        reflection->SetUInt64(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_BOOL: {
        bool v;
        if (!ReadBool(value, &v)) return false;
        reflection->SetBool(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_ENUM: {
        int v;
        if (!ReadEnum(value, field->enum_type(), &v)) return false;
        reflection->SetEnumValue(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_STRING: {
        if (field->type() == FieldDescriptor::TYPE_BYTES) {
          std::string v;
          if (!ReadBytes(value, &v)) return false;
          reflection->SetString(message, field, std::move(v));
          return true;
        }
        std::string_view v;
        if (!ReadString(value, &v)) return false;
        reflection->SetString(message, field, std::string(v));
        return true;
      }
      case FieldDescriptor::CPPTYPE_MESSAGE:
        // A repeated field name given twice appends and a message merges, as in protobuf.
        return ParseMessageValue(value, reflection->MutableMessage(message, field), depth);
    }
    return Fail("unsupported field type");
  }

  bool ParseMessageValue(od::value& value, Message* message, int depth) {
    if (HasOwnJsonForm(message->GetDescriptor())) return ParseSpecial(value, message, depth);
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type != od::json_type::object) return FailType(value, "an object");
    od::object object;
    if (auto e = value.get_object().get(object)) return FailJson(e);
    return ParseObject(object, message, depth + 1);
  }

  // A well-known type with its own JSON form (Timestamp, Struct, wrappers, ...): protobuf's parser
  // reads the subtree, and the result merges in as a duplicate key would in protobuf.
  bool ParseSpecial(od::value& value, Message* message, int depth) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    const std::string& name = message->GetDescriptor()->full_name();
    if (type == od::json_type::array && name != "google.protobuf.ListValue" &&
        name != "google.protobuf.Value") {
      // Not a list, whatever protobuf's flattening of nested arrays would make of it.
      return FailType(value, "a " + name);
    }
    if (type == od::json_type::object && name == "google.protobuf.ListValue") {
      // protobuf reads {"values": [...]} in a field as the plain message, but not at its root.
      od::object object;
      if (auto e = value.get_object().get(object)) return FailJson(e);
      return ParseObject(object, message, depth + 1);
    }
    // On-Demand skips a subtree by its brackets alone, so the subtree is checked here, and a
    // scalar is read, which makes the iteration check what follows it.
    std::string_view raw;
    if (type == od::json_type::object || type == od::json_type::array) {
      if (type == od::json_type::object) {
        od::object object;
        if (auto e = value.get_object().get(object)) return FailJson(e);
        if (auto e = object.raw_json().get(raw)) return FailJson(e);
      } else {
        od::array array;
        if (auto e = value.get_array().get(array)) return FailJson(e);
        if (auto e = array.raw_json().get(raw)) return FailJson(e);
      }
      thread_local simdjson::dom::parser validator;
      if (auto e = validator.parse(raw.data(), raw.size()).error()) {
        return Fail("invalid JSON: " + std::string(JsonErrorText(e)));
      }
    } else {
      raw = TrimSpaces(value.raw_json_token());
      simdjson::error_code e = simdjson::SUCCESS;
      if (type == od::json_type::string) {
        std::string_view text;
        e = value.get_string().get(text);
      } else if (type == od::json_type::number) {
        double number;
        e = value.get_double().get(number);
        if (e == simdjson::NUMBER_ERROR) return Fail("invalid number " + Quote(raw));
      } else {
        bool boolean;
        e = value.get_bool().get(boolean);
      }
      if (e) return FailJson(e);
    }
    if (depth + ObjectDepth(raw) > kMaxObjectDepth) {
      return Fail("more than " + std::to_string(kMaxObjectDepth) + " nested objects");
    }
    // The binary that protobuf's converter makes of the subtree, merged as protobuf merges a key
    // given twice: it writes explicit defaults, so a later {"wStr": ""} clears an earlier "RED".
    const Descriptor* descriptor = message->GetDescriptor();
    const google::protobuf::DescriptorPool* pool = descriptor->file()->pool();
    std::unique_ptr<google::protobuf::util::TypeResolver> own_resolver;
    google::protobuf::util::TypeResolver* resolver = GeneratedTypeResolver();
    if (pool != google::protobuf::DescriptorPool::generated_pool()) {
      own_resolver.reset(google::protobuf::util::NewTypeResolverForDescriptorPool(
          std::string(kTypeUrlPrefix), pool));
      resolver = own_resolver.get();
    }
    google::protobuf::util::JsonParseOptions options;
    options.ignore_unknown_fields = false;
    std::string binary;
    google::protobuf::util::Status status;
    try {
      status = google::protobuf::util::JsonToBinaryString(
          resolver, std::string(kTypeUrlPrefix) + "/" + descriptor->full_name(),
          google::protobuf::StringPiece(raw.data(), raw.size()), &binary, options);
    } catch (const std::exception& e) {
      // protobuf 3.21 CHECK-fails on some inputs, e.g. an Any with a field before "@type".
      return Fail("protobuf's parser fails on this " + descriptor->full_name() + ": " + e.what());
    }
    if (!status.ok()) {
      std::string text(status.message().data(), status.message().size());
      text.resize(std::min(text.find('\n'), text.size()));
      return Fail(text);
    }
    if (!message->MergeFromString(binary)) return Fail("invalid " + descriptor->full_name());
    return true;
  }

  static google::protobuf::util::TypeResolver* GeneratedTypeResolver() {
    static google::protobuf::util::TypeResolver* const resolver =
        google::protobuf::util::NewTypeResolverForDescriptorPool(
            std::string(kTypeUrlPrefix), google::protobuf::DescriptorPool::generated_pool());
    return resolver;
  }

  // How deeply objects nest in a JSON text (strings skipped).
  static int ObjectDepth(std::string_view raw) {
    int depth = 0, deepest = 0;
    bool in_string = false;
    for (std::size_t i = 0; i < raw.size(); ++i) {
      const char c = raw[i];
      if (in_string) {
        if (c == '\\') {
          ++i;
        } else if (c == '"') {
          in_string = false;
        }
      } else if (c == '"') {
        in_string = true;
      } else if (c == '{') {
        deepest = std::max(deepest, ++depth);
      } else if (c == '}') {
        --depth;
      }
    }
    return deepest;
  }

  bool ParseRepeated(od::value& value, Message* message, const FieldDescriptor* field, int depth) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type == od::json_type::null) {
      bool is_null;
      if (!IsNull(value, &is_null)) return false;
      // protobuf reads a null where null is a value as one null element, elsewhere as [].
      if (IsValueMessage(field)) SetNullValue(message->GetReflection()->AddMessage(message, field));
      if (IsNullValueEnum(field)) message->GetReflection()->AddEnumValue(message, field, 0);
      return true;
    }
    if (type != od::json_type::array) return FailType(value, "an array");
    const char* const array_text = value.raw_json_token().data();  // at its '['
    od::array array;
    if (auto e = value.get_array().get(array)) return FailJson(e);
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) {
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
      auto& column = *message->GetReflection()->MutableRepeatedField<double>(message, field);
#pragma GCC diagnostic pop
      if (ScanDoubles(array_text, input_.data() + input_.size(), &column)) {
        std::string_view skipped;  // simdjson's iterator moves past the array
        if (auto e = array.raw_json().get(skipped)) return FailJson(e);
        return true;
      }
      return ParseDoubles(array, column);
    }
    std::size_t index = 0;
    for (auto element : array) {
      od::value item;
      if (auto e = element.get(item)) return FailJson(e);
      if (!ParseElement(item, message, field, depth)) return InIndex(index);
      ++index;
    }
    return true;
  }

  // A column element by element, after ScanDoubles declined it: this names the element that fails.
  bool ParseDoubles(od::array& array, RepeatedField<double>& column) {
    std::size_t index = 0;
    for (auto element : array) {
      od::value item;
      if (auto e = element.get(item)) return FailJson(e);
      double v;
      if (!FastDouble(item, &v)) {
        bool is_null;
        if (!IsNull(item, &is_null)) return InIndex(index);
        if (is_null) {
          Fail("null is not a number; a repeated field has no null elements");
          return InIndex(index);
        }
        if (!ReadDouble(item, &v)) return InIndex(index);
      }
      column.Add(v);
      ++index;
    }
    return true;
  }

  bool ParseElement(od::value& value, Message* message, const FieldDescriptor* field, int depth) {
    const Reflection* reflection = message->GetReflection();
    bool is_null;
    if (!IsNull(value, &is_null)) return false;
    if (is_null) {
      // protobuf keeps a null element only where null is a value; elsewhere it drops it, which
      // would shift the columns of a track, so it is refused here (README: JSON).
      if (IsValueMessage(field)) return SetNullValue(reflection->AddMessage(message, field));
      if (IsNullValueEnum(field)) {
        reflection->AddEnumValue(message, field, 0);
        return true;
      }
      return Fail("null is not allowed as an element of a repeated field");
    }
    switch (field->cpp_type()) {
      case FieldDescriptor::CPPTYPE_DOUBLE: {
        double v;
        if (!ReadDouble(value, &v)) return false;
        reflection->AddDouble(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_FLOAT: {
        float v;
        if (!ReadFloat(value, &v)) return false;
        reflection->AddFloat(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_INT32: {
        std::int32_t v;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        reflection->AddInt32(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_INT64: {
        std::int64_t v;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        reflection->AddInt64(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_UINT32: {
        std::uint32_t v;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        reflection->AddUInt32(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_UINT64: {
        std::uint64_t v;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        reflection->AddUInt64(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_BOOL: {
        bool v;
        if (!ReadBool(value, &v)) return false;
        reflection->AddBool(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_ENUM: {
        int v;
        if (!ReadEnum(value, field->enum_type(), &v)) return false;
        reflection->AddEnumValue(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_STRING: {
        if (field->type() == FieldDescriptor::TYPE_BYTES) {
          std::string v;
          if (!ReadBytes(value, &v)) return false;
          reflection->AddString(message, field, std::move(v));
          return true;
        }
        std::string_view v;
        if (!ReadString(value, &v)) return false;
        reflection->AddString(message, field, std::string(v));
        return true;
      }
      case FieldDescriptor::CPPTYPE_MESSAGE:
        return ParseMessageValue(value, reflection->AddMessage(message, field), depth);
    }
    return Fail("unsupported field type");
  }

  // A JSON object of key -> value; keys are strings, converted to the key type.
  bool ParseMap(od::value& value, Message* message, const FieldDescriptor* field, int depth) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type == od::json_type::null) {
      bool is_null;
      return IsNull(value, &is_null);
    }
    if (type != od::json_type::object) return FailType(value, "an object (a map)");
    if (depth + 1 > kMaxObjectDepth) {
      return Fail("more than " + std::to_string(kMaxObjectDepth) + " nested objects");
    }
    od::object object;
    if (auto e = value.get_object().get(object)) return FailJson(e);
    const FieldDescriptor* key_field = field->message_type()->map_key();
    const FieldDescriptor* value_field = field->message_type()->map_value();
    const Reflection* reflection = message->GetReflection();
    // protobuf refuses a key written twice in one object, and otherwise lets a later entry for
    // the same key ("1" and "+1", or the map field given twice) replace the earlier one.
    std::unordered_set<std::string_view> written;   // simdjson keeps unescaped keys to the end
    std::unordered_map<std::string, int> entry_of;  // by the key's value
    for (int i = 0; i < reflection->FieldSize(*message, field); ++i) {
      entry_of[KeyOf(reflection->GetRepeatedMessage(*message, field, i), key_field)] = i;
    }
    for (auto member : object) {
      od::field entry_json;
      if (auto e = std::move(member).get(entry_json)) return FailJson(e);
      std::string_view key;
      if (auto e = entry_json.unescaped_key().get(key)) return FailJson(e);
      if (!written.insert(key).second) {
        InKey(key);
        return Fail("map key given twice");
      }
      Message* entry = reflection->AddMessage(message, field);
      if (!SetMapKey(key, entry, key_field)) return InKey(key);
      const int last = reflection->FieldSize(*message, field) - 1;
      const auto [it, is_new] = entry_of.emplace(KeyOf(*entry, key_field), last);
      if (!is_new) {
        reflection->SwapElements(message, field, it->second, last);
        reflection->RemoveLast(message, field);
        entry = reflection->MutableRepeatedMessage(message, field, it->second);
      }
      od::value item = entry_json.value();
      bool is_null;
      if (!IsNull(item, &is_null)) return InKey(key);
      const Reflection* entry_reflection = entry->GetReflection();
      if (is_null) {
        // protobuf keeps the key with a default value.
        if (value_field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
          Message* v = entry_reflection->MutableMessage(entry, value_field);
          if (IsValueMessage(value_field)) SetNullValue(v);
        }
        continue;
      }
      if (!ParseSingular(item, entry, value_field, depth + 1)) return InKey(key);
    }
    return true;
  }

  // A map entry's key as text, to find entries with the same key.
  static std::string KeyOf(const Message& entry, const FieldDescriptor* key_field) {
    const Reflection* r = entry.GetReflection();
    switch (key_field->cpp_type()) {
      case FieldDescriptor::CPPTYPE_STRING:
        return r->GetString(entry, key_field);
      case FieldDescriptor::CPPTYPE_BOOL:
        return r->GetBool(entry, key_field) ? "true" : "false";
      case FieldDescriptor::CPPTYPE_INT32:
        return std::to_string(r->GetInt32(entry, key_field));
      case FieldDescriptor::CPPTYPE_INT64:
        return std::to_string(r->GetInt64(entry, key_field));
      case FieldDescriptor::CPPTYPE_UINT32:
        return std::to_string(r->GetUInt32(entry, key_field));
      case FieldDescriptor::CPPTYPE_UINT64:
        return std::to_string(r->GetUInt64(entry, key_field));
      default:
        return {};
    }
  }

  bool SetMapKey(std::string_view key, Message* entry, const FieldDescriptor* key_field) {
    const Reflection* reflection = entry->GetReflection();
    const auto invalid = [&] {
      return Fail("invalid map key " + Quote(key) + " for " +
                  std::string(key_field->cpp_type_name()));
    };
    switch (key_field->cpp_type()) {
      case FieldDescriptor::CPPTYPE_STRING:
        reflection->SetString(entry, key_field, std::string(key));
        return true;
      case FieldDescriptor::CPPTYPE_BOOL:
        if (key != "true" && key != "false") return invalid();
        reflection->SetBool(entry, key_field, key == "true");
        return true;
      case FieldDescriptor::CPPTYPE_INT32: {
        std::int32_t v;
        if (!StringToInteger(key, &v)) return invalid();
        reflection->SetInt32(entry, key_field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_INT64: {
        std::int64_t v;
        if (!StringToInteger(key, &v)) return invalid();
        reflection->SetInt64(entry, key_field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_UINT32: {
        std::uint32_t v;
        if (!StringToInteger(key, &v)) return invalid();
        reflection->SetUInt32(entry, key_field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_UINT64: {
        std::uint64_t v;
        if (!StringToInteger(key, &v)) return invalid();
        reflection->SetUInt64(entry, key_field, v);
        return true;
      }
      default:
        return invalid();
    }
  }

  od::document& doc_;
  std::string_view input_;
  std::string reason_;
  std::vector<std::string> path_;  // innermost first
};

std::optional<Error> ParsePadded(od::parser& parser, const simdjson::padded_string_view& input,
                                 Message* message) {
  od::document doc;
  if (auto e = parser.iterate(input).get(doc)) {
    return InvalidArgument("invalid JSON: " + std::string(JsonErrorText(e)));
  }
  Parser reader(doc, std::string_view(input.data(), input.length()));
  if (reader.ParseRoot(message)) return std::nullopt;
  message->Clear();
  return InvalidArgument(reader.ErrorMessage());
}

// Documents up to kReusedParserMax_bytes share one parser a thread; `padded` has the padding in
// its capacity.
std::optional<Error> ParseWithThreadParser(const std::string& padded, Message* message) {
  thread_local od::parser parser;
  return ParsePadded(parser,
                     simdjson::padded_string_view(padded.data(), padded.size(), padded.capacity()),
                     message);
}

}  // namespace

static_assert(kJsonPadding_bytes >= simdjson::SIMDJSON_PADDING);

std::optional<Error> ParseJsonInPlace(const std::string& json, Message* message) {
  if (json.capacity() - json.size() < kJsonPadding_bytes || json.size() > kReusedParserMax_bytes) {
    return ParseJson(json, message);
  }
  message->Clear();
  return ParseWithThreadParser(json, message);
}

std::optional<Error> ParseJson(std::string_view json, Message* message) {
  message->Clear();
  if (json.size() <= kReusedParserMax_bytes) {
    thread_local std::string buffer;
    buffer.reserve(json.size() + simdjson::SIMDJSON_PADDING);
    buffer.assign(json);
    return ParseWithThreadParser(buffer, message);
  }
  od::parser parser;
  const simdjson::padded_string padded(json.data(), json.size());
  return ParsePadded(parser, padded, message);
}

}  // namespace radalign::api
