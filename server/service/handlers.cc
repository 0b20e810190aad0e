#include "service/handlers.h"

#include <grpcpp/impl/codegen/proto_utils.h>
#include <grpcpp/support/proto_buffer_reader.h>

#include <utility>

#include "api/json/json.h"

namespace radalign::service {
namespace {

template <class Request>
std::optional<api::Error> DecodeBinary(const grpc::ByteBuffer& bytes, Request* message) {
  // gRPC starts a unary handler without a message when the call is reset during its upload: the
  // caller has gone, the request is not malformed.
  if (!bytes.Valid()) {
    return api::Error{api::ErrorCode::kCancelled, "request cancelled before its message arrived"};
  }
  grpc::ByteBuffer copy(bytes);  // the reader consumes its buffer; slices are shared, not copied
  grpc::ProtoBufferReader reader(&copy);
  if (!reader.status().ok() || !message->ParseFromZeroCopyStream(&reader)) {
    return api::InvalidArgument("request: not a valid " + message->GetTypeName() +
                                " in binary protobuf");
  }
  return std::nullopt;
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
