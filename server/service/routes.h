// What a call asks for, whichever transport brought it: the API's methods (the operations of
// radalign.v1.AlignmentService) and the HTTP routes of API.md, with the methods HTTP spells. The
// router, the adapters and the metrics' labels all name calls with these.
#pragma once

#include <optional>
#include <string_view>

namespace radalign::service {

enum class ApiMethod { kFit, kSimulate };
inline constexpr int kApiMethods = 2;
inline constexpr std::string_view kGrpcServiceName = "radalign.v1.AlignmentService";
std::string_view ApiMethodName(ApiMethod method);  // "Fit", "Simulate", as the gRPC service has it

// The HTTP routes of API.md; kUnmatched for every other target.
enum class HttpRoute { kFit, kSimulate, kHealthz, kReadyz, kMetrics, kUnmatched };
inline constexpr int kHttpRoutes = 6;

struct RouteSpec {
  HttpRoute route;
  std::string_view path;
  bool post;  // POST with a JSON body; else GET (and HEAD)
};

// The route of exactly this path; null for any other.
const RouteSpec* FindRoute(std::string_view path);
std::string_view HttpRoutePath(HttpRoute route);  // "/v1/alignment:fit", ..., "unmatched"
// The API method that a route runs; none for the service's own routes.
std::optional<ApiMethod> RouteApiMethod(HttpRoute route);

// The method label: one of a fixed set, so that a client cannot grow the label space.
enum class HttpMethod { kGet, kHead, kPost, kPut, kDelete, kPatch, kOptions, kOther };
inline constexpr int kHttpMethods = 8;
HttpMethod HttpMethodOf(std::string_view method);
std::string_view HttpMethodName(HttpMethod method);

}  // namespace radalign::service
