#include "service/http_server.h"

#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <future>
#include <thread>

#include "service/http_session.h"

namespace radalign::service {

void HttpServer::Impl::StartSession(tcp::socket socket) {
  std::unique_lock lock(tls_mutex_);
  std::shared_ptr<ssl::context> tls = tls_;
  lock.unlock();
  if (tls == nullptr) {
    return std::make_shared<HttpSession<beast::tcp_stream>>(beast::tcp_stream(std::move(socket)),
                                                            &host_)
        ->Run();
  }
  using TlsStream = beast::ssl_stream<beast::tcp_stream>;
  std::make_shared<HttpSession<TlsStream>>(std::move(socket), &host_, std::move(tls))->Run();
}

void HttpServer::Impl::Start() {
  net::dispatch(acceptor_.strand(), [this] { acceptor_.Accept(); });
  const int threads = std::max(1, host_.options_.threads);
  for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { ioc_.run(); });
}

void HttpServer::Impl::Stop() {
  if (!ioc_.stopped()) {
    std::promise<void> closed;
    net::post(acceptor_.strand(), [this, &closed] {
      acceptor_.Close();
      closed.set_value();
    });
    if (!threads_.empty()) closed.get_future().wait();
  }
  ioc_.stop();
  for (auto& thread : threads_) {
    if (thread.joinable() && thread.get_id() != std::this_thread::get_id()) thread.join();
  }
  threads_.clear();
}

HttpServer::HttpServer(const ServiceContext& context, const HttpOptions& options)
    : impl_(std::make_unique<Impl>(context, options)) {}

HttpServer::~HttpServer() { Stop(); }

api::Result<int> HttpServer::Listen(const std::string& host, const std::string& port) {
  return impl_->Listen(host, port);
}
void HttpServer::Start() { impl_->Start(); }
std::optional<api::Error> HttpServer::SetTls(const TlsFiles& files) {
  auto context = MakeTlsContext(files);
  if (!context.ok()) return context.error();
  impl_->SetTls(std::move(context.value()));
  return std::nullopt;
}
void HttpServer::BeginDrain() { impl_->BeginDrain(); }
void HttpServer::Stop() { impl_->Stop(); }

}  // namespace radalign::service
