#include "api/json/well_known_json.h"

#include <google/protobuf/util/json_util.h>

namespace radalign::api::json {

bool IsWellKnownType(const google::protobuf::Descriptor* type) {
  return type->file()->package() == "google.protobuf";
}

Result<std::string> PrintWellKnownJson(const google::protobuf::Message& message, bool pretty) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = pretty;
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(message, &out, options);
  if (!status.ok()) {
    return Error{ErrorCode::kInternal,
                 "printing JSON: " + std::string(status.message().data(), status.message().size())};
  }
  return out;
}

}  // namespace radalign::api::json
