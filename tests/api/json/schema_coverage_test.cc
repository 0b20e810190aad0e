// The JSON codec handles only the constructs radalign.v1 uses (api/json/schema_support.h). This
// fails if the schema gains another: every field of every message reachable from the service's
// requests and responses is checked against the list here, written out on its own, and against
// the codec's own predicate. And the codec refuses each other construct with kUnimplemented, in
// ParseJson and in PrintJson, rather than misreading or misprinting it (a whole well-known type
// PrintJson hands to protobuf).
#include <google/protobuf/descriptor.h>
#include <google/protobuf/struct.pb.h>
#include <google/protobuf/timestamp.pb.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <set>
#include <string>
#include <utility>
#include <vector>

#include "api/json/json.h"
#include "api/json/schema_support.h"
#include "json_test_types.pb.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;

// The field types the walker and the printer have code for.
const std::set<FieldDescriptor::Type> kHandledTypes = {
    FieldDescriptor::TYPE_DOUBLE,   FieldDescriptor::TYPE_INT32,    FieldDescriptor::TYPE_INT64,
    FieldDescriptor::TYPE_UINT32,   FieldDescriptor::TYPE_UINT64,   FieldDescriptor::TYPE_SINT32,
    FieldDescriptor::TYPE_SINT64,   FieldDescriptor::TYPE_FIXED32,  FieldDescriptor::TYPE_FIXED64,
    FieldDescriptor::TYPE_SFIXED32, FieldDescriptor::TYPE_SFIXED64, FieldDescriptor::TYPE_BOOL,
    FieldDescriptor::TYPE_STRING,   FieldDescriptor::TYPE_ENUM,     FieldDescriptor::TYPE_MESSAGE};

void Reach(const Descriptor* type, std::set<const Descriptor*>* seen) {
  if (!seen->insert(type).second) return;
  for (int i = 0; i < type->field_count(); ++i) {
    if (type->field(i)->message_type() != nullptr) Reach(type->field(i)->message_type(), seen);
  }
}

// Every message the service reads or writes, and every one inside those.
std::set<const Descriptor*> ReachableFromTheService() {
  const auto* service = v1::FitRequest::descriptor()->file()->FindServiceByName("AlignmentService");
  EXPECT_NE(service, nullptr);
  std::set<const Descriptor*> seen;
  if (service == nullptr) return seen;
  for (int i = 0; i < service->method_count(); ++i) {
    Reach(service->method(i)->input_type(), &seen);
    Reach(service->method(i)->output_type(), &seen);
  }
  return seen;
}

bool InWellKnownPackage(const google::protobuf::FileDescriptor* file) {
  return file->package() == "google.protobuf";
}

// What a field is, if it is a construct the codec does not handle; empty if it is handled.
std::string OtherConstruct(const FieldDescriptor* field) {
  if (field->is_extension()) return "an extension";
  if (field->is_map()) return "a map";
  if (field->containing_oneof() != nullptr) return "a oneof (or proto3 optional)";
  if (field->type() == FieldDescriptor::TYPE_GROUP) return "a group";
  if (field->type() == FieldDescriptor::TYPE_BYTES) return "bytes";
  if (kHandledTypes.count(field->type()) == 0) return std::string("a ") + field->type_name();
  if (field->message_type() != nullptr && InWellKnownPackage(field->message_type()->file())) {
    return "the well-known type " + field->message_type()->full_name();
  }
  if (field->enum_type() != nullptr && InWellKnownPackage(field->enum_type()->file())) {
    return "the well-known enum " + field->enum_type()->full_name();
  }
  return {};
}

TEST(JsonSchemaCoverage, EveryFieldOfTheSchemaIsAConstructTheCodecHandles) {
  const auto messages = ReachableFromTheService();
  int fields = 0;
  for (const Descriptor* type : messages) {
    EXPECT_FALSE(InWellKnownPackage(type->file())) << type->full_name();
    EXPECT_EQ(type->extension_range_count(), 0) << type->full_name();
    for (int i = 0; i < type->field_count(); ++i) {
      const FieldDescriptor* field = type->field(i);
      ++fields;
      EXPECT_EQ(OtherConstruct(field), "")
          << field->full_name() << ": teach api/json (walker, printer, schema_support.h) first";
      EXPECT_EQ(json::UnsupportedConstruct(field), "") << field->full_name();
    }
  }
  // FitRequest, FitResponse, SimulateRequest, SimulateResponse and what they hold.
  EXPECT_GE(messages.size(), 15u);
  EXPECT_GT(fields, 100);
  EXPECT_EQ(v1::FitRequest::descriptor()->file()->extension_count(), 0);
}

// The test schema that holds ParseJson and PrintJson to protobuf has every handled type.
TEST(JsonSchemaCoverage, TheTestSchemaHasEveryHandledFieldType) {
  std::set<FieldDescriptor::Type> types;
  const Descriptor* all = test::AllTypes::descriptor();
  for (int i = 0; i < all->field_count(); ++i) {
    EXPECT_EQ(json::UnsupportedConstruct(all->field(i)), "") << all->field(i)->full_name();
    types.insert(all->field(i)->type());
  }
  EXPECT_EQ(types, kHandledTypes);
}

// A document setting one field of test::Unsupported, and the message with it set.
struct Refused {
  std::string json;
  test::Unsupported message;
};

std::vector<Refused> OneOfEachOtherConstruct() {
  std::vector<Refused> out;
  const auto add = [&out](std::string json, auto set) {
    Refused r{std::move(json), {}};
    set(r.message);
    out.push_back(std::move(r));
  };
  add(R"({"uMap": {"a": 1}})", [](auto& m) { (*m.mutable_u_map())["a"] = 1; });
  add(R"({"uOneof": "x"})", [](auto& m) { m.set_u_oneof("x"); });
  add(R"({"uOptional": 1})", [](auto& m) { m.set_u_optional(1); });
  add(R"({"uBytes": "AQID"})", [](auto& m) { m.set_u_bytes("\x01\x02\x03"); });
  add(R"({"uFloat": 1.5})", [](auto& m) { m.set_u_float(1.5f); });
  add(R"({"uFloats": [1.5]})", [](auto& m) { m.add_u_floats(1.5f); });
  add(R"({"uTimestamp": "2020-01-01T00:00:00Z"})",
      [](auto& m) { m.mutable_u_timestamp()->set_seconds(1577836800); });
  add(R"({"uValue": 1})", [](auto& m) { m.mutable_u_value()->set_number_value(1); });
  add(R"({"uNulls": [null]})", [](auto& m) { m.add_u_nulls(google::protobuf::NULL_VALUE); });
  add(R"({"uWrapper": 1.5})", [](auto& m) { m.mutable_u_wrapper()->set_value(1.5); });
  return out;
}

TEST(JsonSchemaCoverage, TheCodecRefusesEveryOtherConstruct) {
  const Descriptor* type = test::Unsupported::descriptor();
  for (int i = 0; i < type->field_count(); ++i) {
    EXPECT_NE(json::UnsupportedConstruct(type->field(i)), "") << type->field(i)->full_name();
    EXPECT_NE(OtherConstruct(type->field(i)), "") << type->field(i)->full_name();
  }
  const auto cases = OneOfEachOtherConstruct();
  ASSERT_EQ(cases.size(), static_cast<std::size_t>(type->field_count()));
  for (const Refused& c : cases) {
    SCOPED_TRACE(c.json);
    test::Unsupported parsed;
    const auto error = ParseJson(c.json, &parsed);
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(error->code, ErrorCode::kUnimplemented);
    EXPECT_NE(error->message.find("radalign.test.Unsupported.u_"), std::string::npos)
        << error->message;
    EXPECT_NE(error->message.find("is not supported by the JSON codec"), std::string::npos)
        << error->message;
    EXPECT_EQ(parsed.ByteSizeLong(), 0u);
    const auto printed = PrintJson(c.message);
    ASSERT_FALSE(printed.ok());
    EXPECT_EQ(printed.error().code, ErrorCode::kUnimplemented);
    EXPECT_NE(printed.error().message.find("radalign.test.Unsupported.u_"), std::string::npos)
        << printed.error().message;
  }
  // Unset, the fields cost nothing: the message prints and parses as any other.
  const auto empty = PrintJson(test::Unsupported(), JsonStyle::kCompact);
  ASSERT_TRUE(empty.ok()) << empty.error().message;
  EXPECT_EQ(*empty, "{}");
  test::Unsupported parsed;
  EXPECT_FALSE(ParseJson("{}", &parsed).has_value());
}

// A well-known type at the top level: its JSON form is not its fields'. ParseJson refuses it;
// PrintJson hands it to protobuf's printer (the tests print the vectors they read as Values).
TEST(JsonSchemaCoverage, AWellKnownTypeAtTheTopIsRefusedInParseAndProtobufsToPrint) {
  google::protobuf::Struct st;
  const auto error = ParseJson(R"({"fields": {}})", &st);
  ASSERT_TRUE(error.has_value());
  EXPECT_EQ(error->code, ErrorCode::kUnimplemented);
  EXPECT_NE(error->message.find("google.protobuf.Struct"), std::string::npos) << error->message;
  google::protobuf::Timestamp ts;
  ts.set_seconds(5);
  for (const JsonStyle style : {JsonStyle::kCompact, JsonStyle::kPretty}) {
    const auto printed = PrintJson(ts, style);
    ASSERT_TRUE(printed.ok()) << printed.error().message;
    google::protobuf::util::JsonPrintOptions options;
    options.add_whitespace = style == JsonStyle::kPretty;
    std::string want;
    ASSERT_TRUE(google::protobuf::util::MessageToJsonString(ts, &want, options).ok());
    EXPECT_EQ(*printed, want);
  }
}

}  // namespace
}  // namespace radalign::api
