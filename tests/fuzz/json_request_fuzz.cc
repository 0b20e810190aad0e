// libFuzzer harness, the JSON door: text -> FitRequest and SimulateRequest (api::ParseJson) ->
// validation -> Fit and Simulate, held to request_oracle.h.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "request_oracle.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace radalign;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  if (auto fit = api::ParseJsonAs<v1::FitRequest>(text); fit.ok()) fuzz::CheckFit(*fit);
  if (auto sim = api::ParseJsonAs<v1::SimulateRequest>(text); sim.ok()) fuzz::CheckSimulate(*sim);
  return 0;
}
