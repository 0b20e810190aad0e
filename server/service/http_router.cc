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

}  // namespace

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

}  // namespace radalign::service
