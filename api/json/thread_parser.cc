// ParseJson's thread policy: each thread reuses one simdjson parser (and one padded copy of the
// text) for documents up to kJsonThreadParserMax_bytes; larger ones get their own.
#include <simdjson.h>

#include <cstddef>
#include <string>
#include <string_view>

#include "api/json/descriptor_walker.h"
#include "api/json/json.h"

namespace radalign::api {
namespace {

namespace od = simdjson::ondemand;

// A new parser's index (4 bytes per input byte, touched per token) is fresh pages, ~1,400 faults
// for a 100,000-sample request; so documents up to kJsonThreadParserMax_bytes reuse a parser per
// thread. Larger ones get their own, so a thread does not keep the buffers of the largest request
// it ever saw.

// `padded` has the padding in its capacity.
std::optional<Error> ParseWithThreadParser(const std::string& padded,
                                           google::protobuf::Message* message) {
  thread_local od::parser parser;
  return json::ParseDocument(
      parser, simdjson::padded_string_view(padded.data(), padded.size(), padded.capacity()),
      message);
}

}  // namespace

static_assert(kJsonPadding_bytes >= simdjson::SIMDJSON_PADDING);

std::optional<Error> ParseJsonInPlace(const std::string& json, google::protobuf::Message* message) {
  if (json.capacity() - json.size() < kJsonPadding_bytes ||
      json.size() > kJsonThreadParserMax_bytes) {
    return ParseJson(json, message);
  }
  message->Clear();
  return ParseWithThreadParser(json, message);
}

std::optional<Error> ParseJson(std::string_view json, google::protobuf::Message* message) {
  message->Clear();
  if (json.size() <= kJsonThreadParserMax_bytes) {
    thread_local std::string buffer;
    buffer.reserve(json.size() + simdjson::SIMDJSON_PADDING);
    buffer.assign(json);
    return ParseWithThreadParser(buffer, message);
  }
  od::parser parser;
  const simdjson::padded_string padded(json.data(), json.size());
  return json::ParseDocument(parser, padded, message);
}

}  // namespace radalign::api
