// Errors cross the core boundary as values. A Status carries a code and one human-readable line;
// when a sample breaks a precondition it carries where, as data (SampleLocation), and a plain
// message without a path: the API layer names the field in its own schema.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <utility>

namespace radalign::core {

enum class StatusCode {
  kOk,
  kInvalidArgument,     // the input is malformed or outside the model's domain
  kFailedPrecondition,  // well-formed input that cannot be fitted (too few samples, degenerate
                        // geometry)
  kCancelled,           // stopped on request (Monte Carlo, FitOptions::stop_requested)
  kInternal,            // a numerical failure inside a solver
};

// The value of a track that broke a precondition. kLengths: the track's columns (or its stamps)
// have different lengths.
enum class SampleField { kLengths, kTime, kRange, kSinPhiB, kSinPhiH, kRefNorth, kRefUp, kRefEast };
enum class SampleFault {
  kLengthMismatch,  // kLengths
  kNonFinite,       // NaN or infinite
  kNotPositive,     // range <= 0
  kOutsideDomain,   // sin_phi_b^2 + sin_phi_h^2 > 1 (reported on kSinPhiH)
  kNotIncreasing,   // a stamp not after the previous one (the time bias is in play)
  kTooFewStamps,    // the time bias needs >= 3 stamped samples per track
};
struct SampleLocation {
  std::size_t track = 0;
  std::optional<std::size_t> sample;  // none: the whole track (kLengths, kTooFewStamps)
  SampleField field = SampleField::kLengths;
  SampleFault fault = SampleFault::kNonFinite;
  bool operator==(const SampleLocation&) const = default;
};

class Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return {}; }
  static Status InvalidArgument(std::string m) {
    return {StatusCode::kInvalidArgument, std::move(m)};
  }
  static Status FailedPrecondition(std::string m) {
    return {StatusCode::kFailedPrecondition, std::move(m)};
  }
  static Status Cancelled(std::string m) { return {StatusCode::kCancelled, std::move(m)}; }
  static Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
  // kInvalidArgument for one sample (or track) of the input.
  static Status InvalidSample(const SampleLocation& where, std::string m) {
    Status s(StatusCode::kInvalidArgument, std::move(m));
    s.location_ = where;
    return s;
  }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  const std::optional<SampleLocation>& location() const { return location_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
  std::optional<SampleLocation> location_;
};

// A value or the reason there is none.
template <class T>
class StatusOr {
 public:
  StatusOr(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design, as absl::StatusOr
  StatusOr(Status status) : status_(std::move(status)) {}  // NOLINT

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  const T& value() const& { return *value_; }
  T& value() & { return *value_; }
  T&& value() && { return std::move(*value_); }
  const T* operator->() const { return &*value_; }
  T* operator->() { return &*value_; }
  const T& operator*() const { return *value_; }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace radalign::core
