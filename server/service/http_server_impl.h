// The HTTP adapter's internals (http_server.h): what its sessions share (SessionHost), what a
// session does to the connection below HTTP (Connection), and the server's state
// (HttpServer::Impl). Included through http_session.h by http_server.cc, and by the HTTP fuzz
// harness (tests/fuzz/http_request_fuzz.cc), which runs a session over an in-memory stream.
#pragma once

#include <algorithm>
#include <atomic>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/version.hpp>
#include <future>
#include <mutex>
#include <optional>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "api/json/json.h"
#include "service/error_mapping.h"
#include "service/grpc_timeout.h"
#include "service/handlers.h"
#include "service/http_acceptor.h"
#include "service/http_router.h"
#include "service/http_server.h"

namespace radalign::service {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
namespace ssl = net::ssl;

namespace http_detail {

constexpr std::uint32_t kHeaderLimitBytes = 16 * 1024;
constexpr std::string_view kJson = "application/json";
constexpr std::string_view kPrometheusText = "text/plain; version=0.0.4";
constexpr std::chrono::seconds kLingerTime{2};
constexpr std::chrono::seconds kTlsShutdownTime{1};
// A flat_buffer reads at most its free capacity (but at least 512 bytes), and the parser consumes
// each read whole, so the capacity left by the header would read a body 512 bytes at a time:
// ~300 reads, each with an epoll_wait and a timer update, for a 150 KB Fit request.
constexpr std::size_t kBodyReadBytes = 64 * 1024;
constexpr int kClientClosedRequest = 499;  // nginx's status for the log and the metrics

inline std::string_view View(beast::string_view text) { return {text.data(), text.size()}; }

// RFC 9112's checks of a parsed header's framing and Host (CheckFraming).
template <class Header>
std::optional<api::Error> FramingRefusal(const Header& header) {
  std::string transfer_encoding;  // every Transfer-Encoding field, as one list
  for (auto [it, end] = header.equal_range(http::field::transfer_encoding); it != end; ++it) {
    if (!transfer_encoding.empty()) transfer_encoding += ", ";
    transfer_encoding += View(it->value());
  }
  return CheckFraming({header.version(), static_cast<int>(header.count(http::field::host)),
                       transfer_encoding, header.count(http::field::content_length) > 0});
}

// Our own signal that the server's bound on bodies in flight is reached; never the parser's, since
// a flat_buffer without a max_size does not overflow.
constexpr http::error kBodiesInFlightFull = http::error::buffer_overflow;

template <class Parser>
std::optional<std::uint64_t> ContentLength(const Parser& parser) {
  const auto length = parser.content_length();
  if (!length) return std::nullopt;
  return *length;
}

// What the request log and the metrics want to know of one exchange.
struct Exchange {
  Clock::time_point start = Clock::now();
  HttpMethod method = HttpMethod::kOther;
  std::string method_text;
  HttpRoute route = HttpRoute::kUnmatched;
  int status = 0;
  grpc::StatusCode code = grpc::StatusCode::OK;
  std::string error;
  CallReport report;
  bool computed = false;
};

// What a session does to the connection below HTTP: timeouts, the socket's state, closing; one
// specialisation per lowest layer. The server's sessions run on a TCP stream, plain or under TLS;
// the fuzz harness gives its in-memory stream its own.
template <class Layer>
struct Connection;

template <>
struct Connection<beast::tcp_stream> {
  enum class Peek { kData, kNothing, kGone };

  static void ExpiresAfter(beast::tcp_stream& s, Clock::duration timeout) {
    s.expires_after(timeout);
  }
  static void ExpiresNever(beast::tcp_stream& s) { s.expires_never(); }
  // Ends a pending read or wait with operation_aborted.
  static void Cancel(beast::tcp_stream& s) {
    beast::error_code ec;
    s.socket().cancel(ec);
  }
  // Bytes received and not read yet.
  static std::size_t Available(beast::tcp_stream& s) {
    beast::error_code ec;
    return s.socket().available(ec);
  }
  template <class Handler>
  static void AsyncWaitReadable(beast::tcp_stream& s, Handler&& handler) {
    s.socket().async_wait(tcp::socket::wait_read, std::forward<Handler>(handler));
  }
  // After a wake-up: is there a byte to read, nothing (spurious), or has the peer gone?
  static Peek PeekPeer(beast::tcp_stream& s) {
    char byte = 0;
    beast::error_code ec;
    auto& socket = s.socket();
    socket.non_blocking(true, ec);
    const std::size_t n = socket.receive(net::buffer(&byte, 1), tcp::socket::message_peek, ec);
    beast::error_code restore_ec;
    socket.non_blocking(false, restore_ec);
    if (ec == net::error::would_block) return Peek::kNothing;
    return n == 0 || ec ? Peek::kGone : Peek::kData;
  }
  static void ShutdownSend(beast::tcp_stream& s) {
    beast::error_code ec;
    s.socket().shutdown(tcp::socket::shutdown_send, ec);
  }
  static void Close(beast::tcp_stream& s) {
    ShutdownSend(s);
    beast::error_code ec;
    s.socket().close(ec);
  }
  // "address:port", or empty when unknown.
  static std::string Peer(beast::tcp_stream& s) {
    beast::error_code ec;
    const auto peer = s.socket().remote_endpoint(ec);
    if (ec) return {};
    return peer.address().to_string() + ":" + std::to_string(peer.port());
  }
};

// The registry's view of a session, whichever stream it runs on.
class SessionBase {
 public:
  virtual ~SessionBase() = default;
  virtual void CloseIfIdle() = 0;
};

// What the sessions of one listener share: the service, the listener's options, the drain, the
// registry of open sessions (the connection cap counts them, the drain closes the idle ones) and
// the bytes of the bodies being received.
class SessionHost {
 public:
  SessionHost(const ServiceContext& context, const HttpOptions& options)
      : context_(context), options_(options) {}

  void Register(SessionBase* session, std::weak_ptr<SessionBase> weak) {
    std::lock_guard lock(sessions_mutex_);
    sessions_.emplace(session, std::move(weak));
  }
  void Unregister(SessionBase* session) {
    std::lock_guard lock(sessions_mutex_);
    sessions_.erase(session);
  }
  std::size_t Sessions() {
    std::lock_guard lock(sessions_mutex_);
    return sessions_.size();
  }
  bool HoldBodyBytes(std::uint64_t bytes) {
    if (body_bytes_.fetch_add(bytes) + bytes <= options_.body_bytes_in_flight) return true;
    body_bytes_.fetch_sub(bytes);
    return false;
  }
  void ReleaseBodyBytes(std::uint64_t bytes) { body_bytes_.fetch_sub(bytes); }
  // Every answer from now on closes its connection, and the idle connections are closed.
  void BeginDrain() {
    draining_.store(true);
    std::lock_guard lock(sessions_mutex_);
    for (auto& [raw, weak] : sessions_) {
      if (auto session = weak.lock()) session->CloseIfIdle();
    }
  }
  bool draining() const { return draining_.load(); }

  const ServiceContext& context_;
  const HttpOptions options_;

 private:
  std::atomic<bool> draining_{false};
  std::mutex sessions_mutex_;
  std::unordered_map<SessionBase*, std::weak_ptr<SessionBase>> sessions_;
  std::atomic<std::uint64_t> body_bytes_{0};  // HoldBodyBytes over all sessions
};

// One connection: http_session.h.
template <class Stream>
class HttpSession;

}  // namespace http_detail

using namespace http_detail;  // NOLINT: this header serves http_server.cc (and the fuzz harness)

class HttpServer::Impl {
 public:
  Impl(const ServiceContext& context, const HttpOptions& options)
      : host_(context, options),
        acceptor_(ioc_, static_cast<std::size_t>(options.max_connections),
                  {[this] { return host_.Sessions(); },
                   [this](tcp::socket socket) { StartSession(std::move(socket)); }}) {}

  api::Result<int> Listen(const std::string& host, const std::string& port) {
    return acceptor_.Listen(host, port);
  }
  void SetTls(std::shared_ptr<ssl::context> context) {
    std::lock_guard lock(tls_mutex_);
    tls_ = std::move(context);
  }
  void BeginDrain() { host_.BeginDrain(); }
  void Stop();
  void Start();

 private:
  void StartSession(tcp::socket socket);

  // Before ioc_: ~io_context destroys pending handlers, and with them the sessions, which
  // unregister from it.
  SessionHost host_;
  // Null without TLS. A connection keeps the context it started with; SetTls swaps in the next.
  std::mutex tls_mutex_;
  std::shared_ptr<ssl::context> tls_;
  std::vector<std::thread> threads_;
  net::io_context ioc_;
  HttpAcceptor acceptor_;
};

}  // namespace radalign::service
