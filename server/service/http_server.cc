#include "service/http_server.h"

#include <boost/asio/bind_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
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
#include "service/http_router.h"

namespace radalign::service {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {

constexpr std::uint32_t kHeaderLimitBytes = 16 * 1024;
constexpr std::string_view kJson = "application/json";
constexpr std::string_view kPrometheusText = "text/plain; version=0.0.4";
constexpr std::chrono::seconds kLingerTime{2};
// A flat_buffer reads at most its free capacity (but at least 512 bytes), and the parser consumes
// each read whole, so the capacity left by the header would read a body 512 bytes at a time:
// ~300 reads, each with an epoll_wait and a timer update, for a 150 KB Fit request.
constexpr std::size_t kBodyReadBytes = 64 * 1024;
constexpr int kClientClosedRequest = 499;  // nginx's status for the log and the metrics

std::string_view View(beast::string_view text) { return {text.data(), text.size()}; }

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

}  // namespace

class HttpServer::Impl {
 public:
  Impl(const ServiceContext& context, const HttpOptions& options)
      : context_(context), options_(options), acceptor_(net::make_strand(ioc_)) {}

  class Session;

  api::Result<int> Listen(const std::string& host, const std::string& port);
  void Accept();
  void BeginDrain();
  void Stop();
  void Start();

  void Register(Session* session, std::weak_ptr<Session> weak) {
    std::lock_guard lock(sessions_mutex_);
    sessions_.emplace(session, std::move(weak));
  }
  void Unregister(Session* session) {
    std::lock_guard lock(sessions_mutex_);
    sessions_.erase(session);
  }

  const ServiceContext& context_;
  const HttpOptions options_;
  std::atomic<bool> draining_{false};

 private:
  std::mutex sessions_mutex_;
  std::unordered_map<Session*, std::weak_ptr<Session>> sessions_;
  std::vector<std::thread> threads_;
  // Declared after what sessions touch on destruction: ~io_context destroys pending handlers,
  // and with them the sessions.
  net::io_context ioc_;
  tcp::acceptor acceptor_;
};

class HttpServer::Impl::Session : public std::enable_shared_from_this<Session> {
 public:
  // The server outlives its sessions: the worker pool is drained before the server stops, and
  // stopping destroys the handlers that hold the rest.
  Session(tcp::socket&& socket, Impl* server) : stream_(std::move(socket)), server_(server) {}
  ~Session() { server_->Unregister(this); }

  void Run() {
    server_->Register(this, weak_from_this());
    net::dispatch(stream_.get_executor(),
                  beast::bind_front_handler(&Session::ReadHeader, shared_from_this()));
  }

  // From another thread: closes the connection if it is waiting for a request.
  void CloseIfIdle() {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      if (self->idle_) self->Close();
    });
  }

 private:
  const ServiceContext& context() const { return server_->context_; }
  const HttpOptions& options() const { return server_->options_; }

  void ReadHeader() {
    idle_ = true;
    parser_.emplace();
    parser_->header_limit(kHeaderLimitBytes);
    parser_->body_limit(options().body_limit_bytes);
    stream_.expires_after(options().header_timeout);
    http::async_read_header(stream_, buffer_, *parser_,
                            beast::bind_front_handler(&Session::OnHeader, shared_from_this()));
  }

  void OnHeader(beast::error_code ec, std::size_t /*bytes*/) {
    idle_ = false;
    exchange_ = Exchange{};
    if (ec == http::error::end_of_stream || ec == net::error::operation_aborted ||
        ec == beast::error::timeout || ec == net::error::eof ||
        ec == net::error::connection_reset) {
      return Close();
    }
    if (ec && ec != http::error::body_limit) {
      keep_alive_ = false;
      linger_ = true;
      if (ec == http::error::header_limit) {
        return RespondError(
            MalformedHttp("header over " + std::to_string(kHeaderLimitBytes) + " bytes"));
      }
      return RespondError(MalformedHttp(ec.message()));
    }
    const auto& header = parser_->get();
    exchange_.method_text = std::string(View(header.method_string()));
    exchange_.method = HttpMethodOf(exchange_.method_text);
    keep_alive_ = header.keep_alive();

    // A Content-Length over the limit fails the header already (body_limit); the route still
    // decides the answer if it has an earlier objection (404, 405, 415).
    RouteDecision decision = RouteRequest(exchange_.method_text, View(header.target()),
                                          View(header[http::field::content_type]),
                                          ContentLength(*parser_), options().body_limit_bytes);
    if (ec && !decision.error) decision.error = BodyTooLarge(options().body_limit_bytes);
    exchange_.route = decision.route;
    const bool has_body = ec || !parser_->is_done();
    if (decision.error) {
      // The body is left unread, so the connection cannot carry another request.
      if (has_body) keep_alive_ = false, linger_ = true;
      return RespondError(*decision.error, decision.allow);
    }
    if (!context().ready.load() && RouteApiMethod(decision.route)) {
      if (has_body) keep_alive_ = false, linger_ = true;
      return RespondError(ShuttingDown());
    }
    if (!has_body) return Dispatch();
    const auto expect = header[http::field::expect];
    if (beast::iequals(expect, beast::string_view("100-continue"))) {
      continue_.emplace(http::status::continue_, header.version());
      stream_.expires_after(options().read_timeout);
      return http::async_write(
          stream_, *continue_,
          beast::bind_front_handler(&Session::OnContinueWritten, shared_from_this()));
    }
    ReadBody();
  }

  void OnContinueWritten(beast::error_code ec, std::size_t /*bytes*/) {
    if (ec) return Close();
    ReadBody();
  }

  void ReadBody() {
    stream_.expires_after(options().read_timeout);
    if (const auto length = ContentLength(*parser_); length && !parser_->chunked()) {
      // Straight from the socket into the body, with room for the JSON parser's padding (it then
      // reads the body where it is): beast's string_body would copy it over from the read buffer
      // 64 KB at a time. The bytes read with the header come first.
      std::string& body = parser_->get().body();
      body.reserve(*length + api::kJsonPadding_bytes);
      const std::size_t buffered = std::min<std::size_t>(buffer_.size(), *length);
      body.assign(static_cast<const char*>(buffer_.data().data()), buffered);
      buffer_.consume(buffered);
      body.resize(*length);
      return net::async_read(stream_, net::buffer(body.data() + buffered, *length - buffered),
                             beast::bind_front_handler(&Session::OnBody, shared_from_this()));
    }
    buffer_.reserve(kBodyReadBytes);
    http::async_read(stream_, buffer_, *parser_,
                     beast::bind_front_handler(&Session::OnBody, shared_from_this()));
  }

  void OnBody(beast::error_code ec, std::size_t /*bytes*/) {
    if (ec == http::error::body_limit) {
      keep_alive_ = false;
      linger_ = true;
      return RespondError(BodyTooLarge(options().body_limit_bytes));
    }
    if (ec == beast::error::timeout) {
      keep_alive_ = false;
      return RespondError(BodyTimedOut());
    }
    if (ec) return Close();
    Dispatch();
  }

  void Dispatch() {
    switch (exchange_.route) {
      case HttpRoute::kFit:
      case HttpRoute::kSimulate:
        return Compute();
      case HttpRoute::kHealthz:
        return Respond(200, kJson, R"({"status":"SERVING"})");
      case HttpRoute::kReadyz:
        if (context().ready.load()) return Respond(200, kJson, R"({"status":"SERVING"})");
        return Respond(503, kJson, R"({"status":"NOT_SERVING"})");
      case HttpRoute::kMetrics:
        return Respond(200, kPrometheusText, context().metrics.Serialize());
      case HttpRoute::kUnmatched:
        break;
    }
    RespondError({api::ErrorCode::kNotFound, "no route"});
  }

  void Compute() {
    auto deadline = Clock::time_point::max();
    const auto timeout =
        parser_->get()[beast::string_view(kGrpcTimeoutHeader.data(), kGrpcTimeoutHeader.size())];
    if (!timeout.empty()) {
      const auto parsed = ParseGrpcTimeout(View(timeout));
      if (!parsed) {
        return RespondError(api::InvalidArgument(
            std::string(kGrpcTimeoutHeader) + ": '" + std::string(View(timeout)).substr(0, 32) +
            "' is not a gRPC timeout (1 to 8 digits and a unit H, M, S, m, u or n)"));
      }
      deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(*parsed);
    }
    auto body = std::make_shared<std::string>(std::move(parser_->get().body()));
    const ApiMethod method = *RouteApiMethod(exchange_.route);
    const bool study = method == ApiMethod::kSimulate;
    AdmissionDecision admitted =
        Admit(context().admission, context().compute.limits, AdmissionCost(method, *body), study);
    if (admitted.error) {
      retry_after_ms_ = admitted.retry_after_ms;
      return RespondError(*admitted.error);
    }
    token_ = context().in_flight.Begin(deadline);
    auto token = token_;
    context().metrics.in_flight(Transport::kHttp).Increment();
    stream_.expires_never();
    const auto task = [self = shared_from_this(), token, body, method,
                       ticket = std::move(admitted.ticket)] {
      CallReport report;
      auto result = JsonCall(method, *body, *token, self->context().compute, &report);
      self->context().metrics.Record(Transport::kHttp, method, report, result.ok());
      if (!token->ClaimAnswer()) return;  // the drain has answered it
      auto done = std::make_shared<api::Result<std::string>>(std::move(result));
      net::post(self->stream_.get_executor(), [self, done, report] {
        self->context().metrics.in_flight(Transport::kHttp).Decrement();
        self->exchange_.report = report;
        self->exchange_.computed = true;
        self->StopWatching();
        if (self->client_gone_) return self->Abandon(*done);
        if (!done->ok()) return self->RespondError(done->error());
        self->Respond(200, kJson, std::move(done->value()));
      });
    };
    // Weak: the token must not keep its session alive.
    token->SetAbandon([weak = weak_from_this()] {
      if (auto self = weak.lock()) {
        net::post(self->stream_.get_executor(), [self] { self->AnswerAbandoned(); });
      }
    });
    if (!context().pool.TrySubmit(task, study ? Lane::kStudy : Lane::kFit, token->flag())) {
      token_.reset();
      context().metrics.in_flight(Transport::kHttp).Decrement();
      retry_after_ms_ = kQueueFullRetryAfterMs;
      return RespondError(ServerBusy(context().pool.threads(), context().pool.max_queued()));
    }
    WatchForHangUp();
  }

  // The drain gave up on the work, which cannot be interrupted: UNAVAILABLE now, and the result
  // is dropped when it comes.
  void AnswerAbandoned() {
    context().metrics.in_flight(Transport::kHttp).Decrement();
    StopWatching();
    if (client_gone_) return Abandon(ShuttingDown());
    RespondError(ShuttingDown());
  }

  // Nothing reads the socket while the request computes, so wait for it to become readable: a
  // peer that closed the connection (EOF) has given up on the answer, and the call is cancelled,
  // as a gRPC client's cancel is. Bytes of a pipelined next request end the watch and stay in the
  // socket for the next parse.
  void WatchForHangUp() {
    watching_ = true;
    stream_.socket().async_wait(
        tcp::socket::wait_read,
        beast::bind_front_handler(&Session::OnReadable, shared_from_this()));
  }

  void OnReadable(beast::error_code ec) {
    if (!watching_ || ec) return;  // the answer came first (cancelled wait)
    char byte = 0;
    beast::error_code peek_ec;
    auto& socket = stream_.socket();
    socket.non_blocking(true, peek_ec);
    const std::size_t n = socket.receive(net::buffer(&byte, 1), tcp::socket::message_peek, peek_ec);
    beast::error_code restore_ec;
    socket.non_blocking(false, restore_ec);
    if (peek_ec == net::error::would_block) return WatchForHangUp();  // spurious wake-up
    watching_ = false;
    if (n == 0 || peek_ec) {
      client_gone_ = true;
      if (token_) token_->Cancel();
      context().pool.Wake();
    }
  }

  void StopWatching() {
    if (!watching_) return;
    watching_ = false;
    beast::error_code ec;
    stream_.socket().cancel(ec);
  }

  // The client closed the connection before its answer: log it as nginx does (499) and close.
  void Abandon(const api::Result<std::string>& result) {
    exchange_.status = kClientClosedRequest;
    exchange_.code = result.ok() ? grpc::StatusCode::CANCELLED : GrpcCode(result.error().code);
    exchange_.error = "client closed the connection before the answer";
    Log();
    token_.reset();
    Close();
  }

  // `allow`: the route's methods, sent with a 405.
  void RespondError(const api::Error& error, std::string_view allow = {}) {
    exchange_.code = GrpcCode(error.code);
    exchange_.error = error.message;
    HttpErrorReply reply = ToHttpReply(error, allow);
    allow_ = std::move(reply.allow);
    Respond(reply.status, kJson, std::move(reply.body));
  }

  void Respond(int status, std::string_view content_type, std::string body) {
    exchange_.status = status;
    response_ = {};
    response_.result(static_cast<unsigned>(status));
    response_.version(11);
    response_.set(http::field::server, "radalign");
    response_.set(http::field::content_type,
                  beast::string_view(content_type.data(), content_type.size()));
    if (!allow_.empty()) response_.set(http::field::allow, allow_);
    allow_.clear();
    if (retry_after_ms_ > 0) {
      response_.set(http::field::retry_after, std::to_string((retry_after_ms_ + 999) / 1000));
    }
    retry_after_ms_ = 0;
    const bool keep_alive = keep_alive_ && !server_->draining_.load();
    response_.keep_alive(keep_alive);
    if (exchange_.method == HttpMethod::kHead) {
      response_.content_length(body.size());
    } else {
      response_.body() = std::move(body);
      response_.prepare_payload();
    }
    stream_.expires_after(options().read_timeout);
    http::async_write(
        stream_, response_,
        beast::bind_front_handler(&Session::OnWrite, shared_from_this(), !keep_alive));
  }

  void OnWrite(bool close, beast::error_code ec, std::size_t /*bytes*/) {
    Log();
    token_.reset();
    if (exchange_.computed) {
      // The answer's bytes, before the memory is handed back (assigning an empty string would
      // keep the capacity).
      std::string().swap(response_.body());
      HandBackMemoryAfter(exchange_.report);
    }
    if (!ec && linger_) return Linger();
    if (ec || close) return Close();
    ReadHeader();
  }

  // After an answer that left the request's body unread: closing at once would reset the
  // connection while the client still sends, and the client might lose the answer. Stop sending,
  // read and drop what comes for a short while, then close.
  void Linger() {
    linger_ = false;
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    stream_.expires_after(kLingerTime);
    discard_.resize(64 * 1024);
    stream_.async_read_some(net::buffer(discard_),
                            beast::bind_front_handler(&Session::OnLinger, shared_from_this()));
  }

  void OnLinger(beast::error_code ec, std::size_t bytes) {
    lingered_bytes_ += bytes;
    if (ec || lingered_bytes_ > options().body_limit_bytes) return Close();
    stream_.async_read_some(net::buffer(discard_),
                            beast::bind_front_handler(&Session::OnLinger, shared_from_this()));
  }

  void Log() {
    const double seconds = SecondsSince(exchange_.start);
    context().metrics.HttpHandled(exchange_.method, exchange_.route, exchange_.status, seconds);
    if (!context().log.enabled()) return;
    LogLine line;
    line.Add("transport", "http")
        .Add("method", exchange_.method_text)
        .Add("route", HttpRoutePath(exchange_.route))
        .Add("status", exchange_.status)
        .Add("code", GrpcCodeName(exchange_.code))
        .AddMs("duration_ms", seconds);
    if (exchange_.computed) {
      if (exchange_.route == HttpRoute::kFit) {
        line.Add("samples", exchange_.report.samples)
            .Add("evaluations", exchange_.report.evaluations);
      } else {
        line.Add("runs", exchange_.report.runs);
      }
      line.Add("bytes_in", static_cast<long long>(exchange_.report.request_bytes))
          .Add("bytes_out", static_cast<long long>(exchange_.report.response_bytes));
    }
    beast::error_code ec;
    const auto peer = stream_.socket().remote_endpoint(ec);
    if (!ec) line.Add("peer", peer.address().to_string() + ":" + std::to_string(peer.port()));
    if (!exchange_.error.empty()) line.Add("error", exchange_.error);
    context().log.Write(line);
  }

  void Close() {
    idle_ = false;
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    stream_.socket().close(ec);
  }

  beast::tcp_stream stream_;
  Impl* server_;
  beast::flat_buffer buffer_;
  std::shared_ptr<CallToken> token_;  // a Fit or Simulate in flight, until its response is written
  std::optional<http::request_parser<http::string_body>> parser_;
  std::optional<http::response<http::empty_body>> continue_;
  http::response<http::string_body> response_;
  Exchange exchange_;
  std::string allow_;
  int retry_after_ms_ = 0;  // > 0: the next answer carries Retry-After (whole seconds)
  bool keep_alive_ = true;
  bool linger_ = false;       // the request's body is (partly) unread
  bool watching_ = false;     // WatchForHangUp's wait is pending
  bool client_gone_ = false;  // the peer closed the connection while its request computed
  bool idle_ = false;         // waiting for a request header
  std::vector<char> discard_;
  std::uint64_t lingered_bytes_ = 0;
};

api::Result<int> HttpServer::Impl::Listen(const std::string& host, const std::string& port) {
  beast::error_code ec;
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

void HttpServer::Impl::Accept() {
  acceptor_.async_accept(net::make_strand(ioc_), [this](beast::error_code ec, tcp::socket socket) {
    if (ec == net::error::operation_aborted || !acceptor_.is_open()) return;
    if (!ec) {
      socket.set_option(tcp::no_delay(true), ec);
      std::make_shared<Session>(std::move(socket), this)->Run();
    }
    Accept();
  });
}

void HttpServer::Impl::Start() {
  net::dispatch(acceptor_.get_executor(), [this] { Accept(); });
  const int threads = std::max(1, options_.threads);
  for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { ioc_.run(); });
}

void HttpServer::Impl::BeginDrain() {
  draining_.store(true);
  std::lock_guard lock(sessions_mutex_);
  for (auto& [raw, weak] : sessions_) {
    if (auto session = weak.lock()) session->CloseIfIdle();
  }
}

void HttpServer::Impl::Stop() {
  if (!ioc_.stopped()) {
    std::promise<void> closed;
    net::post(acceptor_.get_executor(), [this, &closed] {
      beast::error_code ec;
      acceptor_.close(ec);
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
void HttpServer::BeginDrain() { impl_->BeginDrain(); }
void HttpServer::Stop() { impl_->Stop(); }

}  // namespace radalign::service
