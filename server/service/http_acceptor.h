// The HTTP listener: binds, accepts, and hands each connection on, with the two defences that a
// descriptor-starved server needs. Past the connection cap a new connection is told 503 and closed
// at once, without a read, so that idle and half-sent connections cannot take every descriptor.
// After an accept error (EMFILE, ENFILE, ENOBUFS) it waits, from 10 ms doubling to 1 s, instead of
// accepting again at once: the pending connection stays in the backlog, and an immediate accept
// would fail again, at 100 % CPU, until a descriptor frees up.
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <chrono>
#include <cstddef>
#include <functional>
#include <string>

#include "api/error.h"

namespace radalign::service {

class HttpAcceptor {
 public:
  using Socket = boost::asio::ip::tcp::socket;
  struct Callbacks {
    std::function<std::size_t()> connections;  // how many are open now
    std::function<void(Socket)> serve;         // one accepted under the cap, on its own strand
  };

  HttpAcceptor(boost::asio::io_context& ioc, std::size_t max_connections, Callbacks callbacks);

  // Binds and listens on host:port (port 0: a free one); returns the bound port.
  api::Result<int> Listen(const std::string& host, const std::string& port);
  // Accepts until Close; both run on the acceptor's strand (post them from elsewhere).
  void Accept();
  void Close();
  const boost::asio::strand<boost::asio::io_context::executor_type>& strand() const {
    return strand_;
  }

 private:
  void OnAccept(const boost::system::error_code& ec, Socket socket);
  void BackOff(const boost::system::error_code& ec);

  boost::asio::io_context& ioc_;
  const std::size_t max_connections_;
  Callbacks callbacks_;
  boost::asio::strand<boost::asio::io_context::executor_type> strand_;
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::steady_timer back_off_timer_;
  std::chrono::milliseconds back_off_{0};  // 0: the last accept succeeded
};

}  // namespace radalign::service
