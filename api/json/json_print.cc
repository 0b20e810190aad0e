// api::PrintJson: proto3 JSON written from the message descriptors, byte for byte what protobuf
// 3.21's MessageToJsonString writes with the same options (add_whitespace for kPretty, everything
// else default), at several times its speed (BENCHMARKS.md, "JSON parse and print"). The parts of
// protobuf's output this mirrors:
//   - fields in field-number order, the present ones only (Reflection::ListFields), lowerCamelCase
//     json_name; enums by name, unknown numbers as numbers; 64-bit integers as strings;
//   - doubles as "%.15g" when that reads back exactly, else "%.17g" (SimpleDtoa); "NaN",
//     "Infinity", "-Infinity" as strings;
//   - strings escaped as JsonEscaping::Escape does (control and some invisible characters, '<'
//     and '>' as \uXXXX; bytes that are not UTF-8 dropped);
//   - pretty: one space of indent per level, a newline after a top-level object.
// A field the codec does not handle (api/json/schema_support.h: maps, oneofs, well-known types,
// bytes, floats, ...) is refused with kUnimplemented; a well-known type at the top level is
// protobuf's to print (well_known_json.h).
#include <google/protobuf/descriptor.h>
#include <google/protobuf/reflection.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "api/json/json.h"
#include "api/json/schema_support.h"
#include "api/json/well_known_json.h"

namespace radalign::api {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// ---- Numbers ------------------------------------------------------------------------------------

// printf("%.*g", precision) of a value whose decimal digits `digits` (no trailing zeros) and
// exponent `exponent` (d.ddd x 10^exponent) are those %.{precision}g would print.
std::size_t FormatG(bool negative, std::string_view digits, int exponent, int precision,
                    char* out) {
  char* p = out;
  if (negative) *p++ = '-';
  const int n = static_cast<int>(digits.size());
  if (exponent < -4 || exponent >= precision) {
    *p++ = digits[0];
    if (n > 1) {
      *p++ = '.';
      for (int i = 1; i < n; ++i) *p++ = digits[i];
    }
    *p++ = 'e';
    *p++ = exponent < 0 ? '-' : '+';
    const int magnitude = exponent < 0 ? -exponent : exponent;
    if (magnitude < 10) *p++ = '0';
    p = std::to_chars(p, p + 4, magnitude).ptr;
  } else if (exponent >= 0) {
    for (int i = 0; i <= exponent; ++i) *p++ = i < n ? digits[i] : '0';
    if (n > exponent + 1) {
      *p++ = '.';
      for (int i = exponent + 1; i < n; ++i) *p++ = digits[i];
    }
  } else {
    *p++ = '0';
    *p++ = '.';
    for (int i = -1; i > exponent; --i) *p++ = '0';
    for (int i = 0; i < n; ++i) *p++ = digits[i];
  }
  return static_cast<std::size_t>(p - out);
}

// SimpleDtoa's check: strtod gives the value back.
bool ReadsBack(double value, char* begin, char* end) {
  *end = '\0';
  return std::strtod(begin, nullptr) == value;
}

// protobuf's SimpleDtoa: "%.{kShort}g" (15) if that reads back as the same value, else
// "%.{kLong}g" (17). From the shortest round-trip digits (n of them):
// n <= kShort means "%.{kShort}g" prints exactly those digits (for a normal number, half an ulp is
// less than half a unit of the kShort-th digit, so rounding to kShort digits lands on them);
// n == kLong means "%.{kLong}g" does (the shortest of that length is the nearest); in between,
// "%.{kLong}g" has digits beyond the shortest ones and std::to_chars writes them.
std::size_t FormatShortOrLong(double value, char* out) {
  constexpr int kShort = 15, kLong = 17;
  if (value != 0 && std::abs(value) < 2 * std::numeric_limits<double>::min()) {
    // Subnormal or nearly: the argument above needs a full significand. Do as protobuf does.
    char* end = std::to_chars(out, out + 48, value, std::chars_format::general, kShort).ptr;
    if (!ReadsBack(value, out, end)) {
      end = std::to_chars(out, out + 48, value, std::chars_format::general, kLong).ptr;
    }
    return static_cast<std::size_t>(end - out);
  }
  if (value == 0) {
    if (std::signbit(value)) {
      out[0] = '-';
      out[1] = '0';
      return 2;
    }
    out[0] = '0';
    return 1;
  }
  char scientific[48];
  const auto end = std::to_chars(scientific, scientific + sizeof scientific, value,
                                 std::chars_format::scientific)
                       .ptr;
  // "-d.ddde-XX"
  const char* p = scientific;
  const bool negative = *p == '-';
  if (negative) ++p;
  char digits[24];
  int n = 0;
  for (; p < end && *p != 'e'; ++p) {
    if (*p != '.') digits[n++] = *p;
  }
  int exponent = 0;
  std::from_chars(p + 1 + (p[1] == '+' ? 1 : 0), end, exponent);
  if (n > kShort && n < kLong) {
    return static_cast<std::size_t>(
        std::to_chars(out, out + 48, value, std::chars_format::general, kLong).ptr - out);
  }
  return FormatG(negative, std::string_view(digits, n), exponent, n <= kShort ? kShort : kLong,
                 out);
}

void AppendDouble(double value, std::string* out) {
  if (std::isnan(value)) {
    out->append("\"NaN\"");
  } else if (std::isinf(value)) {
    out->append(value > 0 ? "\"Infinity\"" : "\"-Infinity\"");
  } else {
    char buffer[48];
    out->append(buffer, FormatShortOrLong(value, buffer));
  }
}

template <class Int>
void AppendInteger(Int value, bool quoted, std::string* out) {
  char buffer[24];
  const auto end = std::to_chars(buffer, buffer + sizeof buffer, value).ptr;
  if (quoted) out->push_back('"');
  out->append(buffer, end);
  if (quoted) out->push_back('"');
}

// ---- Strings ------------------------------------------------------------------------------------

constexpr char kHex[] = "0123456789abcdef";

void AppendU16(std::uint32_t unit, std::string* out) {
  const char escaped[6] = {
      '\\',           'u', kHex[(unit >> 12) & 15], kHex[(unit >> 8) & 15], kHex[(unit >> 4) & 15],
      kHex[unit & 15]};
  out->append(escaped, 6);
}

// Whether protobuf escapes the code point, and how (json_escaping.cc, EscapeCodePoint).
bool AppendEscaped(std::uint32_t cp, std::string* out) {
  if (cp < 0xa0) {
    switch (cp) {
      case '"':
        out->append("\\\"");
        return true;
      case '\\':
        out->append("\\\\");
        return true;
      case '\b':
        out->append("\\b");
        return true;
      case '\t':
        out->append("\\t");
        return true;
      case '\n':
        out->append("\\n");
        return true;
      case '\f':
        out->append("\\f");
        return true;
      case '\r':
        out->append("\\r");
        return true;
      default:
        // C0 and C1 controls, DEL, and '<' and '>' for HTML.
        if (cp < 0x20 || cp >= 0x7f || cp == '<' || cp == '>') {
          AppendU16(cp, out);
          return true;
        }
        return false;
    }
  }
  const bool invisible = cp == 0xfeff || cp == 0xfff9 || cp == 0xfffa || cp == 0xfffb ||
                         cp == 0x00ad || cp == 0x06dd || cp == 0x070f || cp == 0x17b4 ||
                         cp == 0x17b5 || (cp >= 0x0600 && cp <= 0x0603) ||
                         (cp >= 0x200b && cp <= 0x200f) || (cp >= 0x2028 && cp <= 0x202e) ||
                         (cp >= 0x2060 && cp <= 0x2064) || (cp >= 0x206a && cp <= 0x206f);
  if (invisible) {
    AppendU16(cp, out);
    return true;
  }
  if (cp == 0xe0001 || (cp >= 0x1d173 && cp <= 0x1d17a) || (cp >= 0xe0020 && cp <= 0xe007f)) {
    const std::uint32_t v = cp - 0x10000;
    AppendU16(0xd800 + (v >> 10), out);
    AppendU16(0xdc00 + (v & 0x3ff), out);
    return true;
  }
  return false;
}

// JsonEscaping::Escape: UTF-8 in, code points that need it escaped, the bytes of a malformed
// sequence (as far as it was read) dropped.
void AppendString(std::string_view text, std::string* out) {
  out->push_back('"');
  const bool plain = std::all_of(text.begin(), text.end(), [](char c) {
    return static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7f &&
           c != '"' && c != '\\' && c != '<' && c != '>';
  });
  if (plain) {
    out->append(text);
    out->push_back('"');
    return;
  }
  std::size_t i = 0;
  while (i < text.size()) {
    const std::size_t start = i;
    std::uint32_t cp = static_cast<unsigned char>(text[i++]);
    int more = 0;
    bool ok = true;
    if (cp >= 0x80) {
      if (cp <= 0xbf) {
        ok = false;
      } else if (cp <= 0xdf) {
        cp &= 0x1f;
        more = 1;
      } else if (cp <= 0xef) {
        cp &= 0x0f;
        more = 2;
      } else if (cp <= 0xf7) {
        cp &= 0x07;
        more = 3;
      } else {
        ok = false;
      }
    }
    while (ok && more > 0 && i < text.size()) {
      const std::uint32_t c = static_cast<unsigned char>(text[i++]);
      --more;
      cp = (cp << 6) | (c & 0x3f);
      if (c < 0x80 || c > 0xbf) ok = false;
    }
    if (!ok || more > 0) continue;                               // malformed or cut short: dropped
    if ((cp & 0xfffff800) == 0xd800 || cp > 0x10ffff) continue;  // a surrogate or beyond Unicode
    if (!AppendEscaped(cp, out)) out->append(text.substr(start, i - start));
  }
  out->push_back('"');
}

// ---- Messages -----------------------------------------------------------------------------------

class Printer {
 public:
  Printer(bool pretty, std::string* out) : pretty_(pretty), out_(out) {}

  bool PrintRoot(const Message& message) {
    if (!PrintMessage(message)) return false;
    if (pretty_) out_->push_back('\n');
    return true;
  }
  // Why PrintRoot failed: a field the codec does not handle.
  const std::string& error() const { return error_; }

 private:
  void NewLine() {
    if (!pretty_) return;
    out_->push_back('\n');
    out_->append(static_cast<std::size_t>(depth_), ' ');
  }
  // Before each member or element: a comma after the first, then the indent.
  void Next(bool* first) {
    if (!*first) out_->push_back(',');
    *first = false;
    NewLine();
  }
  void Key(std::string_view name) {
    out_->push_back('"');
    out_->append(name);
    out_->append(pretty_ ? "\": " : "\":");
  }
  void Close(char bracket, bool empty) {
    --depth_;
    if (!empty) NewLine();
    out_->push_back(bracket);
  }

  bool PrintMessage(const Message& message) {
    std::vector<const FieldDescriptor*> fields;
    message.GetReflection()->ListFields(message, &fields);
    out_->push_back('{');
    ++depth_;
    bool first = true;
    for (const FieldDescriptor* field : fields) {
      if (const std::string reason = json::UnsupportedConstruct(field); !reason.empty()) {
        error_ = json::UnsupportedFieldText(field, reason);
        return false;
      }
      Next(&first);
      Key(field->json_name());
      if (field->is_repeated()) {
        if (!PrintRepeated(message, field)) return false;
      } else if (!PrintSingular(message, field)) {
        return false;
      }
    }
    Close('}', first);
    return true;
  }

  bool PrintSingular(const Message& message, const FieldDescriptor* field) {
    const Reflection* r = message.GetReflection();
    switch (field->cpp_type()) {
      case FieldDescriptor::CPPTYPE_DOUBLE:
        AppendDouble(r->GetDouble(message, field), out_);
        return true;
      case FieldDescriptor::CPPTYPE_INT32:
        AppendInteger(r->GetInt32(message, field), false, out_);
        return true;
      case FieldDescriptor::CPPTYPE_INT64:
        AppendInteger(r->GetInt64(message, field), true, out_);
        return true;
      case FieldDescriptor::CPPTYPE_UINT32:
        AppendInteger(r->GetUInt32(message, field), false, out_);
        return true;
      case FieldDescriptor::CPPTYPE_UINT64:
        AppendInteger(r->GetUInt64(message, field), true, out_);
        return true;
      case FieldDescriptor::CPPTYPE_BOOL:
        out_->append(r->GetBool(message, field) ? "true" : "false");
        return true;
      case FieldDescriptor::CPPTYPE_ENUM:
        AppendEnum(field, r->GetEnumValue(message, field));
        return true;
      case FieldDescriptor::CPPTYPE_STRING:
        AppendString(r->GetString(message, field), out_);
        return true;
      case FieldDescriptor::CPPTYPE_MESSAGE:
        return PrintMessage(r->GetMessage(message, field));
      case FieldDescriptor::CPPTYPE_FLOAT:
        break;  // refused in PrintMessage (schema_support.h)
    }
    return true;
  }

  bool PrintRepeated(const Message& message, const FieldDescriptor* field) {
    const Reflection* r = message.GetReflection();
    const int size = r->FieldSize(message, field);
    out_->push_back('[');
    ++depth_;
    bool first = true;
    if (field->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) {
      // The hot path of a response: columns of samples and residuals.
      for (const double v : r->GetRepeatedFieldRef<double>(message, field)) {
        Next(&first);
        AppendDouble(v, out_);
      }
      Close(']', first);
      return true;
    }
    for (int i = 0; i < size; ++i) {
      Next(&first);
      switch (field->cpp_type()) {
        case FieldDescriptor::CPPTYPE_DOUBLE:
        case FieldDescriptor::CPPTYPE_FLOAT:
          break;  // above; refused in PrintMessage
        case FieldDescriptor::CPPTYPE_INT32:
          AppendInteger(r->GetRepeatedInt32(message, field, i), false, out_);
          break;
        case FieldDescriptor::CPPTYPE_INT64:
          AppendInteger(r->GetRepeatedInt64(message, field, i), true, out_);
          break;
        case FieldDescriptor::CPPTYPE_UINT32:
          AppendInteger(r->GetRepeatedUInt32(message, field, i), false, out_);
          break;
        case FieldDescriptor::CPPTYPE_UINT64:
          AppendInteger(r->GetRepeatedUInt64(message, field, i), true, out_);
          break;
        case FieldDescriptor::CPPTYPE_BOOL:
          out_->append(r->GetRepeatedBool(message, field, i) ? "true" : "false");
          break;
        case FieldDescriptor::CPPTYPE_ENUM:
          AppendEnum(field, r->GetRepeatedEnumValue(message, field, i));
          break;
        case FieldDescriptor::CPPTYPE_STRING:
          AppendString(r->GetRepeatedString(message, field, i), out_);
          break;
        case FieldDescriptor::CPPTYPE_MESSAGE:
          if (!PrintMessage(r->GetRepeatedMessage(message, field, i))) return false;
          break;
      }
    }
    Close(']', first);
    return true;
  }

  void AppendEnum(const FieldDescriptor* field, int number) {
    if (const auto* value = field->enum_type()->FindValueByNumber(number)) {
      out_->push_back('"');
      out_->append(value->name());
      out_->push_back('"');
    } else {
      AppendInteger(number, false, out_);
    }
  }

  bool pretty_;
  std::string* out_;
  int depth_ = 0;
  std::string error_;
};

}  // namespace

Result<std::string> PrintJson(const Message& message, JsonStyle style) {
  // At the top level a well-known type is protobuf's to print, newline and all.
  if (json::IsWellKnownType(message.GetDescriptor())) {
    return json::PrintWellKnownJson(message, style == JsonStyle::kPretty);
  }
  std::string out;
  // About 2.5 bytes of JSON per byte of binary for columns of doubles; saves the regrowth copies.
  out.reserve(message.ByteSizeLong() * 5 / 2 + 64);
  Printer printer(style == JsonStyle::kPretty, &out);
  if (printer.PrintRoot(message)) return out;
  return Error{ErrorCode::kUnimplemented, "printing JSON: " + printer.error()};
}

}  // namespace radalign::api
