#include "api/json/descriptor_walker.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/reflection.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "api/json/number_reader.h"
#include "api/json/schema_support.h"

namespace radalign::api::json {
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
// How much of an offending value an error message quotes.
constexpr std::size_t kQuoteMax_chars = 40;

// Both names of the mapping: the lowerCamelCase json_name and the proto field name.
const FieldDescriptor* FindField(const Descriptor* type, std::string_view key) {
  for (int i = 0; i < type->field_count(); ++i) {
    const FieldDescriptor* field = type->field(i);
    if (field->json_name() == key || field->name() == key) return field;
  }
  return nullptr;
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
    default:
      return "number";
  }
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

// simdjson finds that the structure does not close where the input ends before it reads a value,
// and reports it at byte 0 as one error for two causes; the text tells them apart, and where.
std::string UnclosedText(std::string_view input) {
  const std::string unknown =
      "invalid JSON: " + std::string(JsonErrorText(simdjson::INCOMPLETE_ARRAY_OR_OBJECT));
  int depth = 0;
  bool in_string = false;
  for (std::size_t i = 0; i < input.size(); ++i) {
    const char c = input[i];
    if (in_string) {
      i += c == '\\';  // an escaped character cannot end the string
      in_string = c != '"';
    } else if (c == '"') {
      in_string = true;
    } else if (c == '{' || c == '[') {
      ++depth;
    } else if ((c == '}' || c == ']') && --depth <= 0) {
      const std::size_t rest = input.find_first_not_of(" \t\r\n", i + 1);
      if (depth < 0 || rest == std::string_view::npos) return unknown;
      return "invalid JSON at byte " + std::to_string(rest) +
             ": trailing content after the top-level object";
    }
  }
  if (depth == 0) return unknown;
  return "invalid JSON: truncated JSON (the input ends inside " + std::to_string(depth) +
         (depth == 1 ? " object or array)" : " objects or arrays)");
}

// Fills a message from an on-demand simdjson document, driven by the message's descriptor. Each
// function returns false after recording the error; the callers on the way out add their path
// segment, so the hot path never builds a path.
class Walker {
 public:
  Walker(od::document& doc, std::string_view input) : doc_(doc), input_(input) {}

  bool ParseRoot(Message* message) {
    if (const std::string reason = UnsupportedMessage(message->GetDescriptor()); !reason.empty()) {
      return FailUnsupported(NotSupportedText(reason));
    }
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
  // kInvalidArgument, or kUnimplemented for a construct the codec does not handle.
  ErrorCode code() const { return code_; }

 private:
  bool Fail(std::string reason) {
    reason_ = std::move(reason);
    return false;
  }
  bool FailUnsupported(std::string reason) {
    code_ = ErrorCode::kUnimplemented;
    return Fail(std::move(reason));
  }
  bool FailJson(simdjson::error_code error, std::string_view text = {}) {
    if (error == simdjson::INCOMPLETE_ARRAY_OR_OBJECT && text.empty()) {
      reason_ = UnclosedText(input_);
      return false;
    }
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
  // tokenizer reads them. Only cold paths come here.
  bool ReadNumber(od::value& value, Number* out) {
    const std::string_view token = TrimSpaces(value.raw_json_token());
    if (!IsJsonNumber(token)) return Fail("invalid number " + Quote(token));
    *out = ReadNumberToken(token);
    if (out->kind == Number::Kind::kDouble && !std::isfinite(out->d)) {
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
    // A field given twice (by one name or by both) is refused: parsers disagree on which value
    // wins, and a request that two of them read differently must not reach the fit.
    std::vector<bool> seen(static_cast<std::size_t>(type->field_count()), false);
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
      if (const std::string reason = UnsupportedConstruct(descriptor); !reason.empty()) {
        FailUnsupported(UnsupportedFieldText(descriptor, reason));
        return In(descriptor->name());
      }
      if (seen[static_cast<std::size_t>(descriptor->index())]) {
        In(descriptor->name());
        return Fail("given twice in one object (a duplicate key is refused)");
      }
      seen[static_cast<std::size_t>(descriptor->index())] = true;
      od::value value = field.value();
      if (!ParseField(value, message, descriptor, depth)) return In(descriptor->name());
    }
    return true;
  }

  bool ParseField(od::value& value, Message* message, const FieldDescriptor* field, int depth) {
    if (field->is_repeated()) return ParseRepeated(value, message, field, depth);
    bool is_null = false;
    if (!IsNull(value, &is_null)) return false;
    if (is_null) return true;  // null is the default
    return ParseValue(value, message, field, depth);
  }

  // A non-null value of the field's type, set in a singular field or added to a repeated one.
  bool ParseValue(od::value& value, Message* message, const FieldDescriptor* field, int depth) {
    const Reflection* r = message->GetReflection();
    const bool add = field->is_repeated();
    switch (field->cpp_type()) {
      case FieldDescriptor::CPPTYPE_DOUBLE: {
        double v;
        if (!ReadDouble(value, &v)) return false;
        add ? r->AddDouble(message, field, v) : r->SetDouble(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_INT32: {
        std::int32_t v = 0;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        add ? r->AddInt32(message, field, v) : r->SetInt32(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_INT64: {
        std::int64_t v = 0;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        add ? r->AddInt64(message, field, v) : r->SetInt64(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_UINT32: {
        std::uint32_t v = 0;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        add ? r->AddUInt32(message, field, v) : r->SetUInt32(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_UINT64: {
        std::uint64_t v = 0;
        if (!ReadInteger(value, field->cpp_type(), &v)) return false;
        add ? r->AddUInt64(message, field, v) : r->SetUInt64(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_BOOL: {
        bool v = false;
        if (!ReadBool(value, &v)) return false;
        add ? r->AddBool(message, field, v) : r->SetBool(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_ENUM: {
        int v = 0;
        if (!ReadEnum(value, field->enum_type(), &v)) return false;
        add ? r->AddEnumValue(message, field, v) : r->SetEnumValue(message, field, v);
        return true;
      }
      case FieldDescriptor::CPPTYPE_STRING: {
        std::string_view v;
        if (!ReadString(value, &v)) return false;
        add ? r->AddString(message, field, std::string(v))
            : r->SetString(message, field, std::string(v));
        return true;
      }
      case FieldDescriptor::CPPTYPE_MESSAGE:
        return ParseMessageValue(
            value, add ? r->AddMessage(message, field) : r->MutableMessage(message, field), depth);
      case FieldDescriptor::CPPTYPE_FLOAT:
        break;  // refused in ParseObject (schema_support.h)
    }
    return FailUnsupported(UnsupportedFieldText(field, "this field type"));
  }

  bool ParseMessageValue(od::value& value, Message* message, int depth) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type != od::json_type::object) return FailType(value, "an object");
    od::object object;
    if (auto e = value.get_object().get(object)) return FailJson(e);
    return ParseObject(object, message, depth + 1);
  }

  bool ParseRepeated(od::value& value, Message* message, const FieldDescriptor* field, int depth) {
    od::json_type type;
    if (auto e = value.type().get(type)) return FailJson(e);
    if (type == od::json_type::null) {
      bool is_null = false;
      return IsNull(value, &is_null);  // as [], as in protobuf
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
        bool is_null = false;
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
    bool is_null = false;
    if (!IsNull(value, &is_null)) return false;
    if (is_null) {
      // protobuf drops a null element, which would shift the columns of a track, so it is refused
      // here (README: JSON).
      return Fail("null is not allowed as an element of a repeated field");
    }
    return ParseValue(value, message, field, depth);
  }

  od::document& doc_;
  std::string_view input_;
  std::string reason_;
  ErrorCode code_ = ErrorCode::kInvalidArgument;
  std::vector<std::string> path_;  // innermost first
};

}  // namespace

std::optional<Error> ParseDocument(od::parser& parser, const simdjson::padded_string_view& input,
                                   Message* message) {
  od::document doc;
  if (auto e = parser.iterate(input).get(doc)) {
    return InvalidArgument("invalid JSON: " + std::string(JsonErrorText(e)));
  }
  Walker walker(doc, std::string_view(input.data(), input.length()));
  if (walker.ParseRoot(message)) return std::nullopt;
  message->Clear();
  return Error{walker.code(), walker.ErrorMessage()};
}

}  // namespace radalign::api::json
