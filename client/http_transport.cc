// --http URL: the service's HTTP/JSON routes (API.md) over HTTP/1.1 with Boost.Beast 1.74.
//
// One connection per call. The operations are Beast's asynchronous ones, run on a private
// io_context by the calling thread, because only those honour a deadline (tcp_stream's timer)
// and can be cancelled (Ctrl-C); to the caller the call is synchronous.
#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>

#include <atomic>
#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <charconv>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "api/json/json.h"
#include "transport.h"

namespace radalign::client {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

constexpr std::chrono::milliseconds kCancelPollPeriod{50};
// A Simulate response with run 0's tracks is a few MB; this bounds a misbehaving peer.
constexpr std::uint64_t kMaxResponseBytes = std::uint64_t{1} << 30;
constexpr std::size_t kMaxQuotedBodyBytes = 200;  // of a non-JSON error body, in a message

struct Url {
  std::string host;         // without the brackets of an IPv6 literal
  std::string port;         // "80" when the URL has none
  std::string host_header;  // as written in the URL
  std::string base_path;    // "" or "/prefix", no trailing '/'
};

// http://HOST[:PORT][/PREFIX]; "HOST:PORT" alone is taken as http.
api::Result<Url> ParseUrl(const std::string& text) {
  const auto bad = [&text](std::string_view why) {
    return api::InvalidArgument("--http: '" + text + "': " + std::string(why));
  };
  std::string_view rest = text;
  if (const auto scheme_end = rest.find("://"); scheme_end != std::string_view::npos) {
    if (rest.substr(0, scheme_end) != "http") {
      return bad("only http:// URLs are supported (terminate TLS at a proxy)");
    }
    rest.remove_prefix(scheme_end + 3);
  }
  const auto path_start = rest.find('/');
  const std::string_view authority = rest.substr(0, path_start);
  std::string_view path = path_start == std::string_view::npos ? "" : rest.substr(path_start);
  while (!path.empty() && path.back() == '/') path.remove_suffix(1);
  if (path.find_first_of("?#") != std::string_view::npos) return bad("no query or fragment");

  Url url;
  url.host_header = std::string(authority);
  url.base_path = std::string(path);
  std::string_view port;
  if (authority.starts_with('[')) {
    const auto close = authority.find(']');
    if (close == std::string_view::npos) return bad("unclosed '[' in the host");
    url.host = std::string(authority.substr(1, close - 1));
    const std::string_view after = authority.substr(close + 1);
    if (!after.empty()) {
      if (!after.starts_with(':')) return bad("expected ':PORT' after ']'");
      port = after.substr(1);
    }
  } else if (const auto colon = authority.rfind(':'); colon != std::string_view::npos) {
    url.host = std::string(authority.substr(0, colon));
    port = authority.substr(colon + 1);
  } else {
    url.host = std::string(authority);
  }
  if (url.host.empty()) return bad("no host");
  if (port.empty() && authority.ends_with(':')) return bad("empty port");
  if (!port.empty()) {
    unsigned value = 0;
    const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
    if (ec != std::errc() || end != port.data() + port.size() || value == 0 || value > 65535) {
      return bad("port '" + std::string(port) + "' is not in [1, 65535]");
    }
    url.port = std::string(port);
  } else {
    url.port = "80";
  }
  return url;
}

// A JSON error body without the {"code","message"} shape: a code from the HTTP status, as the
// gRPC-HTTP mapping does it (API.md "Errors" read backwards).
grpc::StatusCode GrpcCodeOfHttpStatus(unsigned status) {
  switch (status) {
    case 400:
      return grpc::StatusCode::INVALID_ARGUMENT;
    case 404:
      return grpc::StatusCode::NOT_FOUND;
    case 405:  // the route has no such method
    case 501:
      return grpc::StatusCode::UNIMPLEMENTED;
    case 413:
    case 429:
      return grpc::StatusCode::RESOURCE_EXHAUSTED;
    case 503:
      return grpc::StatusCode::UNAVAILABLE;
    case 504:
      return grpc::StatusCode::DEADLINE_EXCEEDED;
    default:
      return status >= 500 ? grpc::StatusCode::INTERNAL : grpc::StatusCode::UNKNOWN;
  }
}

// The body's "code": a canonical code's number, or UNKNOWN as gRPC reads any other.
grpc::StatusCode GrpcCodeOfNumber(double number) {
  for (int code = 0; code < api::kCanonicalCodes; ++code) {
    if (number == code) return static_cast<grpc::StatusCode>(code);
  }
  return grpc::StatusCode::UNKNOWN;
}

struct Reply {
  unsigned status = 0;
  std::string body;
};

class HttpTransport final : public Transport {
 public:
  HttpTransport(std::string text, Url url, double deadline_s)
      : text_(std::move(text)), url_(std::move(url)), deadline_s_(deadline_s) {}

  api::Result<v1::FitResponse> Fit(const v1::FitRequest& request) override {
    return Call<v1::FitResponse>("/v1/alignment:fit", request, nullptr);
  }

  api::Result<v1::SimulateResponse> Simulate(const v1::SimulateRequest& request,
                                             const api::SimulateControl& control) override {
    return Call<v1::SimulateResponse>("/v1/scenarios:simulate", request, control.cancel);
  }

  // Alive (/healthz) and ready (/readyz) are both needed to serve.
  api::Result<HealthReport> Health() override {
    HealthReport report{true, text_ + ":"};
    for (const char* path : {"/healthz", "/readyz"}) {
      auto reply = Exchange(http::verb::get, path, "", nullptr);
      if (!reply.ok()) return reply.error();
      report.serving = report.serving && reply->status == 200;
      report.detail += std::string(" ") + path + " " + std::to_string(reply->status);
    }
    report.detail += report.serving ? " (SERVING)" : " (NOT_SERVING)";
    return report;
  }

 private:
  template <class Response>
  api::Result<Response> Call(const char* path, const google::protobuf::Message& request,
                             const std::atomic<bool>* cancel) {
    auto body = api::PrintJson(request, api::JsonStyle::kCompact);
    if (!body.ok()) return body.error();
    auto reply = Exchange(http::verb::post, path, std::move(body).value(), cancel);
    if (!reply.ok()) return reply.error();
    if (reply->status != 200) return ErrorOfReply(*reply);
    Response response;
    google::protobuf::util::JsonParseOptions options;
    options.ignore_unknown_fields = true;  // a newer server may send fields this client lacks
    const auto parsed =
        google::protobuf::util::JsonStringToMessage(reply->body, &response, options);
    if (!parsed.ok()) {
      return api::Error{api::ErrorCode::kInternal, Where() + ": the response is not a " +
                                                       Response::descriptor()->full_name() + ": " +
                                                       std::string(parsed.message())};
    }
    return response;
  }

  // The server's {"code": <gRPC code>, "message": "...", "details": [...]}, or what the status
  // line says when the body is not that.
  api::Error ErrorOfReply(const Reply& reply) const {
    google::protobuf::Struct error;
    google::protobuf::util::JsonParseOptions options;
    if (google::protobuf::util::JsonStringToMessage(reply.body, &error, options).ok()) {
      const auto& fields = error.fields();
      const auto code = fields.find("code");
      const auto message = fields.find("message");
      if (code != fields.end() && code->second.has_number_value() && message != fields.end() &&
          message->second.has_string_value()) {
        return ErrorFromGrpcCode(GrpcCodeOfNumber(code->second.number_value()),
                                 message->second.string_value(), Where());
      }
    }
    std::string quoted = reply.body.substr(0, kMaxQuotedBodyBytes);
    if (reply.body.size() > kMaxQuotedBodyBytes) quoted += "...";
    return ErrorFromGrpcCode(GrpcCodeOfHttpStatus(reply.status),
                             "HTTP " + std::to_string(reply.status) + " " + quoted, Where());
  }

  api::Result<Reply> Exchange(http::verb verb, const std::string& path, std::string body,
                              const std::atomic<bool>* cancel) const {
    net::io_context io;
    tcp::resolver resolver(io);
    beast::tcp_stream stream(io);

    http::request<http::string_body> request{verb, url_.base_path + path, 11};
    request.set(http::field::host, url_.host_header);
    request.set(http::field::user_agent, "radalign/" RADALIGN_VERSION);
    request.set(http::field::accept, "application/json");
    if (verb == http::verb::post) request.set(http::field::content_type, "application/json");
    request.keep_alive(false);
    request.body() = std::move(body);
    request.prepare_payload();

    beast::flat_buffer buffer;
    http::response_parser<http::string_body> parser;
    parser.body_limit(kMaxResponseBytes);

    bool finished = false;
    beast::error_code failure;
    const char* stage = "resolve";
    const auto finish = [&](beast::error_code ec, const char* where) {
      failure = ec;
      stage = where;
      finished = true;
    };
    const auto timeout = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(deadline_s_));
    resolver.async_resolve(
        url_.host, url_.port, [&](beast::error_code ec, const tcp::resolver::results_type& hosts) {
          if (ec) return finish(ec, "resolve");
          // One deadline for connect, send and receive together: each step gets what is left.
          if (deadline_s_ > 0) stream.expires_after(timeout);
          stream.async_connect(hosts, [&](beast::error_code ec, const tcp::endpoint&) {
            if (ec) return finish(ec, "connect");
            http::async_write(stream, request, [&](beast::error_code ec, std::size_t) {
              if (ec) return finish(ec, "send");
              http::async_read(stream, buffer, parser,
                               [&](beast::error_code ec, std::size_t) { finish(ec, "receive"); });
            });
          });
        });

    bool cancelled = false;
    while (!finished) {
      io.run_for(kCancelPollPeriod);
      if (!finished && !cancelled && cancel != nullptr && cancel->load()) {
        cancelled = true;
        resolver.cancel();
        stream.cancel();
      }
      if (!finished && io.stopped()) {
        return api::Error{api::ErrorCode::kInternal, Where() + ": the exchange stopped early"};
      }
    }
    beast::error_code ignored;
    stream.socket().shutdown(tcp::socket::shutdown_both, ignored);

    if (failure) {
      if (cancelled) return api::Error{api::ErrorCode::kCancelled, Where() + ": cancelled"};
      if (failure == beast::error::timeout) {
        return api::Error{api::ErrorCode::kDeadlineExceeded,
                          Where() + ": DEADLINE_EXCEEDED: no answer within --deadline-s " +
                              FormatSeconds(deadline_s_) + " (at " + stage + ")"};
      }
      return api::Error{api::ErrorCode::kInternal,
                        Where() + ": " + stage + ": " + failure.message()};
    }
    const auto& response = parser.get();
    return Reply{response.result_int(), response.body()};
  }

  std::string Where() const { return "--http " + text_; }

  std::string text_;  // the URL as given, for messages
  Url url_;
  double deadline_s_;
};

}  // namespace

api::Result<std::unique_ptr<Transport>> MakeHttpTransport(const TransportSpec& spec) {
  auto url = ParseUrl(spec.address);
  if (!url.ok()) return url.error();
  return std::unique_ptr<Transport>(
      std::make_unique<HttpTransport>(spec.address, std::move(url).value(), spec.deadline_s));
}

}  // namespace radalign::client
