// The well-known types (google.protobuf.*) have JSON forms of their own: a Value is any JSON value,
// a Timestamp a string, a wrapper its value. The codec has no code for them. As a field they are
// refused (schema_support.h); a whole message of one is printed by protobuf's own printer, as the
// tests print the shared vectors they read as google.protobuf.Value. Off the hot path.
#pragma once

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <string>

#include "api/error.h"

namespace radalign::api::json {

bool IsWellKnownType(const google::protobuf::Descriptor* type);

// What protobuf 3.21's MessageToJsonString writes (add_whitespace when `pretty`).
Result<std::string> PrintWellKnownJson(const google::protobuf::Message& message, bool pretty);

}  // namespace radalign::api::json
