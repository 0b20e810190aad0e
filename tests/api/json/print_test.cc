// api::PrintJson (api/json/json_print.cc) against protobuf's printer: the same bytes, and
// parse(print(m)) == m with both parsers.
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <string>

#include "api/alignment_api.h"
#include "api/json/json.h"
#include "common/vectors.h"
#include "json_test_support.h"
#include "json_test_types.pb.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api {
namespace {

using google::protobuf::Message;
using json_test::EveryMessageType;
using json_test::Fast;
using json_test::Outcome;
using json_test::Protobuf;
using json_test::RandomMessages;
using json_test::RawObjects;
using json_test::ReadFile;
using json_test::SameMessage;

const Message& kFit = v1::FitRequest::default_instance();

std::string ProtobufPrinted(const Message& message, JsonStyle style) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = style == JsonStyle::kPretty;
  std::string json;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(message, &json, options).ok());
  return json;
}

::testing::AssertionResult PrintsAsProtobuf(const Message& message) {
  for (const JsonStyle style : {JsonStyle::kCompact, JsonStyle::kPretty}) {
    const auto printed = PrintJson(message, style);
    if (!printed.ok()) return ::testing::AssertionFailure() << printed.error().message;
    const std::string want = ProtobufPrinted(message, style);
    if (*printed != want) {
      std::size_t at = 0;
      while (at < want.size() && at < printed->size() && want[at] == (*printed)[at]) ++at;
      const std::size_t from = at < 60 ? 0 : at - 60;
      return ::testing::AssertionFailure()
             << "differs at byte " << at << "\n  PrintJson: ..." << printed->substr(from, 120)
             << "\n  protobuf:  ..." << want.substr(from, 120);
    }
  }
  return ::testing::AssertionSuccess();
}

TEST(FastJsonPrint, EveryMessageTypePrintsAsProtobuf) {
  RandomMessages random(4242);
  for (const Message* prototype : EveryMessageType()) {
    SCOPED_TRACE(prototype->GetTypeName());
    for (int trial = 0; trial < 60; ++trial) {
      std::unique_ptr<Message> message(prototype->New());
      random.Fill(message.get(), 0);
      ASSERT_TRUE(PrintsAsProtobuf(*message));
    }
  }
}

TEST(FastJsonPrint, RoundTripsWithBothParsers) {
  RandomMessages random(99);
  random.set_no_negative_zero(true);
  for (const Message* prototype : EveryMessageType()) {
    SCOPED_TRACE(prototype->GetTypeName());
    for (int trial = 0; trial < 30; ++trial) {
      std::unique_ptr<Message> message(prototype->New());
      random.Fill(message.get(), 0);
      for (const JsonStyle style : {JsonStyle::kCompact, JsonStyle::kPretty}) {
        const auto printed = PrintJson(*message, style);
        ASSERT_TRUE(printed.ok()) << printed.error().message;
        const Outcome fast = Fast(*prototype, *printed);
        ASSERT_TRUE(fast.ok) << fast.error;
        EXPECT_TRUE(SameMessage(*fast.message, *message));
        const Outcome reference = Protobuf(*prototype, *printed);
        ASSERT_TRUE(reference.ok) << reference.error;
        EXPECT_TRUE(SameMessage(*reference.message, *message));
      }
    }
  }
}

TEST(FastJsonPrint, ApiResponsesPrintAsProtobuf) {
  const std::string text = ReadFile(testing::VectorPath("fit_noisy_raw.json"));
  auto request = ParseJsonAs<v1::FitRequest>(RawObjects(text, {"request"}).at(0));
  ASSERT_TRUE(request.ok()) << request.error().message;
  EXPECT_TRUE(PrintsAsProtobuf(*request));
  request.value().set_include_residuals(true);
  const auto fit = Fit(*request);
  ASSERT_TRUE(fit.ok()) << fit.error().message;
  EXPECT_GT(fit->tracks(0).residual_north_m_size(), 0);
  EXPECT_TRUE(PrintsAsProtobuf(*fit));
  v1::SimulateRequest scenario = PaperScenario(3);
  EXPECT_TRUE(PrintsAsProtobuf(scenario));
  scenario.set_duration_s(20);
  scenario.clear_report_times_s();
  scenario.add_report_times_s(10);
  scenario.add_report_times_s(20);
  const auto simulated = Simulate(scenario);
  ASSERT_TRUE(simulated.ok()) << simulated.error().message;
  EXPECT_TRUE(PrintsAsProtobuf(*simulated));
}

TEST(FastJsonPrint, NumbersPrintAsProtobuf) {
  const double doubles[] = {0.0,
                            -0.0,
                            0.1,
                            0.30000000000000004,
                            1.0 / 3,
                            2.0 / 3,
                            100,
                            1e-4,
                            1e-5,
                            1.5e-5,
                            123456789012345.0,
                            1234567890123456.0,
                            12345678901234567.0,
                            1e15,
                            1e16,
                            1e17,
                            1e20,
                            1e21,
                            1e22,
                            1e23,
                            9007199254740993.0,
                            5e-324,
                            2.2250738585072014e-308,
                            2.2250738585072009e-308,
                            1.7976931348623157e308,
                            0.1 + 0.7,
                            1.2345678901234567e-300,
                            std::numeric_limits<double>::quiet_NaN(),
                            std::numeric_limits<double>::infinity(),
                            -std::numeric_limits<double>::infinity()};
  test::AllTypes message;
  for (const double d : doubles) {
    message.add_r_dbl(d);
    message.add_r_dbl(-d);
  }
  // Every binade, with many digits.
  std::mt19937_64 rng(5);
  for (int e = -1074; e <= 1023; e += 3) {
    message.add_r_dbl(std::ldexp(1.0 + std::uniform_real_distribution<double>(0, 1)(rng), e));
  }
  for (const std::int64_t i : {std::numeric_limits<std::int64_t>::min(), std::int64_t{-1},
                               std::int64_t{0}, std::numeric_limits<std::int64_t>::max()}) {
    message.add_r_i64(i);
    message.add_r_i32(static_cast<std::int32_t>(i));
    message.add_r_u64(static_cast<std::uint64_t>(i));
    message.add_r_u32(static_cast<std::uint32_t>(i));
  }
  EXPECT_TRUE(PrintsAsProtobuf(message));
  for (const double d : doubles) {
    test::AllTypes one;
    one.set_dbl(d);
    EXPECT_TRUE(PrintsAsProtobuf(one)) << d;
  }
}

// protobuf prints -0.0 as "-0", which both parsers read as +0: the one value that does not come
// back, and in a singular field not even as present.
TEST(FastJsonPrint, NegativeZeroComesBackAsPositiveZero) {
  v1::FitRequest request;
  request.mutable_nominal()->set_tau_rad(-0.0);
  request.add_tracks()->add_range_m(-0.0);
  EXPECT_TRUE(PrintsAsProtobuf(request));
  const auto printed = PrintJson(request, JsonStyle::kCompact);
  ASSERT_TRUE(printed.ok());
  EXPECT_EQ(*printed, R"({"nominal":{"tauRad":-0},"tracks":[{"rangeM":[-0]}]})");
  const auto back = ParseJsonAs<v1::FitRequest>(*printed);
  ASSERT_TRUE(back.ok());
  EXPECT_FALSE(std::signbit(back->nominal().tau_rad()));
  EXPECT_FALSE(std::signbit(back->tracks(0).range_m(0)));
  EXPECT_EQ(back->SerializeAsString(), Protobuf(kFit, *printed).message->SerializeAsString());
}

TEST(FastJsonPrint, StringsPrintAsProtobuf) {
  std::string every_ascii;
  for (int c = 0; c < 128; ++c) every_ascii += static_cast<char>(c);
  const std::string texts[] = {
      every_ascii,
      "T1",
      "\xc2\x80\xc2\x9f\xc2\xa0\xc2\xad\xc3\xa9",                      // C1, NBSP, soft hyphen
      "\xd8\x80\xdb\x9d\xdc\x8f\xe1\x9e\xb4\xe2\x80\x8b\xe2\x80\xa8",  // invisible ones
      "\xe2\x81\xa0\xe2\x81\xaa\xef\xbb\xbf\xef\xbf\xb9\xe4\xb8\xad",
      "\xf0\x9f\x98\x80\xf0\x9d\x85\xb3\xf3\xa0\x80\x81\xf3\xa0\x80\xa0",  // astral
      "<script>&amp;</script>",
  };
  for (const std::string& text : texts) {
    test::AllTypes message;
    message.set_str(text);
    message.add_r_str(text);
    EXPECT_TRUE(PrintsAsProtobuf(message)) << text;
  }
}

TEST(FastJsonPrint, MalformedUtf8IsDroppedAsProtobufDropsIt) {
  // protobuf logs an error when it serializes these; its printer drops what it cannot read.
  for (const std::string text : {"a\xff b", "\xc3", "a\xc3(b", "\xe2\x82", "\xed\xa0\x80x",
                                 "\xf4\x90\x80\x80y", "\xc0\xaf", "\x80\x80z"}) {
    test::AllTypes message;
    message.set_str(text);
    EXPECT_TRUE(PrintsAsProtobuf(message)) << ::testing::PrintToString(text);
  }
}

}  // namespace
}  // namespace radalign::api
