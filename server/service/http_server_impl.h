// The HTTP adapter's internals (http_server.h): the server's state (HttpServer::Impl) and what its
// sessions share (http_session.h). Included through http_session.h by http_server.cc alone.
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

std::string_view View(beast::string_view text) { return {text.data(), text.size()}; }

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

}  // namespace http_detail

using namespace http_detail;  // NOLINT: this header serves http_server.cc alone

class HttpServer::Impl {
 public:
  Impl(const ServiceContext& context, const HttpOptions& options)
      : context_(context),
        options_(options),
        acceptor_(ioc_, static_cast<std::size_t>(options.max_connections),
                  {[this] { return Sessions(); },
                   [this](tcp::socket socket) { Serve(std::move(socket)); }}) {}

  // The registry's view of a session, whichever stream it runs on.
  class SessionBase {
   public:
    virtual ~SessionBase() = default;
    virtual void CloseIfIdle() = 0;
  };
  template <class Stream>
  class Session;
  void Serve(tcp::socket socket);

  api::Result<int> Listen(const std::string& host, const std::string& port) {
    return acceptor_.Listen(host, port);
  }
  void SetTls(std::shared_ptr<ssl::context> context) {
    std::lock_guard lock(tls_mutex_);
    tls_ = std::move(context);
  }
  void BeginDrain();
  void Stop();
  void Start();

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

  const ServiceContext& context_;
  const HttpOptions options_;
  std::atomic<bool> draining_{false};

 private:
  void StartSession(tcp::socket socket);

  std::mutex sessions_mutex_;
  std::unordered_map<SessionBase*, std::weak_ptr<SessionBase>> sessions_;
  // Null without TLS. A connection keeps the context it started with; SetTls swaps in the next.
  std::mutex tls_mutex_;
  std::shared_ptr<ssl::context> tls_;
  std::vector<std::thread> threads_;
  std::atomic<std::uint64_t> body_bytes_{0};  // HoldBodyBytes over all sessions
  // Declared after what sessions touch on destruction: ~io_context destroys pending handlers,
  // and with them the sessions.
  net::io_context ioc_;
  HttpAcceptor acceptor_;
};

}  // namespace radalign::service
