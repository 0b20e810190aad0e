// --http URL: the service's HTTP/JSON routes (API.md) over HTTP/1.1 with Boost.Beast 1.74; an
// https:// URL over TLS (the server's certificate checked against --tls-ca or the system's CAs,
// and its name or IP address against the URL's host), with --tls-cert / --tls-key if given.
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
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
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
namespace ssl = net::ssl;

constexpr std::chrono::milliseconds kCancelPollPeriod{50};
// A Simulate response with run 0's tracks is a few MB; this bounds a misbehaving peer.
constexpr std::uint64_t kMaxResponseBytes = std::uint64_t{1} << 30;
constexpr std::size_t kMaxQuotedBodyBytes = 200;  // of a non-JSON error body, in a message

struct Url {
  std::string host;         // without the brackets of an IPv6 literal
  std::string port;         // "80" when the URL has none
  std::string host_header;  // as written in the URL
  std::string base_path;    // "" or "/prefix", no trailing '/'
  bool https = false;
};

// http[s]://HOST[:PORT][/PREFIX]; "HOST:PORT" alone is taken as http.
api::Result<Url> ParseUrl(const std::string& text) {
  const auto bad = [&text](std::string_view why) {
    return api::InvalidArgument("--http: '" + text + "': " + std::string(why));
  };
  Url url;
  std::string_view rest = text;
  if (const auto scheme_end = rest.find("://"); scheme_end != std::string_view::npos) {
    const std::string_view scheme = rest.substr(0, scheme_end);
    if (scheme != "http" && scheme != "https") return bad("expected an http:// or https:// URL");
    url.https = scheme == "https";
    rest.remove_prefix(scheme_end + 3);
  }
  const auto path_start = rest.find('/');
  const std::string_view authority = rest.substr(0, path_start);
  std::string_view path = path_start == std::string_view::npos ? "" : rest.substr(path_start);
  while (!path.empty() && path.back() == '/') path.remove_suffix(1);
  if (path.find_first_of("?#") != std::string_view::npos) return bad("no query or fragment");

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
    url.port = url.https ? "443" : "80";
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
  HttpTransport(std::string text, Url url, double deadline_s, std::shared_ptr<ssl::context> tls,
                std::string token)
      : text_(std::move(text)),
        url_(std::move(url)),
        deadline_s_(deadline_s),
        tls_(std::move(tls)),
        token_(std::move(token)) {}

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
    http::request<http::string_body> request{verb, url_.base_path + path, 11};
    request.set(http::field::host, url_.host_header);
    request.set(http::field::user_agent, "radalign/" RADALIGN_VERSION);
    request.set(http::field::accept, "application/json");
    if (!token_.empty()) request.set(http::field::authorization, "Bearer " + token_);
    if (verb == http::verb::post) request.set(http::field::content_type, "application/json");
    request.keep_alive(false);
    request.body() = std::move(body);
    request.prepare_payload();

    net::io_context io;
    if (tls_ == nullptr) {
      beast::tcp_stream stream(io);
      return Transfer(io, stream, request, cancel);
    }
    beast::ssl_stream<beast::tcp_stream> stream(io, *tls_);
    // SNI for a name; the certificate is checked against the URL's host, a name or an address.
    beast::error_code not_an_address;
    net::ip::make_address(url_.host, not_an_address);
    if (not_an_address) SSL_set_tlsext_host_name(stream.native_handle(), url_.host.c_str());
    stream.set_verify_callback(ssl::host_name_verification(url_.host));
    return Transfer(io, stream, request, cancel);
  }

  // Resolve, connect, (handshake,) send, receive: asynchronously, so that the deadline and a
  // cancel apply to every step.
  template <class Stream>
  api::Result<Reply> Transfer(net::io_context& io, Stream& stream,
                              http::request<http::string_body>& request,
                              const std::atomic<bool>* cancel) const {
    constexpr bool kTls = !std::is_same_v<Stream, beast::tcp_stream>;
    tcp::resolver resolver(io);
    beast::tcp_stream& layer = beast::get_lowest_layer(stream);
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
    const auto send = [&] {
      http::async_write(stream, request, [&](beast::error_code ec, std::size_t) {
        if (ec) return finish(ec, "send");
        http::async_read(stream, buffer, parser,
                         [&](beast::error_code ec, std::size_t) { finish(ec, "receive"); });
      });
    };
    const auto timeout = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(deadline_s_));
    resolver.async_resolve(
        url_.host, url_.port, [&](beast::error_code ec, const tcp::resolver::results_type& hosts) {
          if (ec) return finish(ec, "resolve");
          // One deadline for connect, send and receive together: each step gets what is left.
          if (deadline_s_ > 0) layer.expires_after(timeout);
          layer.async_connect(hosts, [&](beast::error_code ec, const tcp::endpoint&) {
            if (ec) return finish(ec, "connect");
            if constexpr (kTls) {
              stream.async_handshake(ssl::stream_base::client, [&](beast::error_code ec) {
                if (ec) return finish(ec, "TLS handshake");
                send();
              });
            } else {
              send();
            }
          });
        });

    bool cancelled = false;
    while (!finished) {
      io.run_for(kCancelPollPeriod);
      if (!finished && !cancelled && cancel != nullptr && cancel->load()) {
        cancelled = true;
        resolver.cancel();
        layer.cancel();
      }
      if (!finished && io.stopped()) {
        return api::Error{api::ErrorCode::kInternal, Where() + ": the exchange stopped early"};
      }
    }
    beast::error_code ignored;
    layer.socket().shutdown(tcp::socket::shutdown_both, ignored);

    // A server that closes without TLS's close_notify after a complete answer is not an error.
    if (failure == ssl::error::stream_truncated && parser.is_done()) failure = {};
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
  std::shared_ptr<ssl::context> tls_;  // null for http://
  std::string token_;                  // empty: none sent
};

// The client's TLS context: TLS 1.2 or later, the peer verified against --tls-ca (else the
// system's CAs), and a client certificate when given.
api::Result<std::shared_ptr<ssl::context>> ClientTls(const Credentials& credentials) {
  auto context = std::make_shared<ssl::context>(ssl::context::tls_client);
  context->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 |
                       ssl::context::no_sslv3 | ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1);
  beast::error_code ec;
  const auto fail = [&](std::string_view flag) {
    return api::InvalidArgument(std::string(flag) + ": " + ec.message());
  };
  if (credentials.ca_pem.empty()) {
    context->set_default_verify_paths(ec);
  } else {
    context->add_certificate_authority(net::buffer(credentials.ca_pem), ec);
  }
  if (ec) return fail("--tls-ca");
  context->set_verify_mode(ssl::verify_peer);
  if (!credentials.cert_pem.empty()) {
    context->use_certificate_chain(net::buffer(credentials.cert_pem), ec);
    if (ec) return fail("--tls-cert");
    context->use_private_key(net::buffer(credentials.key_pem), ssl::context::pem, ec);
    if (ec) return fail("--tls-key");
  }
  return context;
}

}  // namespace

api::Result<std::unique_ptr<Transport>> MakeHttpTransport(const TransportSpec& spec,
                                                          const SecuritySpec& security) {
  auto url = ParseUrl(spec.address);
  if (!url.ok()) return url.error();
  auto credentials = LoadCredentials(security, url->https);
  if (!credentials.ok()) return credentials.error();
  if (!url->https && !credentials->ca_pem.empty()) {
    return api::InvalidArgument("--tls-ca: the --http URL is not https://");
  }
  std::shared_ptr<ssl::context> tls;
  if (url->https) {
    auto context = ClientTls(*credentials);
    if (!context.ok()) return context.error();
    tls = std::move(context.value());
  }
  return std::unique_ptr<Transport>(
      std::make_unique<HttpTransport>(spec.address, std::move(url).value(), spec.deadline_s,
                                      std::move(tls), std::move(credentials->token)));
}

}  // namespace radalign::client
