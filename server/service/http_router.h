// The HTTP routes of API.md as a pure function of the request's header, so that route, method,
// content type and body limit can be tested without a socket:
//
//   POST /v1/alignment:fit        application/json   FitRequest -> FitResponse
//   POST /v1/scenarios:simulate   application/json   SimulateRequest -> SimulateResponse
//   GET  /healthz                 alive (200 while the process runs, also while draining)
//   GET  /readyz                  200 when serving, 503 before start-up ends and while draining
//   GET  /metrics                 Prometheus text format 0.0.4
//
// HEAD is answered wherever GET is. Unknown path: 404; known path, other method: 405 with Allow;
// a POST body that is not JSON: 415; a declared Content-Length over the body limit: 413.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>

#include "api/error.h"
#include "service/auth.h"
#include "service/routes.h"

namespace radalign::service {

struct RouteDecision {
  HttpRoute route = HttpRoute::kUnmatched;
  std::optional<api::Error> error;  // answer this instead of running the route
  std::string_view allow;           // the Allow header of a 405
};

// `target` is the request-target (a query string is ignored); `content_type` empty when absent.
RouteDecision RouteRequest(std::string_view method, std::string_view target,
                           std::string_view content_type,
                           std::optional<std::uint64_t> content_length,
                           std::uint64_t body_limit_bytes);

// What RFC 9112 needs of a request header to frame its body (section 6) and to name its host
// (section 3.2), before any body byte is read.
struct RequestFraming {
  unsigned version = 11;               // 10 for HTTP/1.0, 11 for HTTP/1.1
  int host_fields = 0;                 // Host header fields
  std::string_view transfer_encoding;  // the Transfer-Encoding fields joined by ", "; empty: none
  bool has_content_length = false;
};
// A missing or repeated Host in HTTP/1.1, Content-Length beside Transfer-Encoding (how requests
// are smuggled), or chunked not the final coding: 400; another coding before chunked: 501. The
// connection must close after any of them, since the body's end is unknown.
std::optional<api::Error> CheckFraming(const RequestFraming& framing);
// What one listener serves: --metrics-listen splits the routes between two, and the bearer
// tokens guard Fit and Simulate.
struct ListenerPolicy {
  bool api_routes = true;                // Fit and Simulate
  bool metrics_route = true;             // /metrics
  const BearerTokens* tokens = nullptr;  // null: no token needed
};

// Applies `policy` to a decision of RouteRequest: a route this listener does not serve is a 404,
// and Fit or Simulate without an accepted token UNAUTHENTICATED (before a 415 or 413, so that
// nothing more is learnt without one; a 405 stays). `authorization`: the header, empty if absent.
void ScreenRoute(std::string_view target, std::string_view authorization,
                 const ListenerPolicy& policy, RouteDecision* decision);

// True for application/json, with any parameters ("; charset=utf-8"), in any letter case.
bool IsJsonMediaType(std::string_view content_type);

// The refusals of HTTP itself, answered through ToHttpReply as every other api::Error.
api::Error BodyTooLarge(std::uint64_t body_limit_bytes);  // 413 RESOURCE_EXHAUSTED
api::Error BodyTimedOut();                                // 408 DEADLINE_EXCEEDED
api::Error MalformedHttp(std::string_view reason);        // 400 INVALID_ARGUMENT
// 414 when the request line is not complete within the header limit, else 431.
api::Error HeaderTooLarge(bool request_line_complete, std::uint32_t header_limit_bytes);
api::Error BodiesInFlightOver(std::uint64_t limit_bytes);  // 429 RESOURCE_EXHAUSTED

}  // namespace radalign::service
