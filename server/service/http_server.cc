#include "service/http_server.h"

#include <algorithm>
#include <atomic>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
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
#include "service/handlers.h"
#include "service/http_acceptor.h"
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

}  // namespace

class HttpServer::Impl {
 public:
  Impl(const ServiceContext& context, const HttpOptions& options)
      : context_(context),
        options_(options),
        acceptor_(ioc_, static_cast<std::size_t>(options.max_connections),
                  {[this] { return Sessions(); },
                   [this](tcp::socket socket) { Serve(std::move(socket)); }}) {}

  class Session;
  void Serve(tcp::socket socket);

  api::Result<int> Listen(const std::string& host, const std::string& port) {
    return acceptor_.Listen(host, port);
  }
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
  std::mutex sessions_mutex_;
  std::unordered_map<Session*, std::weak_ptr<Session>> sessions_;
  std::vector<std::thread> threads_;
  std::atomic<std::uint64_t> body_bytes_{0};  // HoldBodyBytes over all sessions
  // Declared after what sessions touch on destruction: ~io_context destroys pending handlers,
  // and with them the sessions.
  net::io_context ioc_;
  HttpAcceptor acceptor_;
};

class HttpServer::Impl::Session : public std::enable_shared_from_this<Session> {
 public:
  // The server outlives its sessions: the worker pool is drained before the server stops, and
  // stopping destroys the handlers that hold the rest.
  Session(tcp::socket&& socket, Impl* server)
      : stream_(std::move(socket)), server_(server), body_timer_(stream_.get_executor()) {}
  ~Session() {
    ReleaseBodyBytes();
    server_->Unregister(this);
  }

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
        // The parser has taken the request line if it came in the same read as the rest.
        const std::string_view unparsed(static_cast<const char*>(buffer_.data().data()),
                                        buffer_.size());
        const bool line_complete =
            !parser_->get().target().empty() || unparsed.find('\n') != std::string_view::npos;
        return RespondError(HeaderTooLarge(line_complete, kHeaderLimitBytes));
      }
      return RespondError(MalformedHttp(ec.message()));
    }
    const auto& header = parser_->get();
    exchange_.method_text = std::string(View(header.method_string()));
    exchange_.method = HttpMethodOf(exchange_.method_text);
    keep_alive_ = header.keep_alive();
    if (auto refusal = FramingRefusal(header)) {
      keep_alive_ = false;
      linger_ = true;
      return RespondError(*refusal);
    }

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

  // The read timeout is a timer of our own, not the stream's: the stream's closes the socket when
  // it fires, and then the 408 could never be written.
  void ReadBody() {
    stream_.expires_never();
    const unsigned generation = ++body_generation_;
    body_timer_.expires_after(options().read_timeout);
    body_timer_.async_wait([self = shared_from_this(), generation](beast::error_code ec) {
      if (ec || generation != self->body_generation_) return;
      self->body_timed_out_ = true;
      beast::error_code ignored;
      self->stream_.socket().cancel(ignored);
    });
    if (const auto length = ContentLength(*parser_); length && !parser_->chunked()) {
      // Straight from the socket into the body (beast's string_body would reserve the announced
      // length at once, and copy from the read buffer). The bytes read with the header come first.
      std::string& body = parser_->get().body();
      const std::size_t buffered = std::min<std::size_t>(buffer_.size(), *length);
      if (!HoldBodyBytes(buffered)) return OnBody(kBodiesInFlightFull);
      body.assign(static_cast<const char*>(buffer_.data().data()), buffered);
      buffer_.consume(buffered);
      body_received_ = buffered;
      return ReadFixedBody(*length);
    }
    buffer_.reserve(kBodyReadBytes);
    ReadChunkedBody();
  }

  // The body's buffer grows as its bytes arrive: to what the socket holds, and at least doubling
  // (from 64 KB), so that a header announcing 64 MB costs nothing until 64 MB come, and a body
  // already received takes one allocation; with room for the JSON parser's padding at its full
  // length (it then reads the body where it is). Zeroed once per byte of capacity.
  void ReadFixedBody(std::size_t length) {
    std::string& body = parser_->get().body();
    if (body_received_ == length) {
      body.resize(length);
      return OnBody({});
    }
    if (body_received_ == body.size()) {
      beast::error_code ec;
      const std::size_t arrived = body_received_ + stream_.socket().available(ec);
      const std::size_t size =
          std::min(length, std::max({2 * body.size(), kBodyReadBytes, arrived}));
      const std::size_t padding = size == length ? api::kJsonPadding_bytes : 0;
      if (!HoldBodyBytes(size)) return OnBody(kBodiesInFlightFull);
      body.reserve(size + padding);
      body.resize(size);
    }
    stream_.async_read_some(
        net::buffer(body.data() + body_received_, body.size() - body_received_),
        [self = shared_from_this(), length](beast::error_code ec, std::size_t bytes) {
          self->body_received_ += bytes;
          if (ec) return self->OnBody(ec);
          self->ReadFixedBody(length);
        });
  }

  void ReadChunkedBody() {
    http::async_read_some(
        stream_, buffer_, *parser_,
        [self = shared_from_this()](beast::error_code ec, std::size_t /*bytes*/) {
          if (!ec && !self->HoldBodyBytes(self->parser_->get().body().capacity())) {
            ec = kBodiesInFlightFull;
          }
          if (ec || self->parser_->is_done()) return self->OnBody(ec);
          self->ReadChunkedBody();
        });
  }

  // Counts this request's body buffer, now `bytes`, against the server's bound.
  bool HoldBodyBytes(std::size_t bytes) {
    if (bytes > held_body_bytes_ && !server_->HoldBodyBytes(bytes - held_body_bytes_)) return false;
    held_body_bytes_ = std::max<std::uint64_t>(held_body_bytes_, bytes);
    return true;
  }

  void ReleaseBodyBytes() { server_->ReleaseBodyBytes(std::exchange(held_body_bytes_, 0)); }

  void OnBody(beast::error_code ec) {
    ++body_generation_;
    body_timer_.cancel();
    ReleaseBodyBytes();
    const bool timed_out = std::exchange(body_timed_out_, false);
    if (!ec) return Dispatch();
    keep_alive_ = false;
    linger_ = true;
    if (ec == http::error::body_limit) {
      return RespondError(BodyTooLarge(options().body_limit_bytes));
    }
    if (ec == kBodiesInFlightFull) {
      return RespondError(BodiesInFlightOver(options().body_bytes_in_flight));
    }
    if (timed_out) return RespondError(BodyTimedOut());
    // The parser's (a bad chunk size): the client is told; the socket's: there is nobody to tell.
    if (ec.category() == beast::error_code(http::error::bad_chunk).category()) {
      return RespondError(MalformedHttp(ec.message()));
    }
    Close();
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
    token_ = context().in_flight.Begin();
    auto token = token_;
    auto body = std::make_shared<std::string>(std::move(parser_->get().body()));
    const ApiMethod method = *RouteApiMethod(exchange_.route);
    context().metrics.in_flight(Transport::kHttp).Increment();
    stream_.expires_never();
    const bool queued = context().pool.TrySubmit([self = shared_from_this(), token, body, method] {
      CallReport report;
      auto result = JsonCall(method, *body, *token, self->context().compute, &report);
      self->context().metrics.Record(Transport::kHttp, method, report, result.ok());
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
    });
    if (!queued) {
      token_.reset();
      context().metrics.in_flight(Transport::kHttp).Decrement();
      return RespondError(ServerBusy(context().pool.threads(), context().pool.max_queued()));
    }
    WatchForHangUp();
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
  net::steady_timer body_timer_;  // the read timeout of a body
  unsigned body_generation_ = 0;  // which body the timer's wait is for
  bool body_timed_out_ = false;
  std::size_t body_received_ = 0;      // bytes of a Content-Length body in its buffer
  std::uint64_t held_body_bytes_ = 0;  // this body's share of the server's bodies in flight
  beast::flat_buffer buffer_;
  std::shared_ptr<CallToken> token_;  // a Fit or Simulate in flight, until its response is written
  std::optional<http::request_parser<http::string_body>> parser_;
  std::optional<http::response<http::empty_body>> continue_;
  http::response<http::string_body> response_;
  Exchange exchange_;
  std::string allow_;
  bool keep_alive_ = true;
  bool linger_ = false;       // the request's body is (partly) unread
  bool watching_ = false;     // WatchForHangUp's wait is pending
  bool client_gone_ = false;  // the peer closed the connection while its request computed
  bool idle_ = false;         // waiting for a request header
  std::vector<char> discard_;
  std::uint64_t lingered_bytes_ = 0;
};

void HttpServer::Impl::Serve(tcp::socket socket) {
  std::make_shared<Session>(std::move(socket), this)->Run();
}

void HttpServer::Impl::Start() {
  net::dispatch(acceptor_.strand(), [this] { acceptor_.Accept(); });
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
void HttpServer::BeginDrain() { impl_->BeginDrain(); }
void HttpServer::Stop() { impl_->Stop(); }

}  // namespace radalign::service
