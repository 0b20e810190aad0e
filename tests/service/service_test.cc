// The service's pieces without a socket: the error mapping of both transports, the HTTP router,
// the bytes-to-bytes handlers with their cancellation and deadline, the worker pool's bound, the
// settings and the metrics' exposition.
#include <google/protobuf/util/json_util.h>
#include <grpcpp/impl/codegen/proto_utils.h>
#include <gtest/gtest.h>
#include <sched.h>

#include <cctype>
#include <chrono>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "api/json/json.h"
#include "common/api_vectors.h"
#include "common/command_line.h"
#include "google/rpc/code.pb.h"
#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"
#include "service/admission.h"
#include "service/call.h"
#include "service/error_mapping.h"
#include "service/grpc_timeout.h"
#include "service/handlers.h"
#include "service/http_router.h"
#include "service/metrics.h"
#include "service/options.h"
#include "service/routes.h"
#include "service/worker_pool.h"

namespace radalign::service {
namespace {

using api::ErrorCode;

using testing::VectorRequest;

grpc::ByteBuffer ToBytes(const google::protobuf::Message& message) {
  grpc::ByteBuffer bytes;
  bool own = false;
  EXPECT_TRUE(
      grpc::SerializationTraits<google::protobuf::Message>::Serialize(message, &bytes, &own).ok());
  return bytes;
}

template <class M>
M FromBytes(const grpc::ByteBuffer& bytes) {
  grpc::ByteBuffer copy(bytes);
  M message;
  EXPECT_TRUE(grpc::SerializationTraits<M>::Deserialize(&copy, &message).ok());
  return message;
}

// --- error mapping -------------------------------------------------------------------------------

TEST(ErrorMapping, EveryApiCodeHasOneGrpcCodeAndOneHttpStatus) {
  struct Row {
    ErrorCode code;
    grpc::StatusCode grpc;
    int http;
  };
  const Row rows[] = {
      {ErrorCode::kInvalidArgument, grpc::StatusCode::INVALID_ARGUMENT, 400},
      {ErrorCode::kFailedPrecondition, grpc::StatusCode::FAILED_PRECONDITION, 400},
      {ErrorCode::kResourceExhausted, grpc::StatusCode::RESOURCE_EXHAUSTED, 429},
      {ErrorCode::kDeadlineExceeded, grpc::StatusCode::DEADLINE_EXCEEDED, 504},
      {ErrorCode::kCancelled, grpc::StatusCode::CANCELLED, 503},
      {ErrorCode::kUnimplemented, grpc::StatusCode::UNIMPLEMENTED, 501},
      {ErrorCode::kInternal, grpc::StatusCode::INTERNAL, 500},
      {ErrorCode::kNotFound, grpc::StatusCode::NOT_FOUND, 404},
      {ErrorCode::kUnavailable, grpc::StatusCode::UNAVAILABLE, 503},
      {ErrorCode::kUnauthenticated, grpc::StatusCode::UNAUTHENTICATED, 401},
  };
  for (const Row& row : rows) {
    SCOPED_TRACE(std::string(api::ErrorCodeName(row.code)));
    EXPECT_EQ(GrpcCode(row.code), row.grpc);
    EXPECT_EQ(HttpStatus(row.code), row.http);
    // The canonical names agree between the API layer and gRPC.
    EXPECT_EQ(GrpcCodeName(row.grpc), api::ErrorCodeName(row.code));
    const grpc::Status status = ToGrpcStatus({row.code, "x: y"});
    EXPECT_EQ(status.error_code(), row.grpc);
    EXPECT_EQ(status.error_message(), "x: y");
    const HttpErrorReply http = ToHttpReply({row.code, "x: y"}, "POST");
    EXPECT_EQ(http.status, row.http);
    EXPECT_EQ(http.body, ErrorBody(row.grpc, "x: y"));
    EXPECT_EQ(http.allow, "");  // only a 405 says which methods
  }
}

// The statuses HTTP has beyond the code's own: the body keeps the code, only the status changes.
TEST(ErrorMapping, HttpStatusHintsGiveTheirStatusAndKeepTheCode) {
  struct Row {
    ErrorCode code;
    api::HttpStatusHint hint;
    int http;
    std::string_view allow;
  };
  const Row rows[] = {
      {ErrorCode::kUnimplemented, api::HttpStatusHint::kMethodNotAllowed, 405, "POST"},
      {ErrorCode::kResourceExhausted, api::HttpStatusHint::kPayloadTooLarge, 413, ""},
      {ErrorCode::kInvalidArgument, api::HttpStatusHint::kUnsupportedMediaType, 415, ""},
      {ErrorCode::kDeadlineExceeded, api::HttpStatusHint::kRequestTimeout, 408, ""},
      {ErrorCode::kResourceExhausted, api::HttpStatusHint::kUriTooLong, 414, ""},
      {ErrorCode::kResourceExhausted, api::HttpStatusHint::kHeaderFieldsTooLarge, 431, ""},
  };
  for (const Row& row : rows) {
    SCOPED_TRACE(row.http);
    const api::Error error{row.code, "x: y", row.hint};
    const HttpErrorReply http = ToHttpReply(error, "POST");
    EXPECT_EQ(http.status, row.http);
    EXPECT_EQ(http.allow, row.allow);
    EXPECT_EQ(http.body, ErrorBody(GrpcCode(row.code), "x: y"));
    // gRPC has no such statuses: the code alone.
    EXPECT_EQ(ToGrpcStatus(error).error_code(), GrpcCode(row.code));
  }
}

// One table of names, held to google/rpc/code.proto: the canonical name of every number, and Go's
// spelling of it for the metrics' labels (the name in CamelCase, but "OK" and "Canceled").
TEST(ErrorMapping, CanonicalCodeNamesAreGoogleRpcCodes) {
  for (int code = 0; code < api::kCanonicalCodes; ++code) {
    SCOPED_TRACE(code);
    ASSERT_TRUE(google::rpc::Code_IsValid(code));
    EXPECT_EQ(api::CanonicalCodeName(code), google::rpc::Code_Name(code));
    EXPECT_EQ(GrpcCodeName(static_cast<grpc::StatusCode>(code)), google::rpc::Code_Name(code));
    std::string camel;
    bool word_start = true;
    for (char c : api::CanonicalCodeName(code)) {
      if (c == '_') {
        word_start = true;
        continue;
      }
      camel += word_start ? c : static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      word_start = false;
    }
    if (camel == "Ok") camel = "OK";
    if (camel == "Cancelled") camel = "Canceled";
    EXPECT_EQ(api::CanonicalCodeLabel(code), camel);
  }
  EXPECT_FALSE(google::rpc::Code_IsValid(api::kCanonicalCodes));
  EXPECT_EQ(api::CanonicalCodeName(api::kCanonicalCodes), "UNKNOWN");
  EXPECT_EQ(api::CanonicalCodeName(-1), "UNKNOWN");
  EXPECT_EQ(api::CanonicalCodeLabel(99), "Unknown");

  // Each API code's name and number are its gRPC code's, both ways round.
  for (ErrorCode code :
       {ErrorCode::kCancelled, ErrorCode::kInvalidArgument, ErrorCode::kDeadlineExceeded,
        ErrorCode::kNotFound, ErrorCode::kResourceExhausted, ErrorCode::kFailedPrecondition,
        ErrorCode::kUnimplemented, ErrorCode::kInternal, ErrorCode::kUnavailable,
        ErrorCode::kUnauthenticated}) {
    google::rpc::Code parsed = google::rpc::OK;
    ASSERT_TRUE(google::rpc::Code_Parse(std::string(api::ErrorCodeName(code)), &parsed))
        << api::ErrorCodeName(code);
    EXPECT_EQ(static_cast<int>(parsed), static_cast<int>(GrpcCode(code)));
    EXPECT_EQ(static_cast<int>(parsed), static_cast<int>(code));
  }
}

TEST(ErrorMapping, SplitsTheFieldPathOffTheReason) {
  auto v = SplitFieldViolation("tracks[2].sin_phi_b[17]: |value| > 1");
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->field, "tracks[2].sin_phi_b[17]");
  EXPECT_EQ(v->description, "|value| > 1");
  v = SplitFieldViolation("options.max_evaluations: 0 < value <= 10000000");
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->field, "options.max_evaluations");
  // Not a field: prose, a broken index, the JSON parser's root, no reason.
  EXPECT_FALSE(SplitFieldViolation("invalid JSON: Unexpected token near '{'"));
  EXPECT_FALSE(SplitFieldViolation("tracks[x].range_m: bad"));
  EXPECT_FALSE(SplitFieldViolation("tracks[1: bad"));
  EXPECT_FALSE(SplitFieldViolation("request: Root element must be a message."));
  EXPECT_FALSE(SplitFieldViolation("tracks"));
  EXPECT_FALSE(SplitFieldViolation(""));
}

TEST(ErrorMapping, GrpcInvalidArgumentCarriesBadRequestDetails) {
  const grpc::Status status =
      ToGrpcStatus(api::InvalidArgument("tracks[2].sin_phi_b[17]: |value| > 1"));
  google::rpc::Status details;
  ASSERT_TRUE(details.ParseFromString(status.error_details()));
  EXPECT_EQ(details.code(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_EQ(details.message(), "tracks[2].sin_phi_b[17]: |value| > 1");
  ASSERT_EQ(details.details_size(), 1);
  google::rpc::BadRequest bad_request;
  ASSERT_TRUE(details.details(0).UnpackTo(&bad_request));
  ASSERT_EQ(bad_request.field_violations_size(), 1);
  EXPECT_EQ(bad_request.field_violations(0).field(), "tracks[2].sin_phi_b[17]");
  EXPECT_EQ(bad_request.field_violations(0).description(), "|value| > 1");

  // Other codes, and messages without a field, carry no details.
  EXPECT_TRUE(ToGrpcStatus(api::InvalidArgument("invalid JSON: x")).error_details().empty());
  EXPECT_TRUE(ToGrpcStatus({ErrorCode::kInternal, "a.b: c"}).error_details().empty());
}

TEST(ErrorMapping, HttpBodyIsCodeMessageDetails) {
  google::rpc::Status parsed;
  const std::string body =
      ErrorBody(grpc::StatusCode::INVALID_ARGUMENT, "tracks[0].bogus: Cannot find field.");
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(body, &parsed).ok()) << body;
  EXPECT_EQ(parsed.code(), 3);
  EXPECT_EQ(parsed.message(), "tracks[0].bogus: Cannot find field.");
  ASSERT_EQ(parsed.details_size(), 1);
  EXPECT_NE(body.find(R"("@type":"type.googleapis.com/google.rpc.BadRequest")"), std::string::npos)
      << body;
  EXPECT_NE(body.find(R"("field":"tracks[0].bogus")"), std::string::npos) << body;

  // "details" is there even when empty, and the message is escaped.
  const std::string plain = ErrorBody(grpc::StatusCode::NOT_FOUND, "no \"route\"");
  EXPECT_EQ(plain, R"({"code":5,"message":"no \"route\"","details":[]})");
}

// --- HTTP router ---------------------------------------------------------------------------------

TEST(HttpRouter, RouteMethodContentTypeAndBodyLimitGiveTheStatus) {
  constexpr std::uint64_t kLimit = 1000;
  struct Row {
    std::string_view method, target, content_type;
    std::optional<std::uint64_t> length;
    int status;  // 0: routed
    HttpRoute route;
    std::string_view allow;
  };
  const Row rows[] = {
      {"POST", "/v1/alignment:fit", "application/json", 10, 0, HttpRoute::kFit, ""},
      {"POST", "/v1/scenarios:simulate", "application/json; charset=utf-8", 10, 0,
       HttpRoute::kSimulate, ""},
      {"POST", "/v1/alignment:fit", "Application/JSON", std::nullopt, 0, HttpRoute::kFit, ""},
      {"POST", "/v1/alignment:fit?x=1", "application/json", 10, 0, HttpRoute::kFit, ""},
      {"POST", "/v1/alignment:fit", "application/json", kLimit, 0, HttpRoute::kFit, ""},
      {"POST", "/v1/alignment:fit", "application/json", kLimit + 1, 413, HttpRoute::kFit, ""},
      {"POST", "/v1/alignment:fit", "text/plain", 10, 415, HttpRoute::kFit, ""},
      {"POST", "/v1/alignment:fit", "", 10, 415, HttpRoute::kFit, ""},
      {"POST", "/v1/alignment:fit", "application/jsonx", 10, 415, HttpRoute::kFit, ""},
      {"GET", "/v1/alignment:fit", "", std::nullopt, 405, HttpRoute::kFit, "POST"},
      {"PUT", "/v1/scenarios:simulate", "application/json", 10, 405, HttpRoute::kSimulate, "POST"},
      {"GET", "/healthz", "", std::nullopt, 0, HttpRoute::kHealthz, ""},
      {"HEAD", "/readyz", "", std::nullopt, 0, HttpRoute::kReadyz, ""},
      {"GET", "/metrics", "", std::nullopt, 0, HttpRoute::kMetrics, ""},
      {"POST", "/metrics", "application/json", 10, 405, HttpRoute::kMetrics, "GET, HEAD"},
      {"GET", "/", "", std::nullopt, 404, HttpRoute::kUnmatched, ""},
      {"POST", "/v1/alignment:fit/", "application/json", 10, 404, HttpRoute::kUnmatched, ""},
      {"GET", "/healthz/x", "", std::nullopt, 404, HttpRoute::kUnmatched, ""},
  };
  for (const Row& row : rows) {
    SCOPED_TRACE(std::string(row.method) + " " + std::string(row.target) + " [" +
                 std::string(row.content_type) + "]");
    const RouteDecision d =
        RouteRequest(row.method, row.target, row.content_type, row.length, kLimit);
    EXPECT_EQ(d.route, row.route);
    EXPECT_EQ(d.error ? ToHttpReply(*d.error, d.allow).status : 0, row.status);
    EXPECT_EQ(d.allow, row.allow);
    if (d.error) {
      EXPECT_EQ(ToHttpReply(*d.error, d.allow).allow, row.allow);
    }
  }
}

// The one table of routes: each path finds its route, and only Fit and Simulate run the API.
TEST(HttpRouter, RoutesAndPathsRoundTrip) {
  for (HttpRoute route : {HttpRoute::kFit, HttpRoute::kSimulate, HttpRoute::kHealthz,
                          HttpRoute::kReadyz, HttpRoute::kMetrics}) {
    const RouteSpec* spec = FindRoute(HttpRoutePath(route));
    ASSERT_NE(spec, nullptr) << HttpRoutePath(route);
    EXPECT_EQ(spec->route, route);
  }
  EXPECT_EQ(HttpRoutePath(HttpRoute::kUnmatched), "unmatched");
  EXPECT_EQ(FindRoute("unmatched"), nullptr);
  EXPECT_EQ(RouteApiMethod(HttpRoute::kFit), ApiMethod::kFit);
  EXPECT_EQ(RouteApiMethod(HttpRoute::kSimulate), ApiMethod::kSimulate);
  EXPECT_EQ(RouteApiMethod(HttpRoute::kMetrics), std::nullopt);
  EXPECT_EQ(ApiMethodName(ApiMethod::kSimulate), "Simulate");
}

TEST(HttpRouter, TransportErrorsHaveTheirGrpcCodes) {
  EXPECT_EQ(GrpcCode(RouteRequest("GET", "/x", "", {}, 1).error->code),
            grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(GrpcCode(RouteRequest("GET", "/v1/alignment:fit", "", {}, 1).error->code),
            grpc::StatusCode::UNIMPLEMENTED);
  EXPECT_EQ(GrpcCode(RouteRequest("POST", "/v1/alignment:fit", "text/csv", {}, 1).error->code),
            grpc::StatusCode::INVALID_ARGUMENT);
  const api::Error too_large = BodyTooLarge(64);
  EXPECT_EQ(ToHttpReply(too_large).status, 413);
  EXPECT_EQ(GrpcCode(too_large.code), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(too_large.message.find("64 bytes"), std::string::npos);
  EXPECT_EQ(ToHttpReply(BodyTimedOut()).status, 408);
  EXPECT_EQ(GrpcCode(BodyTimedOut().code), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_EQ(ToHttpReply(MalformedHttp("x")).status, 400);
  EXPECT_EQ(GrpcCode(MalformedHttp("x").code), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(ToHttpReply(ShuttingDown()).status, 503);
  EXPECT_EQ(GrpcCode(ShuttingDown().code), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(ToHttpReply(ServerBusy(2, 8)).status, 429);
  EXPECT_EQ(GrpcCode(ServerBusy(2, 8).code), grpc::StatusCode::RESOURCE_EXHAUSTED);
  // The one busy message, which both transports send.
  EXPECT_EQ(ServerBusy(2, 8).message, "server busy: 2 workers and 8 queued requests; retry later");
  EXPECT_EQ(ToGrpcStatus(ServerBusy(2, 8)).error_message(), ServerBusy(2, 8).message);
}

// --- handlers ------------------------------------------------------------------------------------

TEST(Handlers, GrpcAndJsonFitGiveTheApiLayersAnswer) {
  const v1::FitRequest request = VectorRequest("fit_noiseless.json");
  auto direct = api::Fit(request);
  ASSERT_TRUE(direct.ok()) << direct.error().message;

  CallToken token;
  CallReport report;
  auto binary = GrpcFit(ToBytes(request), token, {}, &report);
  ASSERT_TRUE(binary.ok()) << binary.error().message;
  const auto from_grpc = FromBytes<v1::FitResponse>(*binary);
  EXPECT_EQ(from_grpc.SerializeAsString(), direct->SerializeAsString());
  EXPECT_EQ(report.stages, 3);
  EXPECT_EQ(report.samples, direct->samples());
  EXPECT_EQ(report.evaluations, direct->evaluations());
  EXPECT_EQ(report.response_bytes, binary->Length());

  auto json_request = api::PrintJson(request, api::JsonStyle::kCompact);
  ASSERT_TRUE(json_request.ok());
  CallReport json_report;
  auto json = JsonFit(*json_request, token, {}, &json_report);
  ASSERT_TRUE(json.ok()) << json.error().message;
  auto from_json = api::ParseJsonAs<v1::FitResponse>(*json);
  ASSERT_TRUE(from_json.ok()) << from_json.error().message;
  // JSON prints doubles with 17 significant digits, so the round trip is exact.
  EXPECT_EQ(from_json->bias().epsilon_rad(), direct->bias().epsilon_rad());
  EXPECT_EQ(from_json->bias().tau_rad(), direct->bias().tau_rad());
  EXPECT_EQ(from_json->bias().beta_a_rad(), direct->bias().beta_a_rad());
  EXPECT_EQ(json_report.request_bytes, json_request->size());
}

TEST(Handlers, BadInputIsInvalidArgumentNamingTheField) {
  v1::FitRequest request = VectorRequest("fit_noiseless.json");
  request.mutable_tracks(2)->set_sin_phi_b(17, 1.5);
  CallToken token;
  CallReport report;
  auto binary = GrpcFit(ToBytes(request), token, {}, &report);
  ASSERT_FALSE(binary.ok());
  EXPECT_EQ(binary.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(binary.error().message.rfind("tracks[2].sin_phi_b[17]: ", 0), 0u)
      << binary.error().message;
  EXPECT_EQ(report.stages, 2);  // decoded, refused by the API layer, not encoded

  auto unknown = JsonFit(R"({"tracks": [{"rangeM": [1], "bogus": 2}]})", token, {}, &report);
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(unknown.error().message.find("bogus"), std::string::npos) << unknown.error().message;
  EXPECT_EQ(report.stages, 1);

  grpc::Slice garbage("\xff\xff\xff\xff", 4);
  auto undecodable = GrpcFit(grpc::ByteBuffer(&garbage, 1), token, {}, &report);
  ASSERT_FALSE(undecodable.ok());
  EXPECT_EQ(undecodable.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(undecodable.error().message.find("radalign.v1.FitRequest"), std::string::npos);
}

// Each worker thread keeps its last request message for the next one's capacity: nothing else of
// a call may reach the next one, after a bigger request, a refused one, an undecodable one or one
// over the size that frees the message afterwards.
TEST(Handlers, ACallLeavesNothingButCapacityToTheNext) {
  const v1::FitRequest noisy = VectorRequest("fit_noisy_raw.json");
  v1::FitRequest small = VectorRequest("fit_noiseless.json");
  small.mutable_tracks()->DeleteSubrange(2, small.tracks_size() - 2);
  v1::FitRequest with_options = noisy;
  with_options.set_include_residuals(true);
  with_options.mutable_options()->set_solver(v1::CLOSED_FORM);
  v1::FitRequest bad = noisy;
  bad.mutable_tracks(1)->set_range_m(3, -1.0);
  v1::FitRequest large = noisy;  // over 16 MiB of columns
  while (large.ByteSizeLong() < (std::size_t{17} << 20)) {
    *large.add_tracks() = noisy.tracks(large.tracks_size() % noisy.tracks_size());
  }
  grpc::Slice garbage("\xff\xff\xff\xff", 4);
  const grpc::ByteBuffer undecodable(&garbage, 1);

  const auto expect_answer = [](const v1::FitRequest& request, const grpc::ByteBuffer& bytes) {
    const auto direct = api::Fit(request);
    ASSERT_TRUE(direct.ok()) << direct.error().message;
    CallToken token;
    CallReport report;
    auto out = GrpcFit(bytes, token, {}, &report);
    ASSERT_TRUE(out.ok()) << out.error().message;
    EXPECT_EQ(FromBytes<v1::FitResponse>(*out).SerializeAsString(), direct->SerializeAsString());
    auto json = api::PrintJson(request, api::JsonStyle::kCompact);
    ASSERT_TRUE(json.ok());
    auto from_json = JsonFit(*json, token, {}, &report);
    ASSERT_TRUE(from_json.ok()) << from_json.error().message;
    auto parsed = api::ParseJsonAs<v1::FitResponse>(*from_json);
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(parsed->bias().beta_a_rad(), direct->bias().beta_a_rad());
    EXPECT_EQ(parsed->tracks_size(), direct->tracks_size());
  };
  expect_answer(with_options, ToBytes(with_options));
  expect_answer(small, ToBytes(small));
  {
    CallToken token;
    CallReport report;
    EXPECT_FALSE(GrpcFit(ToBytes(bad), token, {}, &report).ok());
    EXPECT_FALSE(GrpcFit(undecodable, token, {}, &report).ok());
  }
  expect_answer(small, ToBytes(small));
  expect_answer(large, ToBytes(large));
  expect_answer(noisy, ToBytes(noisy));
}

TEST(Handlers, RequestOverALimitIsResourceExhausted) {
  const v1::FitRequest request = VectorRequest("fit_noiseless.json");
  ComputeOptions options;
  options.limits.max_fit_samples = 10;
  CallToken token;
  CallReport report;
  auto out = GrpcFit(ToBytes(request), token, options, &report);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kResourceExhausted);
  EXPECT_EQ(ToHttpReply(out.error()).status, 429);
}

TEST(Handlers, CancelledOrExpiredTokenStopsTheCall) {
  const v1::FitRequest request = VectorRequest("fit_noiseless.json");
  CallReport report;
  CallToken cancelled;
  cancelled.Cancel();
  auto out = GrpcFit(ToBytes(request), cancelled, {}, &report);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kCancelled);

  CallToken expired(Clock::now() - std::chrono::seconds(1));
  out = GrpcFit(ToBytes(request), expired, {}, &report);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kDeadlineExceeded);
  EXPECT_EQ(ToHttpReply(out.error()).status, 504);
}

// Without the cost caps, so that what stops these is the token.
ComputeOptions Uncapped() {
  ComputeOptions options;
  options.limits.max_request_cpu_s = 0;
  return options;
}

// 100,000 runs would take minutes; the deadline must stop the Monte Carlo after the run it is in.
TEST(Handlers, DeadlineStopsALongMonteCarlo) {
  v1::SimulateRequest request;
  request.set_monte_carlo_runs(100'000);
  request.set_random_targets(4);
  CallToken token(Clock::now() + std::chrono::milliseconds(100));
  CallReport report;
  auto out = ComputeSimulate(request, token, Uncapped(), &report);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kDeadlineExceeded) << out.error().message;
  EXPECT_TRUE(token.cancelled());
}

// `compute(token)` while another thread applies `stop` to the token 50 ms after the start.
template <class Compute>
auto StoppedAfter50Ms(Compute compute, void (*stop)(CallToken&)) {
  CallToken token;
  std::thread stopper([&token, stop] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    stop(token);
  });
  auto out = compute(token);
  stopper.join();
  return out;
}

TEST(Handlers, CancelFromAnotherThreadStopsAMonteCarlo) {
  v1::SimulateRequest request;
  request.set_monte_carlo_runs(100'000);
  request.set_random_targets(4);
  CallReport report;
  auto out = StoppedAfter50Ms(
      [&](CallToken& token) { return ComputeSimulate(request, token, Uncapped(), &report); },
      [](CallToken& t) { t.Cancel(); });
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kCancelled) << out.error().message;
}

TEST(Handlers, TheDrainStopsAMonteCarloWithUnavailable) {
  v1::SimulateRequest request;
  request.set_monte_carlo_runs(100'000);
  CallReport report;
  auto out = StoppedAfter50Ms(
      [&](CallToken& token) { return ComputeSimulate(request, token, Uncapped(), &report); },
      [](CallToken& t) { t.CancelForShutdown(); });
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kUnavailable) << out.error().message;
  EXPECT_EQ(ToHttpReply(out.error()).status, 503);
}

// A Fit of about a second (Nelder-Mead walks the 30,000 samples at every evaluation), which its
// token stops within a block of samples: the drain with UNAVAILABLE, the caller with CANCELLED and
// its deadline with DEADLINE_EXCEEDED. Finished, it would have been delivered (Deliverable).
TEST(Handlers, ARunningFitIsStoppedByItsToken) {
  v1::FitRequest request = VectorRequest("fit_noisy_raw.json");
  request.mutable_options()->set_loss(v1::HUBER);
  const v1::FitRequest one = request;
  for (int copy = 0; copy < 24; ++copy) {
    for (const v1::Track& track : one.tracks()) *request.add_tracks() = track;
  }
  const auto stopped_after_50_ms = [&request](void (*stop)(CallToken&)) {
    CallReport report;
    return StoppedAfter50Ms(
        [&](CallToken& token) { return ComputeFit(request, token, Uncapped(), &report); }, stop);
  };
  auto out = stopped_after_50_ms([](CallToken& t) { t.CancelForShutdown(); });
  ASSERT_FALSE(out.ok()) << "the fit took under 50 ms; make it larger";
  EXPECT_EQ(out.error().code, ErrorCode::kUnavailable) << out.error().message;
  out = stopped_after_50_ms([](CallToken& t) { t.Cancel(); });
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kCancelled) << out.error().message;

  CallToken late(Clock::now() + std::chrono::milliseconds(50));
  CallReport report;
  out = ComputeFit(request, late, Uncapped(), &report);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kDeadlineExceeded) << out.error().message;
  EXPECT_TRUE(late.cancelled());
  // The same request runs to its end when nothing stops it.
  CallToken free;
  out = ComputeFit(request, free, Uncapped(), &report);
  ASSERT_TRUE(out.ok()) << out.error().message;
  EXPECT_EQ(out->samples(), 25u * 1200u);
}

TEST(Handlers, AdmissionCostsARequestFromItsBytesBeforeItIsDecoded) {
  v1::SimulateRequest study;
  study.set_monte_carlo_runs(1000);
  const api::RequestCost exact = api::EstimateCost(study);
  std::string json;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(study, &json).ok());
  EXPECT_EQ(AdmissionCost(ApiMethod::kSimulate, json).cpu_s, exact.cpu_s);
  EXPECT_EQ(AdmissionCost(ApiMethod::kSimulate, ToBytes(study)).cpu_s, exact.cpu_s);
  // Malformed, or over a field's own limit: nothing here; the worker names the field.
  EXPECT_EQ(AdmissionCost(ApiMethod::kSimulate, std::string("{")).cpu_s, 0.0);
  study.set_monte_carlo_runs(10'000'000);
  EXPECT_EQ(AdmissionCost(ApiMethod::kSimulate, ToBytes(study)).cpu_s, 0.0);
  // A Fit by its size: within a factor of two of its exact estimate.
  const v1::FitRequest fit = VectorRequest("fit_noisy_raw.json");
  const double fit_cpu_s = api::EstimateCost(fit).cpu_s;
  for (const double sized : {AdmissionCost(ApiMethod::kFit, ToBytes(fit)).cpu_s,
                             AdmissionCost(ApiMethod::kFit, *api::PrintJson(fit)).cpu_s}) {
    EXPECT_GT(sized, fit_cpu_s / 2);
    EXPECT_LT(sized, fit_cpu_s * 2);
  }
}

TEST(Handlers, ARequestOverACostCapIsRefusedBeforeItRuns) {
  v1::SimulateRequest request;
  request.set_monte_carlo_runs(100'000);  // about 430 s of a worker
  CallToken token;
  CallReport report;
  auto out = ComputeSimulate(request, token, {}, &report);
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.error().code, ErrorCode::kResourceExhausted);
  EXPECT_NE(out.error().message.find("--max-request-cpu-s"), std::string::npos)
      << out.error().message;
  EXPECT_EQ(report.compute_s, 0.0);  // not started
}

// --- in flight, worker pool ----------------------------------------------------------------------

TEST(InFlight, CountsTokensUntilReleasedAndCancelsAll) {
  InFlight in_flight;
  auto a = in_flight.Begin();
  auto b = in_flight.Begin();
  EXPECT_EQ(in_flight.count(), 2u);
  EXPECT_FALSE(in_flight.WaitIdle(Clock::now() + std::chrono::milliseconds(1)));
  in_flight.CancelAll();
  EXPECT_TRUE(a->cancelled());
  EXPECT_TRUE(b->cancelled());
  a.reset();
  b.reset();
  EXPECT_EQ(in_flight.count(), 0u);
  EXPECT_TRUE(in_flight.WaitIdle(Clock::now()));
}

TEST(InFlight, TheDrainAnswersOnlyDecodedCallsThatNobodyAnsweredYet) {
  InFlight in_flight;
  int answered = 0;
  auto queued = in_flight.Begin();
  queued->SetAbandon([&] { ++answered; });
  auto running = in_flight.Begin();
  running->SetAbandon([&] { ++answered; });
  running->MarkDecoded();
  auto finished = in_flight.Begin();
  finished->SetAbandon([&] { ++answered; });
  finished->MarkDecoded();
  ASSERT_TRUE(finished->ClaimAnswer());  // its worker answered
  EXPECT_EQ(in_flight.AbandonRunning(), 1);
  EXPECT_EQ(answered, 1);
  EXPECT_FALSE(running->ClaimAnswer());  // its worker's result is dropped
  EXPECT_TRUE(queued->ClaimAnswer());    // a queued call answers itself (UNAVAILABLE at once)
  EXPECT_EQ(in_flight.AbandonRunning(), 0);
}

// Holds one worker of `pool` busy on `lane` until Release() or its end; `then` runs on that worker
// once released.
class BusyWorker {
 public:
  explicit BusyWorker(WorkerPool& pool, Lane lane = Lane::kFit, std::function<void()> then = {}) {
    auto started = std::make_shared<std::promise<void>>();
    std::future<void> running = started->get_future();
    accepted_ = pool.TrySubmit(
        [started, released = released_, then = std::move(then)] {
          started->set_value();
          released.wait();
          if (then) then();
        },
        lane);
    if (accepted_) running.wait();
  }
  BusyWorker(const BusyWorker&) = delete;
  BusyWorker& operator=(const BusyWorker&) = delete;
  ~BusyWorker() { Release(); }
  bool accepted() const { return accepted_; }
  void Release() {
    if (!released_once_) release_.set_value();
    released_once_ = true;
  }

 private:
  std::promise<void> release_;
  std::shared_future<void> released_ = release_.get_future().share();
  bool accepted_ = false;
  bool released_once_ = false;
};

TEST(WorkerPool, RefusesBeyondTheQueueBoundAndRunsWhatItQueued) {
  WorkerPool pool(1, 1);
  std::atomic<int> ran{0};
  BusyWorker busy(pool, Lane::kFit, [&] { ++ran; });  // the worker is busy; the queue is empty
  ASSERT_TRUE(busy.accepted());
  EXPECT_TRUE(pool.TrySubmit([&] { ++ran; }));
  EXPECT_EQ(pool.queued(), 1u);
  EXPECT_FALSE(pool.TrySubmit([&] { ++ran; }));  // full
  busy.Release();
  pool.Shutdown();
  EXPECT_EQ(ran.load(), 2);
  EXPECT_FALSE(pool.TrySubmit([] {}));  // after shutdown
}

TEST(WorkerPool, StudiesLeaveTheReservedWorkersToFits) {
  WorkerPool pool(2, 8, 1);  // one worker kept for fits
  EXPECT_EQ(pool.study_threads(), 1);
  BusyWorker study(pool, Lane::kStudy);
  ASSERT_TRUE(study.accepted());
  std::atomic<bool> second_study_ran{false};
  ASSERT_TRUE(pool.TrySubmit([&] { second_study_ran = true; }, Lane::kStudy));
  // The second study waits for the study lane; a fit behind it runs on the reserved worker.
  std::promise<void> fit_ran;
  ASSERT_TRUE(pool.TrySubmit([&] { fit_ran.set_value(); }, Lane::kFit));
  EXPECT_EQ(fit_ran.get_future().wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_FALSE(second_study_ran.load());
  study.Release();
  pool.Shutdown();
  EXPECT_TRUE(second_study_ran.load());
}

// At twice the capacity, waiting studies filled the whole queue and half of the fits were refused
// (BENCHMARKS.md "Soak"): they may hold only their lanes' share of it.
TEST(WorkerPool, StudiesWaitInTheirShareOfTheQueueOnly) {
  WorkerPool pool(2, 8, 1);  // one study lane of two: 4 of the 8 slots
  ASSERT_EQ(pool.max_queued_studies(), 4u);
  BusyWorker study(pool, Lane::kStudy);
  ASSERT_TRUE(study.accepted());
  std::atomic<int> ran{0};
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(pool.TrySubmit([&] { ++ran; }, Lane::kStudy)) << i;
  }
  EXPECT_FALSE(pool.TrySubmit([&] { ++ran; }, Lane::kStudy));  // the studies' share is full
  std::promise<void> fit_ran;
  ASSERT_TRUE(pool.TrySubmit([&] { fit_ran.set_value(); }, Lane::kFit));
  EXPECT_EQ(fit_ran.get_future().wait_for(std::chrono::seconds(10)), std::future_status::ready);
  study.Release();
  pool.Shutdown();
  EXPECT_EQ(ran.load(), 4);
  EXPECT_EQ(WorkerPool(1, 8, 0).max_queued_studies(), 8u);  // no fit lane: all of it
  EXPECT_EQ(WorkerPool(4, 2, 3).max_queued_studies(), 1u);  // at least one
}

TEST(WorkerPool, DefaultsToTheCoresOfTheAffinityMask) {
  cpu_set_t set;
  ASSERT_EQ(sched_getaffinity(0, sizeof set, &set), 0);
  EXPECT_EQ(UsableCores(), CPU_COUNT(&set));
  EXPECT_EQ(WorkerPool(0, 1).threads(), CPU_COUNT(&set));
}

TEST(WorkerPool, ACallerThatHasGoneFreesItsQueueSlot) {
  WorkerPool pool(1, 1);
  BusyWorker busy(pool);
  ASSERT_TRUE(busy.accepted());
  std::atomic<bool> gone{false};
  std::atomic<int> ran{0};
  ASSERT_TRUE(pool.TrySubmit([&] { ++ran; }, Lane::kFit, &gone));
  EXPECT_FALSE(pool.TrySubmit([&] { ++ran; }));  // full
  gone = true;                                   // its caller hung up
  EXPECT_TRUE(pool.TrySubmit([&] { ++ran; }));
  busy.Release();
  pool.Shutdown();
  EXPECT_EQ(ran.load(), 2);  // the gone one still runs (it answers at once), and the new one
}

TEST(WorkerPool, AQueuedStudyWhoseCallerHasGoneRunsAtOnceWhenWoken) {
  WorkerPool pool(2, 8, 1);
  BusyWorker study(pool, Lane::kStudy);
  ASSERT_TRUE(study.accepted());
  std::atomic<bool> gone{false};
  std::promise<void> gone_ran;
  ASSERT_TRUE(pool.TrySubmit([&] { gone_ran.set_value(); }, Lane::kStudy, &gone));
  // The free worker has looked at it and gone back to sleep: it waits for the study lane.
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  gone = true;  // its caller hangs up; the transport tells the pool
  pool.Wake();
  EXPECT_EQ(gone_ran.get_future().wait_for(std::chrono::seconds(10)), std::future_status::ready);
  study.Release();
  pool.Shutdown();
}

TEST(WorkerPool, ShutdownGivesUpOnATaskThatOutlivesItsDeadline) {
  WorkerPool pool(1, 1);
  std::atomic<bool> finished{false};
  BusyWorker busy(pool, Lane::kFit, [&] { finished = true; });
  ASSERT_TRUE(busy.accepted());
  EXPECT_FALSE(pool.Shutdown(Clock::now() + std::chrono::milliseconds(50)));
  EXPECT_FALSE(pool.TrySubmit([] {}));  // stopping
  busy.Release();
  EXPECT_TRUE(pool.Shutdown(Clock::now() + std::chrono::seconds(30)));
  EXPECT_TRUE(finished.load());
}

TEST(GrpcTimeout, ParsesGrpcsFormatAndRefusesAnythingElse) {
  using std::chrono::nanoseconds;
  EXPECT_EQ(ParseGrpcTimeout("300m"), nanoseconds(300'000'000));
  EXPECT_EQ(ParseGrpcTimeout("5S"), nanoseconds(5'000'000'000));
  EXPECT_EQ(ParseGrpcTimeout("2M"), nanoseconds(120'000'000'000));
  EXPECT_EQ(ParseGrpcTimeout("1H"), nanoseconds(3'600'000'000'000));
  EXPECT_EQ(ParseGrpcTimeout("7u"), nanoseconds(7'000));
  EXPECT_EQ(ParseGrpcTimeout("99999999n"), nanoseconds(99'999'999));
  // Found by the HTTP fuzz harness: 8 digits of hours overflowed int64 nanoseconds (UBSan).
  EXPECT_EQ(ParseGrpcTimeout("99999999H"), kLongestGrpcTimeout);
  EXPECT_EQ(ParseGrpcTimeout("99999999M"), kLongestGrpcTimeout);
  EXPECT_EQ(ParseGrpcTimeout("876000H"), kLongestGrpcTimeout);  // exactly the century
  EXPECT_EQ(ParseGrpcTimeout("876001H"), kLongestGrpcTimeout);
  EXPECT_EQ(ParseGrpcTimeout("875999H"), kLongestGrpcTimeout - std::chrono::hours(1));
  EXPECT_EQ(ParseGrpcTimeout("99999999S"), nanoseconds(99'999'999'000'000'000));
  for (const char* bad : {"", "S", "5", "5s", "-5S", "5.0S", "123456789S", " 5S", "5S "}) {
    EXPECT_EQ(ParseGrpcTimeout(bad), std::nullopt) << bad;
  }
}

TEST(Admission, ChargesTheEstimatesInFlightAndKeepsAShareForFits) {
  Admission admission({.cpu_s = 10, .memory_bytes = 1000, .study_share = 0.5, .workers = 2});
  Admission::Refusal refusal;
  auto first = admission.TryAdmit({.cpu_s = 4, .working_bytes = 100}, true, &refusal);
  ASSERT_NE(first, nullptr);
  // A second study would pass the studies' half of the budget: refused, with a retry hint.
  EXPECT_EQ(admission.TryAdmit({.cpu_s = 2, .working_bytes = 100}, true, &refusal), nullptr);
  EXPECT_EQ(refusal.error.code, api::ErrorCode::kResourceExhausted);
  EXPECT_NE(refusal.error.message.find("--budget-cpu-s"), std::string::npos)
      << refusal.error.message;
  EXPECT_GE(refusal.retry_after_ms, 1000);
  // A fit still has the rest.
  auto fit = admission.TryAdmit({.cpu_s = 5, .working_bytes = 100}, false, &refusal);
  ASSERT_NE(fit, nullptr);
  EXPECT_EQ(admission.TryAdmit({.cpu_s = 0.1, .working_bytes = 900}, false, &refusal), nullptr);
  EXPECT_NE(refusal.error.message.find("--budget-memory-bytes"), std::string::npos);
  first.reset();
  fit.reset();
  EXPECT_EQ(admission.cpu_s_in_flight(), 0.0);
  // Alone, a study larger than the whole budget runs (the per-request caps bound it), and fits
  // still have their share beside it.
  auto large = admission.TryAdmit({.cpu_s = 50, .working_bytes = 5000}, true, &refusal);
  ASSERT_NE(large, nullptr);
  EXPECT_EQ(admission.TryAdmit({.cpu_s = 1, .working_bytes = 1}, true, &refusal), nullptr);
  EXPECT_NE(admission.TryAdmit({.cpu_s = 4, .working_bytes = 400}, false, &refusal), nullptr)
      << refusal.error.message;
}

// --- settings ------------------------------------------------------------------------------------

using testing::Parse;

TEST(Options, DefaultsEnvironmentAndFlags) {
  auto parsed = Parse({});
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(parsed->options.grpc_listen, "127.0.0.1:50051");
  EXPECT_EQ(parsed->options.http_listen, "127.0.0.1:8080");
  EXPECT_EQ(parsed->options.max_message_bytes, 64u << 20);

  parsed = Parse({"--http-listen=127.0.0.1:0", "--workers", "3"},
                 {{"RADALIGN_HTTP_LISTEN", "127.0.0.1:9"},
                  {"RADALIGN_GRPC_LISTEN", "[::1]:0"},
                  {"RADALIGN_DRAIN_TIMEOUT_S", "2.5"},
                  {"RADALIGN_LOG_REQUESTS", "false"},
                  {"RADALIGN_SCHEDULING", "batch"},
                  {"RADALIGN_MAX_REQUEST_CPU_S", "0"},
                  {"RADALIGN_BUDGET_MEMORY_BYTES", "1048576"},
                  {"RADALIGN_FIT_WORKERS", "2"}});
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  EXPECT_EQ(parsed->options.http_listen, "127.0.0.1:0");  // the flag wins
  EXPECT_EQ(parsed->options.grpc_listen, "[::1]:0");
  EXPECT_EQ(parsed->options.workers, 3);
  EXPECT_EQ(parsed->options.drain_timeout_s, 2.5);
  EXPECT_FALSE(parsed->options.log_requests);
  EXPECT_TRUE(parsed->options.batch_scheduling);
  EXPECT_EQ(parsed->options.max_request_cpu_s, 0.0);
  EXPECT_EQ(parsed->options.budget_memory_bytes, 1u << 20);
  EXPECT_EQ(parsed->options.fit_workers, 2);
  // A request/response server runs with the node's ordinary policy unless told otherwise.
  EXPECT_FALSE(Parse({})->options.batch_scheduling);
  // The request caps and budgets an operator would keep (README "Overload").
  const ServerOptions defaults = Parse({})->options;
  EXPECT_EQ(defaults.max_request_cpu_s, 30.0);
  EXPECT_EQ(defaults.max_request_memory_bytes, 512u << 20);
  EXPECT_EQ(defaults.max_response_bytes, 64u << 20);
  EXPECT_EQ(defaults.budget_cpu_s, 120.0);
  EXPECT_EQ(defaults.budget_memory_bytes, 768u << 20);
  EXPECT_EQ(defaults.fit_workers, -1);

  EXPECT_EQ(Parse({"--help"})->action, ParsedCommandLine::Action::kHelp);
}

TEST(Options, BadValuesNameTheFlagOrVariable) {
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{"--workers", "-1"}, "--workers: "},
      {{"--workers"}, "--workers: missing value"},
      {{"--grpc-listen", "localhost"}, "--grpc-listen: "},
      {{"--http-listen", "127.0.0.1:70000"}, "--http-listen: "},
      {{"--max-message-bytes", "12"}, "--max-message-bytes: "},
      {{"--drain-timeout-s", "nan"}, "--drain-timeout-s: "},
      {{"--log-requests", "yes"}, "--log-requests: "},
      {{"--scheduling", "fifo"}, "--scheduling: 'fifo' is not batch or normal"},
      {{"--max-request-cpu-s", "-1"}, "--max-request-cpu-s: "},
      {{"--max-response-bytes", "1k"}, "--max-response-bytes: "},
      {{"--budget-cpu-s", "inf"}, "--budget-cpu-s: "},
      {{"--fit-workers", "-2"}, "--fit-workers: "},
      {{"--bogus"}, "--bogus: unknown option"},
  };
  for (const auto& [args, prefix] : cases) {
    auto parsed = Parse(args);
    ASSERT_FALSE(parsed.ok()) << prefix;
    EXPECT_EQ(parsed.error().message.rfind(prefix, 0), 0u) << parsed.error().message;
  }
  auto env = Parse({}, {{"RADALIGN_MAX_QUEUED", "0"}});
  ASSERT_FALSE(env.ok());
  EXPECT_EQ(env.error().message.rfind("RADALIGN_MAX_QUEUED: ", 0), 0u) << env.error().message;
}

TEST(Options, HelpListsEveryFlagAndVariable) {
  const std::string usage = Usage();
  for (const char* name : {"--grpc-listen",
                           "RADALIGN_GRPC_LISTEN",
                           "--http-listen",
                           "RADALIGN_HTTP_LISTEN",
                           "--workers",
                           "--max-queued",
                           "--max-message-bytes",
                           "--drain-timeout-s",
                           "--header-timeout-s",
                           "--read-timeout-s",
                           "--http-threads",
                           "--simulate-threads",
                           "--log-requests",
                           "RADALIGN_LOG_REQUESTS",
                           "--scheduling",
                           "RADALIGN_SCHEDULING",
                           "--max-request-cpu-s",
                           "--max-request-memory-bytes",
                           "--max-response-bytes",
                           "--budget-cpu-s",
                           "--budget-memory-bytes",
                           "--fit-workers",
                           "RADALIGN_FIT_WORKERS"}) {
    EXPECT_NE(usage.find(name), std::string::npos) << name;
  }
}

TEST(Options, HostPort) {
  auto split = SplitHostPort("[::1]:50051", "x");
  ASSERT_TRUE(split.ok());
  EXPECT_EQ(split->host, "::1");
  EXPECT_EQ(split->port, "50051");
  EXPECT_EQ(JoinHostPort("::1", 7), "[::1]:7");
  EXPECT_EQ(JoinHostPort("127.0.0.1", 7), "127.0.0.1:7");
  EXPECT_FALSE(SplitHostPort("::1:5", "x").ok());
  EXPECT_FALSE(SplitHostPort(":5", "x").ok());
}

// --- metrics -------------------------------------------------------------------------------------

TEST(Metrics, LabelSetsExistAtStartAndCountWhatHappened) {
  Metrics metrics;
  std::string text = metrics.Serialize();
  // go-grpc-prometheus's families, every code resolved before the first call.
  EXPECT_NE(
      text.find(
          R"(grpc_server_handled_total{grpc_code="DeadlineExceeded",grpc_method="Simulate",grpc_service="radalign.v1.AlignmentService",grpc_type="unary"} 0)"),
      std::string::npos);
  EXPECT_NE(
      text.find(R"(http_requests_total{code="200",method="POST",route="/v1/alignment:fit"} 0)"),
      std::string::npos);
  EXPECT_NE(text.find(R"(radalign_request_stage_seconds_count{stage="decode",transport="http"} 0)"),
            std::string::npos);

  metrics.GrpcStarted(ApiMethod::kFit);
  metrics.GrpcHandled(ApiMethod::kFit, grpc::StatusCode::INVALID_ARGUMENT, 0.002, false);
  metrics.HttpHandled(HttpMethod::kPut, HttpRoute::kHealthz, 405, 0.001);  // not foreseen
  CallReport report;
  report.stages = 3;
  report.samples = 1200;
  report.evaluations = 150;
  metrics.Record(Transport::kGrpc, ApiMethod::kFit, report, true);
  text = metrics.Serialize();
  EXPECT_NE(
      text.find(
          R"(grpc_server_started_total{grpc_method="Fit",grpc_service="radalign.v1.AlignmentService",grpc_type="unary"} 1)"),
      std::string::npos);
  EXPECT_NE(
      text.find(
          R"(grpc_server_handled_total{grpc_code="InvalidArgument",grpc_method="Fit",grpc_service="radalign.v1.AlignmentService",grpc_type="unary"} 1)"),
      std::string::npos);
  EXPECT_NE(text.find(R"(http_requests_total{code="405",method="PUT",route="/healthz"} 1)"),
            std::string::npos);
  EXPECT_NE(text.find("radalign_fit_samples_sum 1200"), std::string::npos);
  EXPECT_NE(text.find("radalign_fit_evaluations_sum 150"), std::string::npos);
  EXPECT_NE(text.find(R"(radalign_request_stage_seconds_count{stage="encode",transport="grpc"} 1)"),
            std::string::npos);
}

}  // namespace
}  // namespace radalign::service
