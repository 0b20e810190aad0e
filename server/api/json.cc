#include "api/json.h"

#include <google/protobuf/util/json_util.h>

#include <string>

namespace radalign::api {
namespace {

// protobuf 3.21 reports a field as "(tracks[0].range_m[2]): reason" or, for an unknown field,
// "(tracks[1]) bogus: Cannot find field."; syntax errors span three lines (reason, an excerpt of
// the input and a caret under the offending character). Callers want one line in the
// "path: reason" form that the validation messages use, so rewrite those shapes and keep the rest.
std::string OneLine(std::string_view raw) {
  std::string text(raw);
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();

  const auto first_newline = text.find('\n');
  if (first_newline != std::string::npos) {
    // Syntax error: "reason\nexcerpt\n   ^". Quote the excerpt up to and including the caret.
    std::string reason = text.substr(0, first_newline);
    std::string rest = text.substr(first_newline + 1);
    const auto second_newline = rest.find('\n');
    std::string excerpt = rest.substr(0, second_newline);
    if (second_newline != std::string::npos) {
      const auto caret = rest.find('^', second_newline + 1);
      if (caret != std::string::npos) {
        const auto column = caret - second_newline - 1;
        if (column < excerpt.size()) excerpt.resize(column + 1);
      }
    }
    std::string line = "invalid JSON: " + reason;
    if (!excerpt.empty()) line += " near '" + excerpt + "'";
    return line;
  }

  if (text.size() > 1 && text.front() == '(') {
    const auto close = text.find(')');
    if (close != std::string::npos) {
      const std::string path = text.substr(1, close - 1);
      std::string rest = text.substr(close + 1);
      if (rest.starts_with(":")) return path + rest;                  // "(path): reason"
      if (rest.starts_with(" ")) return path + "." + rest.substr(1);  // "(path) name: reason"
    }
  }
  // A root-level error ("Root element must be a message.") has an empty path.
  if (text.starts_with(": ")) return "request" + text;
  return text;
}

}  // namespace

std::optional<Error> ParseJson(std::string_view json, google::protobuf::Message* message) {
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;  // a misspelt field must not silently become a default
  message->Clear();
  const auto status = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(json.data(), json.size()), message, options);
  if (status.ok()) return std::nullopt;
  return InvalidArgument(
      OneLine(std::string_view(status.message().data(), status.message().size())));
}

Result<std::string> PrintJson(const google::protobuf::Message& message, JsonStyle style) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = style == JsonStyle::kPretty;
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(message, &out, options);
  if (!status.ok()) {
    return Error{ErrorCode::kInternal,
                 "printing JSON: " + std::string(status.message().data(), status.message().size())};
  }
  return out;
}

}  // namespace radalign::api
