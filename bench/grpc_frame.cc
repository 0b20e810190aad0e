// radalign_bench_grpc_frame IN.json OUT.grpc
//
// Writes the FitRequest of IN.json (proto3 JSON) as one gRPC length-prefixed message: a compressed
// flag 0, the 4-byte big-endian length, then the serialized message. That is the request body of a
// unary call, which `h2load -d OUT.grpc` sends as is (bench/load.py). Parsed with the API layer's
// JSON parser, so a file that the server would refuse is refused here with the same message.
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>
#include <string>

#include "api/json/json.h"
#include "radalign/v1/alignment.pb.h"

namespace {

int Fail(const std::string& message) {
  std::fprintf(stderr, "radalign_bench_grpc_frame: %s\n", message.c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: radalign_bench_grpc_frame IN.json OUT.grpc\n");
    return 2;
  }
  std::ifstream in(argv[1], std::ios::binary);
  if (!in) return Fail(std::string(argv[1]) + ": cannot open");
  const std::string json((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());

  auto request = radalign::api::ParseJsonAs<radalign::v1::FitRequest>(json);
  if (!request.ok()) return Fail(std::string(argv[1]) + ": " + request.error().message);
  std::string payload;
  if (!request->SerializeToString(&payload)) return Fail("cannot serialize the request");
  if (payload.size() > std::numeric_limits<std::uint32_t>::max()) return Fail("over 4 GiB");

  const auto size = static_cast<std::uint32_t>(payload.size());
  const char header[5] = {0,  // not compressed
                          static_cast<char>(size >> 24), static_cast<char>(size >> 16),
                          static_cast<char>(size >> 8), static_cast<char>(size)};
  std::ofstream out(argv[2], std::ios::binary | std::ios::trunc);
  out.write(header, sizeof header);
  out.write(payload.data(), static_cast<std::streamsize>(payload.size()));
  out.close();
  if (!out) return Fail(std::string(argv[2]) + ": cannot write");
  std::printf("%s: %u bytes of FitRequest, %zu bytes framed\n", argv[2], size, payload.size() + 5);
  return 0;
}
