// Deterministic random streams. A Monte Carlo run i draws from the stream derived from (seed, i),
// so a result does not depend on how runs are spread over threads. Normals come from our own
// Box-Muller transform (std::normal_distribution is implementation-defined), on the standard's
// mt19937_64.
#pragma once

#include <cstdint>
#include <random>

namespace radalign::core {

// splitmix64 finaliser: decorrelates nearby seeds.
std::uint64_t MixSeed(std::uint64_t x);
std::uint64_t StreamSeed(std::uint64_t seed, std::uint64_t stream);

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(MixSeed(seed)) {}
  double Uniform();                      // [0, 1)
  double Uniform(double lo, double hi);  // [lo, hi)
  double Normal();                       // N(0, 1)

 private:
  std::mt19937_64 engine_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace radalign::core
