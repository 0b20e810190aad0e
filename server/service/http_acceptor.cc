#include "service/http_acceptor.h"

#include <algorithm>
#include <array>
#include <string_view>
#include <utility>

#include "service/request_log.h"

namespace radalign::service {
namespace {

namespace net = boost::asio;
using tcp = net::ip::tcp;
using error_code = boost::system::error_code;

constexpr std::chrono::milliseconds kBackOffFirst{10};
constexpr std::chrono::milliseconds kBackOffLast{1000};
// What a connection over the cap reads before it is closed.
constexpr std::string_view kTooManyConnections =
    "HTTP/1.1 503 Service Unavailable\r\nServer: radalign\r\nConnection: close\r\n"
    "Retry-After: 1\r\nContent-Length: 0\r\n\r\n";

}  // namespace

HttpAcceptor::HttpAcceptor(net::io_context& ioc, std::size_t max_connections, Callbacks callbacks)
    : ioc_(ioc),
      max_connections_(max_connections),
      callbacks_(std::move(callbacks)),
      strand_(net::make_strand(ioc)),
      acceptor_(strand_),
      back_off_timer_(strand_) {}

api::Result<int> HttpAcceptor::Listen(const std::string& host, const std::string& port) {
  error_code ec;
  tcp::resolver resolver(ioc_);
  const auto results = resolver.resolve(host, port, tcp::resolver::passive, ec);
  if (ec || results.empty()) {
    return api::InvalidArgument("http listen address " + host + ":" + port + ": cannot resolve (" +
                                ec.message() + ")");
  }
  const tcp::endpoint endpoint = *results.begin();
  const auto fail = [&](std::string_view what) {
    return api::Error{api::ErrorCode::kInternal, "http: cannot " + std::string(what) + " " + host +
                                                     ":" + port + " (" + ec.message() + ")"};
  };
  acceptor_.open(endpoint.protocol(), ec);
  if (ec) return fail("open a socket for");
  acceptor_.set_option(net::socket_base::reuse_address(true), ec);
  if (ec) return fail("set SO_REUSEADDR on");
  acceptor_.bind(endpoint, ec);
  if (ec) return fail("bind");
  acceptor_.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return fail("listen on");
  return static_cast<int>(acceptor_.local_endpoint().port());
}

void HttpAcceptor::Accept() {
  acceptor_.async_accept(net::make_strand(ioc_), [this](const error_code& ec, Socket socket) {
    OnAccept(ec, std::move(socket));
  });
}

void HttpAcceptor::Close() {
  error_code ec;
  acceptor_.close(ec);
  back_off_timer_.cancel();
}

void HttpAcceptor::OnAccept(const error_code& accept_ec, Socket socket) {
  if (accept_ec == net::error::operation_aborted || !acceptor_.is_open()) return;
  if (accept_ec) return BackOff(accept_ec);
  back_off_ = std::chrono::milliseconds(0);
  error_code ec;
  if (callbacks_.connections() >= max_connections_) {
    // One non-blocking send, which any socket buffer takes whole. What the client has sent by now
    // is read first: closing with unread bytes would reset the connection, and the 503 be lost.
    socket.non_blocking(true, ec);
    socket.send(net::buffer(kTooManyConnections.data(), kTooManyConnections.size()), 0, ec);
    std::array<char, 4096> discard;
    for (int reads = 0; reads < 4 && socket.receive(net::buffer(discard), 0, ec) > 0;) ++reads;
    socket.shutdown(tcp::socket::shutdown_both, ec);
    socket.close(ec);
  } else {
    socket.set_option(tcp::no_delay(true), ec);
    callbacks_.serve(std::move(socket));
  }
  Accept();
}

void HttpAcceptor::BackOff(const error_code& ec) {
  if (back_off_.count() == 0) {
    LogEvent("warning", "http: accept failed (" + ec.message() + "); backing off");
  }
  back_off_ = std::clamp(2 * back_off_, kBackOffFirst, kBackOffLast);
  back_off_timer_.expires_after(back_off_);
  back_off_timer_.async_wait([this](const error_code& wait_ec) {
    if (!wait_ec && acceptor_.is_open()) Accept();
  });
}

}  // namespace radalign::service
