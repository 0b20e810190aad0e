// What the JSON codec's tests share: the two parsers side by side (api::ParseJson and protobuf's
// JsonStringToMessage, the reference), random messages of every type the codec handles, protobuf's
// printer in each of its styles, and documents cut from the shared vectors.
#pragma once

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <string_view>
#include <vector>

namespace radalign::api::json_test {

// The outcome of one parser on one document.
struct Outcome {
  bool ok = false;
  std::string error;
  std::unique_ptr<google::protobuf::Message> message;
};

// api::ParseJson; a refusal must be kInvalidArgument with a one-line message.
Outcome Fast(const google::protobuf::Message& prototype, std::string_view json);
// protobuf 3.21's parser, unknown fields refused.
Outcome Protobuf(const google::protobuf::Message& prototype, std::string_view json);

// Field by field, NaN equal to NaN, doubles exactly.
::testing::AssertionResult SameMessage(const google::protobuf::Message& got,
                                       const google::protobuf::Message& want);
// Both accept with equal messages, or both refuse.
::testing::AssertionResult Agree(const google::protobuf::Message& prototype, std::string_view json);

std::string ReadFile(const std::string& path);

// The raw JSON text of every object at `path` ("a/b" or "a/*/b" over an array) in `file`.
std::vector<std::string> RawObjects(const std::string& file, const std::vector<std::string>& path);

// Random messages of every type, with every kind of field the codec handles.
class RandomMessages {
 public:
  explicit RandomMessages(std::uint64_t seed) : rng_(seed) {}
  // No -0.0: both parsers read the "-0" that protobuf prints for it as +0.
  void set_no_negative_zero(bool no) { no_negative_zero_ = no; }

  void Fill(google::protobuf::Message* message, int depth);
  double Double();
  std::int64_t Int(std::int64_t lo, std::int64_t hi) {
    return std::uniform_int_distribution<std::int64_t>(lo, hi)(rng_);
  }
  std::uint64_t Bits() { return rng_(); }
  std::mt19937_64& rng() { return rng_; }

 private:
  double Uniform() { return std::uniform_real_distribution<double>(0.0, 1.0)(rng_); }
  template <class T>
  T Integer();
  std::string Text();
  int EnumNumber(const google::protobuf::FieldDescriptor* field);
  void FillSingular(google::protobuf::Message* m, const google::protobuf::FieldDescriptor* f,
                    int depth);
  void AddElement(google::protobuf::Message* m, const google::protobuf::FieldDescriptor* f,
                  int depth);

  std::mt19937_64 rng_;
  bool no_negative_zero_ = false;
};

// protobuf's printer in each of its styles.
std::vector<std::string> Printed(const google::protobuf::Message& message);

// Every message type of alignment.proto, and the test schema's AllTypes.
std::vector<const google::protobuf::Message*> EveryMessageType();

// A FitRequest of `tracks` x `samples`, printed by protobuf.
std::string LargeFitRequest(int tracks, int samples, std::uint64_t seed);

}  // namespace radalign::api::json_test
