// libFuzzer harness, the gRPC door: binary protobuf -> FitRequest and SimulateRequest -> validation
// -> Fit and Simulate, held to request_oracle.h.
#include <cstddef>
#include <cstdint>

#include "request_oracle.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace radalign;
  const int n = static_cast<int>(size);
  if (v1::FitRequest fit; fit.ParseFromArray(data, n)) fuzz::CheckFit(fit);
  if (v1::SimulateRequest sim; sim.ParseFromArray(data, n)) fuzz::CheckSimulate(sim);
  return 0;
}
