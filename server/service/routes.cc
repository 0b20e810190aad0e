#include "service/routes.h"

#include <array>

namespace radalign::service {
namespace {

constexpr RouteSpec kRoutes[] = {
    {HttpRoute::kFit, "/v1/alignment:fit", true},
    {HttpRoute::kSimulate, "/v1/scenarios:simulate", true},
    {HttpRoute::kHealthz, "/healthz", false},
    {HttpRoute::kReadyz, "/readyz", false},
    {HttpRoute::kMetrics, "/metrics", false},
};

}  // namespace

std::string_view ApiMethodName(ApiMethod method) {
  return method == ApiMethod::kFit ? "Fit" : "Simulate";
}

const RouteSpec* FindRoute(std::string_view path) {
  for (const RouteSpec& spec : kRoutes) {
    if (spec.path == path) return &spec;
  }
  return nullptr;
}

std::string_view HttpRoutePath(HttpRoute route) {
  for (const RouteSpec& spec : kRoutes) {
    if (spec.route == route) return spec.path;
  }
  return "unmatched";
}

std::optional<ApiMethod> RouteApiMethod(HttpRoute route) {
  if (route == HttpRoute::kFit) return ApiMethod::kFit;
  if (route == HttpRoute::kSimulate) return ApiMethod::kSimulate;
  return std::nullopt;
}

HttpMethod HttpMethodOf(std::string_view method) {
  if (method == "GET") return HttpMethod::kGet;
  if (method == "HEAD") return HttpMethod::kHead;
  if (method == "POST") return HttpMethod::kPost;
  if (method == "PUT") return HttpMethod::kPut;
  if (method == "DELETE") return HttpMethod::kDelete;
  if (method == "PATCH") return HttpMethod::kPatch;
  if (method == "OPTIONS") return HttpMethod::kOptions;
  return HttpMethod::kOther;
}

std::string_view HttpMethodName(HttpMethod method) {
  constexpr std::array<std::string_view, kHttpMethods> kNames = {
      "GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS", "OTHER"};
  return kNames[static_cast<int>(method)];
}

}  // namespace radalign::service
