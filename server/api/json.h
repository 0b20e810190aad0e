// proto3 JSON for the API layer (API.md: HTTP bodies and CLI files are the proto3 JSON mapping).
//
// Parsing refuses unknown fields and accepts both the lowerCamelCase JSON names and the proto field
// names, as protobuf's parser does. Errors are kInvalidArgument with one line that keeps what
// protobuf reports, with its field path rewritten to "tracks[0].range_m[2]: ..." (proto field
// names).
#pragma once

#include <google/protobuf/message.h>

#include <optional>
#include <string>
#include <string_view>

#include "api/error.h"

namespace radalign::api {

// Replaces `message` with the parsed value; std::nullopt on success.
std::optional<Error> ParseJson(std::string_view json, google::protobuf::Message* message);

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
