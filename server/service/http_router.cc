#include "service/http_router.h"

#include <cctype>
#include <string>

namespace radalign::service {
namespace {

std::string_view Trim(std::string_view text) {
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t')) text.remove_prefix(1);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t')) text.remove_suffix(1);
  return text;
}

bool EqualsIgnoreCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i]))) {
      return false;
    }
  }
  return true;
}

// The next comma-separated element of a list field, trimmed; empty elements are skipped.
std::string_view NextListElement(std::string_view* list) {
  while (!list->empty()) {
    const std::size_t comma = list->find(',');
    const std::string_view element = Trim(list->substr(0, comma));
    list->remove_prefix(comma == std::string_view::npos ? list->size() : comma + 1);
    if (!element.empty()) return element;
  }
  return {};
}

}  // namespace

std::optional<api::Error> CheckFraming(const RequestFraming& framing) {
  if (framing.version >= 11 && framing.host_fields == 0) {
    return MalformedHttp("Host: missing (HTTP/1.1 needs it)");
  }
  if (framing.host_fields > 1) return MalformedHttp("Host: more than one");
  if (framing.transfer_encoding.empty()) return std::nullopt;
  if (framing.has_content_length) {
    return MalformedHttp("Content-Length with Transfer-Encoding: send only one of them");
  }
  if (framing.version < 11) return MalformedHttp("Transfer-Encoding in an HTTP/1.0 request");
  std::string_view list = framing.transfer_encoding;
  std::string_view last;
  std::string_view unknown;
  int chunked = 0;
  for (std::string_view coding = NextListElement(&list); !coding.empty();
       coding = NextListElement(&list)) {
    // A coding may carry parameters ("gzip;q=1"): its name is what comes before them.
    const std::string_view name = Trim(coding.substr(0, coding.find(';')));
    if (EqualsIgnoreCase(name, "chunked")) {
      ++chunked;
    } else if (unknown.empty()) {
      unknown = name;
    }
    last = name;
  }
  if (chunked != 1 || !EqualsIgnoreCase(last, "chunked")) {
    return MalformedHttp("Transfer-Encoding: '" + std::string(framing.transfer_encoding) +
                         "' does not end in chunked once");
  }
  if (!unknown.empty()) {
    return api::Error{api::ErrorCode::kUnimplemented,
                      "Transfer-Encoding: '" + std::string(unknown) +
                          "' is not implemented; send the body chunked or with Content-Length"};
  }
  return std::nullopt;
}

bool IsJsonMediaType(std::string_view content_type) {
  return EqualsIgnoreCase(Trim(content_type.substr(0, content_type.find(';'))), "application/json");
}

RouteDecision RouteRequest(std::string_view method, std::string_view target,
                           std::string_view content_type,
                           std::optional<std::uint64_t> content_length,
                           std::uint64_t body_limit_bytes) {
  const std::string_view path = target.substr(0, target.find('?'));
  const RouteSpec* spec = FindRoute(path);
  RouteDecision decision;
  if (spec == nullptr) {
    decision.error = api::Error{api::ErrorCode::kNotFound,
                                "no route for " + std::string(method) + " " + std::string(path)};
    return decision;
  }
  decision.route = spec->route;
  const bool method_ok = spec->post ? method == "POST" : (method == "GET" || method == "HEAD");
  if (!method_ok) {
    decision.allow = spec->post ? "POST" : "GET, HEAD";
    decision.error = api::Error{api::ErrorCode::kUnimplemented,
                                std::string(path) + ": method " + std::string(method) +
                                    " not allowed; use " + std::string(decision.allow),
                                api::HttpStatusHint::kMethodNotAllowed};
    return decision;
  }
  if (!spec->post) return decision;
  if (!IsJsonMediaType(content_type)) {
    decision.error = api::Error{
        api::ErrorCode::kInvalidArgument,
        content_type.empty()
            ? std::string("content-type: missing; send application/json")
            : "content-type: '" + std::string(content_type) + "' is not application/json",
        api::HttpStatusHint::kUnsupportedMediaType};
    return decision;
  }
  if (content_length && *content_length > body_limit_bytes) {
    decision.error = BodyTooLarge(body_limit_bytes);
  }
  return decision;
}

void ScreenRoute(std::string_view target, std::string_view authorization,
                 const ListenerPolicy& policy, RouteDecision* decision) {
  const bool api_route = RouteApiMethod(decision->route).has_value();
  if ((api_route && !policy.api_routes) ||
      (decision->route == HttpRoute::kMetrics && !policy.metrics_route)) {
    const std::string_view path = target.substr(0, target.find('?'));
    *decision = RouteDecision{};
    decision->error = api::Error{api::ErrorCode::kNotFound,
                                 "no route for " + std::string(path) + " on this listener"};
    return;
  }
  if (policy.tokens == nullptr || !api_route) return;
  if (decision->error && decision->error->http_hint == api::HttpStatusHint::kMethodNotAllowed) {
    return;
  }
  if (auto refused = policy.tokens->Check(authorization)) decision->error = std::move(refused);
}

api::Error BodyTooLarge(std::uint64_t body_limit_bytes) {
  return {api::ErrorCode::kResourceExhausted,
          "request body: over the limit of " + std::to_string(body_limit_bytes) + " bytes",
          api::HttpStatusHint::kPayloadTooLarge};
}

api::Error BodyTimedOut() {
  return {api::ErrorCode::kDeadlineExceeded, "request body: not received within the read timeout",
          api::HttpStatusHint::kRequestTimeout};
}

api::Error MalformedHttp(std::string_view reason) {
  return api::InvalidArgument("malformed HTTP request: " + std::string(reason));
}

api::Error HeaderTooLarge(bool request_line_complete, std::uint32_t header_limit_bytes) {
  const std::string limit = std::to_string(header_limit_bytes) + " bytes";
  if (!request_line_complete) {
    return {api::ErrorCode::kResourceExhausted, "request line: over the header limit of " + limit,
            api::HttpStatusHint::kUriTooLong};
  }
  return {api::ErrorCode::kResourceExhausted, "request header: over the limit of " + limit,
          api::HttpStatusHint::kHeaderFieldsTooLarge};
}

api::Error BodiesInFlightOver(std::uint64_t limit_bytes) {
  return api::ResourceExhausted("request bodies being received: over the server's limit of " +
                                std::to_string(limit_bytes) + " bytes; retry later");
}

}  // namespace radalign::service
