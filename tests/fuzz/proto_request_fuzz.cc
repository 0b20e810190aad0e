// libFuzzer harness, the gRPC door: binary protobuf -> FitRequest and SimulateRequest -> the wire
// check and validation -> Fit and Simulate, held to request_oracle.h. The wire check must find a
// fault in every input that protobuf refuses, and none in one it parses; what it refuses, the
// server answers without a fit. A message with unknown fields (refused by validation) is also
// fitted without them, so that random bytes still reach the fit.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "api/wire_check.h"
#include "request_oracle.h"

namespace {

using namespace radalign;

template <class Message, class Check>
void CheckBinary(std::string_view bytes, Check check) {
  Message message;
  const bool parsed = message.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()));
  const auto fault = api::CheckWire(bytes, *Message::descriptor(), api::WireScan::kEveryFault);
  if (!parsed) {
    if (!fault) fuzz::Breach("wire check", "protobuf refused bytes the every-fault scan passes");
    return;
  }
  if (fault && fault->message.find("invalid binary protobuf") != std::string::npos) {
    fuzz::Breach("wire check", "a fault in bytes protobuf parsed: " + fault->message);
  }
  if (api::CheckWire(bytes, *Message::descriptor(), api::WireScan::kWideVarints)) return;
  check(message);
  Message known = message;
  known.DiscardUnknownFields();
  if (known.ByteSizeLong() != message.ByteSizeLong()) check(known);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  CheckBinary<v1::FitRequest>(bytes, [](const v1::FitRequest& r) { fuzz::CheckFit(r); });
  CheckBinary<v1::SimulateRequest>(bytes,
                                   [](const v1::SimulateRequest& r) { fuzz::CheckSimulate(r); });
  return 0;
}
