// The JSON codec's descriptor walker: fills a message from a simdjson On-Demand document, driven
// by the message's descriptors, for the constructs of api/json/schema_support.h. Values are read
// by api/json/number_reader.h; the rules are those of api/json/json.h.
#pragma once

#include <google/protobuf/message.h>
#include <simdjson.h>

#include <optional>

#include "api/error.h"

namespace radalign::api::json {

// Parses `input` (with simdjson's padding) into the empty `message` with `parser`. On error the
// message is empty again and the error is kInvalidArgument, or kUnimplemented for a field the
// codec does not handle.
std::optional<Error> ParseDocument(simdjson::ondemand::parser& parser,
                                   const simdjson::padded_string_view& input,
                                   google::protobuf::Message* message);

}  // namespace radalign::api::json
