#include "api/json/schema_support.h"

#include "api/json/well_known_json.h"

namespace radalign::api::json {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;

std::string UnsupportedMessage(const Descriptor* type) {
  // Timestamp, Struct, Value, wrappers, Any, ...: each has a JSON form that is not its fields'.
  if (IsWellKnownType(type)) return "the well-known type " + type->full_name();
  return {};
}

std::string UnsupportedConstruct(const FieldDescriptor* field) {
  if (field->is_extension()) return "an extension";
  if (field->is_map()) return "a map field";
  if (field->containing_oneof() != nullptr) return "a oneof field";
  switch (field->type()) {
    case FieldDescriptor::TYPE_DOUBLE:
    case FieldDescriptor::TYPE_INT32:
    case FieldDescriptor::TYPE_INT64:
    case FieldDescriptor::TYPE_UINT32:
    case FieldDescriptor::TYPE_UINT64:
    case FieldDescriptor::TYPE_SINT32:
    case FieldDescriptor::TYPE_SINT64:
    case FieldDescriptor::TYPE_FIXED32:
    case FieldDescriptor::TYPE_FIXED64:
    case FieldDescriptor::TYPE_SFIXED32:
    case FieldDescriptor::TYPE_SFIXED64:
    case FieldDescriptor::TYPE_BOOL:
    case FieldDescriptor::TYPE_STRING:
      return {};
    case FieldDescriptor::TYPE_ENUM:
      // google.protobuf.NullValue is JSON's null, not a name.
      if (field->enum_type()->file()->package() == "google.protobuf") {
        return "the well-known enum " + field->enum_type()->full_name();
      }
      return {};
    case FieldDescriptor::TYPE_MESSAGE:
      return UnsupportedMessage(field->message_type());
    case FieldDescriptor::TYPE_FLOAT:
      return "a float field";
    case FieldDescriptor::TYPE_BYTES:
      return "a bytes field";
    case FieldDescriptor::TYPE_GROUP:
      return "a group";
  }
  return "a field of type " + std::string(field->type_name());
}

std::string NotSupportedText(const std::string& what) {
  return what + " is not supported by the JSON codec (api/json/schema_support.h)";
}

std::string UnsupportedFieldText(const FieldDescriptor* field, const std::string& reason) {
  return NotSupportedText(field->full_name() + ": " + reason);
}

}  // namespace radalign::api::json
