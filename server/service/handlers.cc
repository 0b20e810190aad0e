#include "service/handlers.h"

#include <grpcpp/impl/codegen/proto_utils.h>
#include <grpcpp/support/proto_buffer_reader.h>
#include <malloc.h>

#include <utility>

#include "api/json/json.h"
#include "api/wire_check.h"

namespace radalign::service {
namespace {

template <class Request>
std::optional<api::Error> DecodeBinary(const grpc::ByteBuffer& bytes, Request* message) {
  // gRPC starts a unary handler without a message when the call is reset during its upload: the
  // caller has gone, the request is not malformed.
  if (!bytes.Valid()) {
    return api::Error{api::ErrorCode::kCancelled, "request cancelled before its message arrived"};
  }
  const auto scan = [&bytes](api::WireScan what) -> std::optional<api::Error> {
    grpc::ByteBuffer copy(bytes);  // the reader consumes its buffer; slices are shared, not copied
    grpc::ProtoBufferReader reader(&copy);
    if (!reader.status().ok()) return std::nullopt;
    return api::CheckWire(reader, bytes.Length(), *Request::descriptor(), what);
  };
  grpc::ByteBuffer copy(bytes);
  grpc::ProtoBufferReader reader(&copy);
  if (reader.status().ok() && message->ParseFromZeroCopyStream(&reader)) {
    // Protobuf keeps the low 32 bits of a wider varint without a word; the scan refuses one.
    return scan(api::WireScan::kWideVarints);
  }
  // Protobuf says only that it failed; the scan finds where and why (it finds every fault that
  // protobuf refuses: wire_check_test; the message below is for a reader that failed).
  if (auto fault = scan(api::WireScan::kEveryFault)) return fault;
  return api::InvalidArgument("request: not a valid " + message->GetTypeName() +
                              " in binary protobuf");
}

api::Result<grpc::ByteBuffer> EncodeBinary(const google::protobuf::Message& message) {
  grpc::ByteBuffer bytes;
  bool own_buffer = false;
  const grpc::Status status =
      grpc::SerializationTraits<google::protobuf::Message>::Serialize(message, &bytes, &own_buffer);
  if (!status.ok()) return api::Error{api::ErrorCode::kInternal, "encoding the response failed"};
  return bytes;
}

// A request of up to this size leaves its message to the worker thread's next request of its
// type: decoding then fills columns that already have their capacity, instead of growing each from
// empty (for 100,000 samples, 5.6 MB copied about twice over and their pages touched anew). A
// larger one's message is freed after the call, so a thread keeps at most about this much.
constexpr std::size_t kReusedRequestMax_bytes = std::size_t{16} << 20;

// After a request estimated to hold more than this, the freed memory is handed back to the
// kernel (malloc_trim): main() has glibc keep up to 256 MiB of free heap, which spares ordinary
// requests the page faults of their buffers, but after one large study it would stay resident.
constexpr std::int64_t kTrimAfter_bytes = std::int64_t{64} << 20;

struct TrimIfLarge {
  const CallReport& report;
  ~TrimIfLarge() { HandBackMemoryAfter(report); }
};

// Bytes of one sample (seven doubles) in a FitRequest: packed binary, and proto3 JSON as clients
// usually print it (about 12 digits a number).
constexpr double kBinaryBytesPerSample = 7 * 8;
constexpr double kJsonBytesPerSample = 7 * 15;

// An invalid request costs nothing here: the worker refuses it, naming the field (a limit of
// api::Limits before the cost caps).
api::RequestCost SimulateCost(const v1::SimulateRequest& request) {
  if (api::ValidateSimulateRequest(request)) return {};
  return api::EstimateCost(request);
}

api::RequestCost FitCostFromBytes(std::size_t bytes, double bytes_per_sample) {
  return api::EstimateFitCost(static_cast<double>(bytes) / bytes_per_sample, v1::FitOptions(),
                              false);
}

// The thread's message of this type; every decode clears it first, so nothing of one request
// reaches the next but the capacity.
template <class Request>
Request& ThreadRequest() {
  thread_local Request request;
  return request;
}

// decode -> compute -> encode, each stage timed.
template <class Request, class Out, class Bytes, class Decode, class Compute, class Encode>
api::Result<Out> Pipeline(const Bytes& input, Decode decode, Compute compute, Encode encode,
                          CallToken& token, const ComputeOptions& options, CallReport* report) {
  // A request can wait long in the queue; one whose caller left meanwhile is not decoded, which
  // for a large JSON body is most of its cost.
  if (token.CheckDeadline()) return Stopped(token);
  auto start = Clock::now();
  const TrimIfLarge trim{*report};  // after the message below is released
  Request& request = ThreadRequest<Request>();
  struct Release {
    Request& request;
    bool large;
    ~Release() {
      if (large) Request().Swap(&request);
    }
  } release{request, report->request_bytes > kReusedRequestMax_bytes};
  auto error = decode(input, &request);
  report->decode_s = SecondsSince(start);
  report->stages = 1;
  if (error) return *std::move(error);
  token.MarkDecoded();

  auto response = compute(request, token, options, report);
  report->stages = 2;
  if (!response.ok()) return response.error();

  start = Clock::now();
  auto encoded = encode(*response);
  report->encode_s = SecondsSince(start);
  report->stages = 3;
  return encoded;
}

template <class Request>
std::optional<api::Error> DecodeJson(const std::string& json, Request* message) {
  return api::ParseJsonInPlace(json, message);
}

api::Result<std::string> EncodeJson(const google::protobuf::Message& message) {
  return api::PrintJson(message, api::JsonStyle::kCompact);
}

}  // namespace

api::RequestCost AdmissionCost(ApiMethod method, const grpc::ByteBuffer& request) {
  const std::size_t bytes = request.Length();
  if (method == ApiMethod::kFit) return FitCostFromBytes(bytes, kBinaryBytesPerSample);
  v1::SimulateRequest simulate;
  if (bytes > kDecodedForAdmissionMax_bytes || DecodeBinary(request, &simulate)) return {};
  return SimulateCost(simulate);
}

api::RequestCost AdmissionCost(ApiMethod method, const std::string& json) {
  if (method == ApiMethod::kFit) {
    api::RequestCost cost = FitCostFromBytes(json.size(), kJsonBytesPerSample);
    // A body over the size that a worker's own parser takes gets a parser of its own: its
    // buffers (the padded copy and the index) are about twice the body.
    if (json.size() > api::kJsonThreadParserMax_bytes) {
      cost.working_bytes += 2 * static_cast<std::int64_t>(json.size());
    }
    return cost;
  }
  if (json.size() > kDecodedForAdmissionMax_bytes) return {};
  auto simulate = api::ParseJsonAs<v1::SimulateRequest>(json);
  if (!simulate.ok()) return {};
  return SimulateCost(*simulate);
}

void HandBackMemoryAfter(const CallReport& report) {
  const auto bytes = static_cast<std::int64_t>(report.request_bytes + report.response_bytes);
  if (report.cost.working_bytes + bytes > kTrimAfter_bytes) {
    malloc_trim(0);
  }
}

api::Result<grpc::ByteBuffer> GrpcFit(const grpc::ByteBuffer& request, CallToken& token,
                                      const ComputeOptions& options, CallReport* report) {
  report->request_bytes = request.Length();
  auto out = Pipeline<v1::FitRequest, grpc::ByteBuffer>(
      request, DecodeBinary<v1::FitRequest>, ComputeFit, EncodeBinary, token, options, report);
  if (out.ok()) report->response_bytes = out->Length();
  return out;
}

api::Result<grpc::ByteBuffer> GrpcSimulate(const grpc::ByteBuffer& request, CallToken& token,
                                           const ComputeOptions& options, CallReport* report) {
  report->request_bytes = request.Length();
  auto out = Pipeline<v1::SimulateRequest, grpc::ByteBuffer>(
      request, DecodeBinary<v1::SimulateRequest>, ComputeSimulate, EncodeBinary, token, options,
      report);
  if (out.ok()) report->response_bytes = out->Length();
  return out;
}

api::Result<std::string> JsonFit(const std::string& request, CallToken& token,
                                 const ComputeOptions& options, CallReport* report) {
  report->request_bytes = request.size();
  auto out = Pipeline<v1::FitRequest, std::string>(request, DecodeJson<v1::FitRequest>, ComputeFit,
                                                   EncodeJson, token, options, report);
  if (out.ok()) report->response_bytes = out->size();
  return out;
}

api::Result<std::string> JsonSimulate(const std::string& request, CallToken& token,
                                      const ComputeOptions& options, CallReport* report) {
  report->request_bytes = request.size();
  auto out = Pipeline<v1::SimulateRequest, std::string>(request, DecodeJson<v1::SimulateRequest>,
                                                        ComputeSimulate, EncodeJson, token, options,
                                                        report);
  if (out.ok()) report->response_bytes = out->size();
  return out;
}

api::Result<std::string> JsonCall(ApiMethod method, const std::string& request, CallToken& token,
                                  const ComputeOptions& options, CallReport* report) {
  if (method == ApiMethod::kFit) return JsonFit(request, token, options, report);
  return JsonSimulate(request, token, options, report);
}

}  // namespace radalign::service
