// The protobuf constructs the JSON codec handles: those radalign.v1 (proto/radalign/v1/
// alignment.proto) uses, so the walker and the printer carry no code the schema does not need.
// Messages, repeated fields of scalars and messages, enums, doubles, the integer types, bools and
// strings. Not maps, oneofs (proto3 `optional` included), the well-known types with a JSON form of
// their own (google.protobuf.*), bytes, floats, groups or extensions: ParseJson and PrintJson
// refuse a field of those with kUnimplemented rather than misread or misprint it, and
// tests/api/json/schema_coverage_test.cc fails if the schema gains one.
#pragma once

#include <google/protobuf/descriptor.h>

#include <string>

namespace radalign::api::json {

// Why the codec cannot read or write `field` ("a map field", ...); empty if it can.
std::string UnsupportedConstruct(const google::protobuf::FieldDescriptor* field);

// Why the codec cannot read a message of `type` as a whole (a well-known type's own JSON form;
// PrintJson hands those to protobuf, well_known_json.h); empty if it can.
std::string UnsupportedMessage(const google::protobuf::Descriptor* type);

// "<what> is not supported by the JSON codec (api/json/schema_support.h)".
std::string NotSupportedText(const std::string& what);

// For a field: "radalign.test.Unsupported.m_map: a map field is not supported by the JSON codec
// (api/json/schema_support.h)".
std::string UnsupportedFieldText(const google::protobuf::FieldDescriptor* field,
                                 const std::string& reason);

}  // namespace radalign::api::json
