// libFuzzer harness, the HTTP door: raw bytes -> the server's own HTTP session (Beast's request
// parser with the header and body limits, the framing checks, RouteRequest and ScreenRoute, the
// body read, admission, the call on the worker pool, the reply, keep-alive, the request log), held
// to the oracle below.
//
// Why the real session over an in-memory stream (beast::test::stream) rather than a function
// factored out of it: most of what can go wrong is in the session's sequencing, not in one
// decision: the body read straight from the buffer and the socket (ReadFixedBody), the chunked
// body, Expect: 100-continue, the answer before an unread body and the linger after it, pipelined
// requests in one read, a HEAD answer. A factored function would test the decisions and skip all
// of that. The in-memory stream runs the same HttpSession that serves TCP connections, with only
// the layer below HTTP (http_server_impl.h's Connection) given for it here, and costs no system
// call: a few thousand inputs a second.
//
// Input: byte 0 picks the listener's settings (kSettings below), the rest is what the client
// sends, all of it at once and then the end of the stream, read kReadSizes[byte 0 & 3] bytes at
// a time. The oracle: no crash and no sanitizer report (libFuzzer's); the bytes that come back
// are a sequence of whole HTTP/1.1 responses, one per request in order (a 100 Continue before the
// final one where the request asked for it), each a status the router gives, with the headers and
// body that status promises; every complete request is answered unless an earlier answer closed
// the connection, and nothing follows an answer that says it closes; libprotobuf logs nothing.
#include <fcntl.h>

#include <boost/beast/_experimental/test/stream.hpp>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "google/protobuf/stubs/logging.h"
#include "google/protobuf/util/json_util.h"
#include "google/rpc/status.pb.h"
#include "request_oracle.h"
#include "service/http_session.h"

namespace radalign::service::http_detail {

// The in-memory stream's layer. The whole input is in it, and closed, before the session starts,
// so no read ever waits: there is nothing for a timeout or a cancel to end. A hang-up is not
// watched for (the wait never completes), since the end of the input would otherwise cancel the
// last request's call: a client here always waits for its answers.
template <>
struct Connection<boost::beast::test::stream> {
  using Stream = boost::beast::test::stream;
  enum class Peek { kData, kNothing, kGone };
  static void ExpiresAfter(Stream&, Clock::duration) {}
  static void ExpiresNever(Stream&) {}
  static void Cancel(Stream&) {}
  static std::size_t Available(Stream& s) { return s.buffer().size(); }
  template <class Handler>
  static void AsyncWaitReadable(Stream&, Handler&&) {}
  static Peek PeekPeer(Stream&) { return Peek::kData; }
  static void ShutdownSend(Stream& s) { s.close(); }  // no write follows
  static void Close(Stream& s) { s.close(); }
  static std::string Peer(Stream&) { return {}; }
};

}  // namespace radalign::service::http_detail

namespace radalign::fuzz {
namespace {

using namespace service;               // NOLINT: the harness exercises this namespace
using namespace service::http_detail;  // NOLINT
using SessionStream = beast::test::stream;

constexpr std::size_t kReadSizes[] = {1 << 20, 1, 7, 300};
constexpr std::string_view kToken = "fuzz-token";
// Bits of byte 0, above the read size's two.
enum Settings : std::uint8_t {
  kNotReady = 1 << 2,         // starting or draining: Fit and Simulate answer 503
  kDraining = 1 << 3,         // every answer closes its connection
  kTokens = 1 << 4,           // Fit and Simulate need "authorization: Bearer fuzz-token"
  kMetricsListener = 1 << 5,  // --metrics-listen's listener: no API routes
  kApiListener = 1 << 6,      // the API listener beside it: no /metrics
  kFewBodyBytes = 1 << 7,     // 512 bytes of bodies in flight: 429 past them
};

// libprotobuf logs when it is handed a string that is not UTF-8 (an error message quoting a
// client's bytes, say): it then drops those bytes from the answer, and logs once per request.
void BreachOnProtobufLog(google::protobuf::LogLevel level, const char* /*file*/, int /*line*/,
                         const std::string& message) {
  if (level >= google::protobuf::LOGLEVEL_WARNING) Breach("libprotobuf logged", message);
}

// The service behind the session: small caps, so that one input runs in milliseconds.
struct Service {
  Service() {
    google::protobuf::SetLogHandler(&BreachOnProtobufLog);
    compute.limits = SmallLimits();
    compute.limits.max_request_cpu_s = 0.5;
    compute.limits.max_request_working_bytes = 64 << 20;
    compute.limits.max_response_bytes = 1 << 20;
  }
  WorkerPool pool{1, 4};
  Admission admission{AdmissionBudget{1.0, 128 << 20, 0.5, 1}};
  InFlight in_flight;
  Metrics metrics;
  RequestLog log{true, ::open("/dev/null", O_WRONLY | O_CLOEXEC)};  // its lines are built, unread
  ComputeOptions compute;
  BearerTokens tokens = BearerTokens::FromList({std::string(kToken)});
};

HttpOptions ListenerOptions(std::uint8_t settings) {
  HttpOptions options;
  options.body_limit_bytes = 16 << 10;
  options.body_bytes_in_flight = settings & kFewBodyBytes ? 512 : 4 * options.body_limit_bytes;
  options.api_routes = !(settings & kMetricsListener);
  options.metrics_route = !(settings & kApiListener);
  return options;
}

// Runs one connection that sends `input` and returns what the server wrote back.
std::string Serve(std::uint8_t settings, std::string_view input) {
  static Service service;
  static net::io_context ioc;
  const std::atomic<bool> ready{!(settings & kNotReady)};
  const ServiceContext context{service.pool,
                               service.admission,
                               service.in_flight,
                               service.metrics,
                               service.log,
                               service.compute,
                               ready,
                               settings & kTokens ? &service.tokens : nullptr};
  SessionHost host(context, ListenerOptions(settings));
  if (settings & kDraining) host.BeginDrain();

  SessionStream server_end(ioc), client_end(ioc);
  server_end.connect(client_end);
  server_end.append({input.data(), input.size()});
  server_end.close_remote();
  server_end.read_size(kReadSizes[settings & 3]);
  auto session = std::make_shared<HttpSession<SessionStream>>(std::move(server_end), &host);
  const std::weak_ptr<HttpSession<SessionStream>> alive = session;
  session->Run();
  session.reset();
  // The call runs on the pool's thread and posts its answer back: wait for it.
  auto work = net::make_work_guard(ioc);
  while (!alive.expired()) ioc.run_one_for(std::chrono::milliseconds(10));
  work.reset();
  ioc.run();
  ioc.restart();
  return beast::buffers_to_string(client_end.buffer().data());
}

// Beast 1.74 refuses every Content-Length body when the limit is boost::none (it compares the
// length with the empty optional), so "no limit" is the largest one.
constexpr std::uint64_t kNoBodyLimit = std::numeric_limits<std::uint64_t>::max();

// Feeds `bytes` to `parser` until it has a whole message, an error, or wants more than there is;
// how many bytes it took.
template <class Parser>
std::size_t PutAll(Parser& parser, std::string_view bytes) {
  parser.eager(true);
  std::size_t used = 0;
  while (!parser.is_done()) {
    beast::error_code ec;
    const std::size_t n = parser.put(net::buffer(bytes.data() + used, bytes.size() - used), ec);
    used += n;
    if (ec == http::error::need_more && n > 0 && used < bytes.size()) continue;
    if (ec || n == 0) break;
  }
  return used;
}

// What the oracle knows of one request the client sent, parsed by a parser of its own.
struct Sent {
  std::string method;
  std::string path;
  unsigned version = 11;
  bool expects_continue = false;
  bool complete = true;  // false: its header parsed, its body did not
};

struct SentRequests {
  std::vector<Sent> requests;  // the complete ones, then one whose body is partial or malformed
  std::size_t complete = 0;
  bool more = false;  // bytes after the complete ones
};

// Parses `bytes` as pipelined requests, with the session's header limit.
SentRequests ParseSent(std::string_view bytes) {
  SentRequests sent;
  while (!bytes.empty()) {
    http::request_parser<http::string_body> parser;
    parser.header_limit(kHeaderLimitBytes);
    parser.body_limit(kNoBodyLimit);
    const std::size_t used = PutAll(parser, bytes);
    sent.more = !parser.is_done();
    if (parser.is_header_done()) {
      const auto& request = parser.get();
      const std::string_view target = View(request.target());
      sent.requests.push_back({std::string(View(request.method_string())),
                               std::string(target.substr(0, target.find('?'))), request.version(),
                               beast::iequals(request[http::field::expect], "100-continue"),
                               !sent.more});
    }
    if (sent.more) return sent;
    ++sent.complete;
    bytes.remove_prefix(used);
  }
  return sent;
}

// The google.rpc.Status code each error status is sent with (error_mapping.cc).
bool CodeFitsStatus(int status, int code) {
  using C = grpc::StatusCode;
  switch (status) {
    case 400:
      return code == C::INVALID_ARGUMENT || code == C::FAILED_PRECONDITION;
    case 401:
      return code == C::UNAUTHENTICATED;
    case 404:
      return code == C::NOT_FOUND;
    case 405:
    case 501:
      return code == C::UNIMPLEMENTED;
    case 408:
    case 504:
      return code == C::DEADLINE_EXCEEDED;
    case 413:
    case 414:
    case 429:
    case 431:
      return code == C::RESOURCE_EXHAUSTED;
    case 415:
      return code == C::INVALID_ARGUMENT;
    case 503:
      return code == C::UNAVAILABLE || code == C::CANCELLED;
    default:
      return false;  // 500 and anything the router never gives
  }
}

void CheckErrorBody(int status, const http::response<http::string_body>& reply) {
  google::rpc::Status error;
  if (!google::protobuf::util::JsonStringToMessage(reply.body(), &error).ok()) {
    Breach("HTTP error body", "not a google.rpc.Status: " + reply.body());
  }
  if (!CodeFitsStatus(status, error.code()) || error.message().empty()) {
    Breach("HTTP error", std::to_string(status) + " with " + reply.body());
  }
  // 501 is the router's for a transfer coding it does not implement, and nothing else.
  if (status == 501 && !error.message().starts_with("Transfer-Encoding: '")) {
    Breach("HTTP 501", reply.body());
  }
  if (status == 405 && reply[http::field::allow].empty()) Breach("HTTP 405", "without Allow");
  if (status == 401 && reply[http::field::www_authenticate] != "Bearer") {
    Breach("HTTP 401", "without WWW-Authenticate: Bearer");
  }
}

// A 200's body, by the route of its request.
void CheckSuccess(const Sent& request, const http::response<http::string_body>& reply) {
  const RouteSpec* route = FindRoute(request.path);
  if (route == nullptr) Breach("HTTP 200", "for an unknown path " + request.path);
  if (request.method == "HEAD") return;
  switch (route->route) {
    case HttpRoute::kFit:
      if (!api::ParseJsonAs<v1::FitResponse>(reply.body()).ok()) Breach("Fit 200", reply.body());
      return;
    case HttpRoute::kSimulate:
      if (!api::ParseJsonAs<v1::SimulateResponse>(reply.body()).ok()) {
        Breach("Simulate 200", reply.body().substr(0, 2000));
      }
      return;
    case HttpRoute::kHealthz:
    case HttpRoute::kReadyz:
      if (reply.body() != R"({"status":"SERVING"})") Breach("probe 200", reply.body());
      return;
    case HttpRoute::kMetrics:
      if (View(reply[http::field::content_type]) != kPrometheusText)
        Breach("metrics", "content type");
      return;
    case HttpRoute::kUnmatched:
      break;
  }
  Breach("HTTP 200", "for a route that does not exist");
}

// One final response to `request` (null: to bytes that are not a complete request).
void CheckFinal(const Sent* request, const http::response<http::string_body>& reply) {
  const int status = static_cast<int>(reply.result_int());
  if (reply[http::field::server] != "radalign") Breach("HTTP reply", "without Server: radalign");
  if (status == 200) {
    if (request == nullptr || !request->complete) {
      Breach("HTTP 200", "to bytes that are not a complete request");
    }
    return CheckSuccess(*request, reply);
  }
  if (request != nullptr && request->method == "HEAD") {
    if (!reply.body().empty()) Breach("HEAD reply", "with a body");
    return;
  }
  if (status == 503 && request != nullptr && request->path == "/readyz") {
    if (reply.body() != R"({"status":"NOT_SERVING"})") Breach("readyz 503", reply.body());
    return;
  }
  CheckErrorBody(status, reply);
}

// Checks what the server wrote back to the requests in `input`.
void CheckReplies(std::uint8_t settings, std::string_view input, std::string_view output) {
  const SentRequests sent = ParseSent(input);
  std::size_t answered = 0;
  bool closed = false;
  while (!output.empty()) {
    if (closed) Breach("HTTP replies", "bytes after a reply that closed the connection");
    const Sent* request = answered < sent.requests.size() ? &sent.requests[answered] : nullptr;
    if (answered > sent.complete || (answered == sent.complete && !sent.more)) {
      Breach("HTTP replies", "more replies than requests");
    }
    http::response_parser<http::string_body> parser;
    parser.body_limit(kNoBodyLimit);
    parser.skip(request != nullptr && request->method == "HEAD");
    const std::size_t used = PutAll(parser, output);
    if (!parser.is_done()) {
      Breach("HTTP reply", "not a whole HTTP/1.1 response: " + std::string(output.substr(0, 200)));
    }
    output.remove_prefix(used);
    const auto& reply = parser.get();
    if (reply.version() != 11) Breach("HTTP reply", "not HTTP/1.1");
    if (reply.result() == http::status::continue_) {
      // RFC 9110 10.1.1: never to HTTP/1.0, which does not know it.
      if (request == nullptr || !request->expects_continue || request->version < 11) {
        Breach("100 Continue", "not asked for by an HTTP/1.1 request");
      }
      continue;
    }
    CheckFinal(request, reply);
    ++answered;
    closed = !reply.keep_alive();
    if (!closed && (settings & kDraining)) Breach("HTTP reply", "kept alive while draining");
  }
  if (!closed && answered < sent.complete) {
    Breach("HTTP replies", std::to_string(sent.complete - answered) +
                               " complete request(s) left unanswered on an open connection");
  }
}

}  // namespace
}  // namespace radalign::fuzz

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string_view input(reinterpret_cast<const char*>(data) + 1, size - 1);
  const std::string output = radalign::fuzz::Serve(data[0], input);
  radalign::fuzz::CheckReplies(data[0], input, output);
  return 0;
}
