// The well-known types whose proto3 JSON form is not that of a plain message (Timestamp as a
// string, Struct as any object, wrappers as their value, ...). api/json/json.cc and
// api/json/json_print.cc hand them to protobuf's own parser and printer: they are off the hot path.
#pragma once

#include <google/protobuf/descriptor.h>

#include <string_view>

namespace radalign::api {

inline bool HasOwnJsonForm(const google::protobuf::Descriptor* type) {
  if (type->file()->package() != "google.protobuf") return false;
  static constexpr std::string_view kNames[] = {
      "google.protobuf.Any",         "google.protobuf.Duration",    "google.protobuf.FieldMask",
      "google.protobuf.Struct",      "google.protobuf.Value",       "google.protobuf.ListValue",
      "google.protobuf.Timestamp",   "google.protobuf.DoubleValue", "google.protobuf.FloatValue",
      "google.protobuf.Int64Value",  "google.protobuf.UInt64Value", "google.protobuf.Int32Value",
      "google.protobuf.UInt32Value", "google.protobuf.BoolValue",   "google.protobuf.StringValue",
      "google.protobuf.BytesValue"};
  for (const std::string_view name : kNames) {
    if (type->full_name() == name) return true;
  }
  return false;
}

}  // namespace radalign::api
