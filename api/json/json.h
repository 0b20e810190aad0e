// proto3 JSON for the API layer (API.md: HTTP bodies and CLI files are the proto3 JSON mapping).
//
// ParseJson is simdjson (On-Demand) driven by the message's descriptors, so it serves any message
// built of the constructs radalign.v1 uses (api/json/schema_support.h: messages, repeated fields,
// enums, doubles, integers, bools, strings) and a schema change within them needs no change here;
// a field of any other kind (a map, a oneof, a well-known type, bytes, a float, ...) is refused
// with kUnimplemented, by ParseJson and PrintJson alike (PrintJson hands a whole well-known type
// to protobuf's printer, api/json/well_known_json.h). It reads what protobuf 3.21's
// JsonStringToMessage reads, into an equal message (tests/api/json/parse_test.cc holds the two side
// by side), about ten times as fast (BENCHMARKS.md, "JSON parse and print"):
//   - both names of a field, lowerCamelCase json_name and the proto name; an unknown field is an
//     error; null is the field's default;
//   - doubles: numbers, "NaN", "Infinity", "-Infinity" and numeric strings (C strtod, as
//     protobuf); a number beyond a double's range is an error; "-0" is the integer zero, so +0.0,
//     as in protobuf;
//   - integers: numbers (a double only if integral) and decimal strings, range checked; enums by
//     name, by number (any int32: proto3 enums are open) or by a declared number as a string;
//   - at most 100 nested objects; nothing after the top-level object; UTF-8 checked.
// Stricter than protobuf 3.21, which accepts these (each pinned in StricterThanProtobuf...):
//   - what is not RFC 8259 JSON: trailing commas, single quotes, bare keys, unknown escapes
//     such as \q, raw control characters in strings, numbers like 5. .5 -.5 00.5 0x1.8;
//   - a bool is true or false, not the strings "true", "yes", "1", ...;
//   - a repeated field is an array of non-null values: protobuf drops a null element (which
//     would shift a track's columns), wraps a lone value or object in an array and flattens
//     nested arrays;
//   - an empty key is an unknown field (protobuf ignores "": null in an array's element);
//   - a field given twice in one object, by either name or both, is an error ("nominal.tau_rad:
//     given twice ..."); protobuf keeps the later value, and two parsers that read one request
//     differently are how a request is smuggled past a check.
// Errors are kInvalidArgument with one line, "path: reason" in proto field names:
// "tracks[1].foo: unknown field", "tracks[0].sin_phi_b[3]: expected a number, got true",
// "invalid JSON at byte 812: ..." (with the path of the field it was in, when there is one).
//
// PrintJson writes what protobuf 3.21's MessageToJsonString writes, byte for byte, about five
// times as fast (api/json/json_print.cc).
#pragma once

#include <google/protobuf/message.h>

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

#include "api/error.h"

namespace radalign::api {

// Documents up to this size reuse a parser per thread (api/json/thread_parser.cc); larger ones get
// their own, which costs the page faults of a fresh index.
inline constexpr std::size_t kJsonThreadParserMax_bytes = std::size_t{16} << 20;

// Replaces `message` with the parsed value; std::nullopt on success. On error `message` is empty.
std::optional<Error> ParseJson(std::string_view json, google::protobuf::Message* message);

// The parser reads up to this many bytes past the end of the text.
inline constexpr std::size_t kJsonPadding_bytes = 64;

// ParseJson, reading `json` where it is, without a copy, when its capacity leaves
// kJsonPadding_bytes after its size (an HTTP body reserved for it).
std::optional<Error> ParseJsonInPlace(const std::string& json, google::protobuf::Message* message);

template <class M>
Result<M> ParseJsonAs(std::string_view json) {
  M message;
  if (auto error = ParseJson(json, &message)) return *std::move(error);
  return message;
}

enum class JsonStyle { kCompact, kPretty };

// lowerCamelCase names; fields at their default value are left out (proto3 JSON's default).
Result<std::string> PrintJson(const google::protobuf::Message& message,
                              JsonStyle style = JsonStyle::kPretty);

}  // namespace radalign::api
