// One HTTP connection of the adapter (http_server.h), over a plain or a TLS stream: a header, the
// body, the call on the worker pool, the answer, keep-alive. Included by http_server.cc, and by
// the HTTP fuzz harness, which runs it over an in-memory stream.
#pragma once

#include <memory>
#include <string>
#include <type_traits>

#include "service/http_server_impl.h"

namespace radalign::service::http_detail {

// Stream: beast::tcp_stream, or beast::ssl_stream over one for HTTPS; any stream whose lowest
// layer has a Connection.
template <class Stream>
class HttpSession final : public SessionBase,
                          public std::enable_shared_from_this<HttpSession<Stream>> {
  using Layer = std::remove_reference_t<decltype(beast::get_lowest_layer(std::declval<Stream&>()))>;
  using Conn = Connection<Layer>;
  static constexpr bool kTls = !std::is_same_v<Stream, Layer>;  // a stream over a layer: TLS

 public:
  // The host outlives its sessions: the worker pool is drained before the server stops, and
  // stopping destroys the handlers that hold the rest.
  // (Each constructor is compiled only for the stream it fits.)
  HttpSession(Stream&& stream, SessionHost* host)
      : stream_(std::move(stream)), host_(host), body_timer_(stream_.get_executor()) {}
  HttpSession(tcp::socket&& socket, SessionHost* host, std::shared_ptr<ssl::context> tls)
      : tls_(std::move(tls)),
        stream_(std::move(socket), *tls_),
        host_(host),
        body_timer_(stream_.get_executor()) {}
  ~HttpSession() override {
    ReleaseBodyBytes();
    host_->Unregister(this);
  }

  void Run() {
    host_->Register(this, this->weak_from_this());
    if constexpr (kTls) {
      // The handshake counts against the header's time, so a silent or plaintext peer is dropped.
      Conn::ExpiresAfter(layer(), options().header_timeout);
      stream_.async_handshake(
          ssl::stream_base::server,
          beast::bind_front_handler(&HttpSession::OnHandshake, shared_from_this()));
    } else {
      net::dispatch(stream_.get_executor(),
                    beast::bind_front_handler(&HttpSession::ReadHeader, shared_from_this()));
    }
  }

  // From another thread: closes the connection if it is waiting for a request.
  void CloseIfIdle() override {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      // Not Close(): TLS's close_notify would race the pending read.
      if (self->idle_) self->CloseSocket();
    });
  }

 private:
  using std::enable_shared_from_this<HttpSession<Stream>>::shared_from_this;
  const ServiceContext& context() const { return host_->context_; }
  const HttpOptions& options() const { return host_->options_; }
  Layer& layer() { return beast::get_lowest_layer(stream_); }

  // A failed handshake (plaintext, an untrusted or missing client certificate) closes the
  // connection; TLS has already told the peer why.
  void OnHandshake(beast::error_code ec) {
    if (ec) return CloseSocket();
    ReadHeader();
  }

  void ReadHeader() {
    idle_ = true;
    parser_.emplace();
    parser_->header_limit(kHeaderLimitBytes);
    parser_->body_limit(options().body_limit_bytes);
    Conn::ExpiresAfter(layer(), options().header_timeout);
    http::async_read_header(stream_, buffer_, *parser_,
                            beast::bind_front_handler(&HttpSession::OnHeader, shared_from_this()));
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
    ScreenRoute(View(header.target()), View(header[http::field::authorization]),
                {options().api_routes, options().metrics_route, context().tokens}, &decision);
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
    // RFC 9110 10.1.1: an HTTP/1.0 client does not know 100 Continue; its expectation is ignored.
    const auto expect = header[http::field::expect];
    if (header.version() >= 11 && beast::iequals(expect, beast::string_view("100-continue"))) {
      continue_.emplace(http::status::continue_, header.version());
      Conn::ExpiresAfter(layer(), options().read_timeout);
      return http::async_write(
          stream_, *continue_,
          beast::bind_front_handler(&HttpSession::OnContinueWritten, shared_from_this()));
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
    Conn::ExpiresNever(layer());
    const unsigned generation = ++body_generation_;
    body_timer_.expires_after(options().read_timeout);
    body_timer_.async_wait([self = shared_from_this(), generation](beast::error_code ec) {
      if (ec || generation != self->body_generation_) return;
      self->body_timed_out_ = true;
      Conn::Cancel(self->layer());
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
      const std::size_t arrived = body_received_ + Conn::Available(layer());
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
    if (bytes > held_body_bytes_ && !host_->HoldBodyBytes(bytes - held_body_bytes_)) return false;
    held_body_bytes_ = std::max<std::uint64_t>(held_body_bytes_, bytes);
    return true;
  }

  void ReleaseBodyBytes() { host_->ReleaseBodyBytes(std::exchange(held_body_bytes_, 0)); }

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
    Conn::ExpiresNever(layer());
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
    token->SetAbandon([weak = this->weak_from_this()] {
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

  // The drain gave up on work that has not stopped since its cancel: UNAVAILABLE now, and the
  // result is dropped when it comes.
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
    Conn::AsyncWaitReadable(
        layer(), beast::bind_front_handler(&HttpSession::OnReadable, shared_from_this()));
  }

  void OnReadable(beast::error_code ec) {
    if (!watching_ || ec) return;  // the answer came first (cancelled wait)
    const auto peek = Conn::PeekPeer(layer());
    if (peek == Conn::Peek::kNothing) return WatchForHangUp();  // spurious wake-up
    watching_ = false;
    if (peek == Conn::Peek::kGone) {
      client_gone_ = true;
      if (token_) token_->Cancel();
      context().pool.Wake();
    }
  }

  void StopWatching() {
    if (!watching_) return;
    watching_ = false;
    Conn::Cancel(layer());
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
    exchange_.error = error.message;  // the log escapes it
    // A message quoting the client's bytes (a path, a content type) must reach it as UTF-8.
    api::Error shown = error;
    shown.message = ValidUtf8(error.message);
    HttpErrorReply reply = ToHttpReply(shown, allow);
    allow_ = std::move(reply.allow);
    challenge_ = error.code == api::ErrorCode::kUnauthenticated;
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
    if (challenge_)
      response_.set(http::field::www_authenticate,
                    beast::string_view(kBearerChallenge.data(), kBearerChallenge.size()));
    challenge_ = false;
    const bool keep_alive = keep_alive_ && !host_->draining();
    response_.keep_alive(keep_alive);
    if (exchange_.method == HttpMethod::kHead) {
      response_.content_length(body.size());
    } else {
      response_.body() = std::move(body);
      response_.prepare_payload();
    }
    Conn::ExpiresAfter(layer(), options().read_timeout);
    http::async_write(
        stream_, response_,
        beast::bind_front_handler(&HttpSession::OnWrite, shared_from_this(), !keep_alive));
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
    Conn::ShutdownSend(layer());
    Conn::ExpiresAfter(layer(), kLingerTime);
    discard_.resize(64 * 1024);
    stream_.async_read_some(net::buffer(discard_),
                            beast::bind_front_handler(&HttpSession::OnLinger, shared_from_this()));
  }

  void OnLinger(beast::error_code ec, std::size_t bytes) {
    lingered_bytes_ += bytes;
    if (ec || lingered_bytes_ > options().body_limit_bytes) return Close();
    stream_.async_read_some(net::buffer(discard_),
                            beast::bind_front_handler(&HttpSession::OnLinger, shared_from_this()));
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
    if (const std::string peer = Conn::Peer(layer()); !peer.empty()) line.Add("peer", peer);
    if (!exchange_.error.empty()) line.Add("error", exchange_.error);
    context().log.Write(line);
  }

  // TLS first says close_notify (briefly: a peer that does not answer is not waited for), so that
  // a client reading to the end of the connection sees a clean end rather than a truncation.
  void Close() {
    idle_ = false;
    if constexpr (kTls) {
      if (!tls_closing_) {
        tls_closing_ = true;
        Conn::ExpiresAfter(layer(), kTlsShutdownTime);
        return stream_.async_shutdown(
            [self = shared_from_this()](beast::error_code) { self->CloseSocket(); });
      }
    }
    CloseSocket();
  }

  void CloseSocket() {
    idle_ = false;
    Conn::Close(layer());
  }

  std::shared_ptr<ssl::context> tls_;  // before stream_, which holds a reference to it
  Stream stream_;
  SessionHost* host_;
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
  int retry_after_ms_ = 0;  // > 0: the next answer carries Retry-After (whole seconds)
  bool keep_alive_ = true;
  bool linger_ = false;       // the request's body is (partly) unread
  bool watching_ = false;     // WatchForHangUp's wait is pending
  bool client_gone_ = false;  // the peer closed the connection while its request computed
  bool idle_ = false;         // waiting for a request header
  bool challenge_ = false;    // the answer is a 401: send WWW-Authenticate
  bool tls_closing_ = false;  // close_notify sent or being sent
  std::vector<char> discard_;
  std::uint64_t lingered_bytes_ = 0;
};

}  // namespace radalign::service::http_detail
