// ParseJson's thread policy (api/json/thread_parser.cc): documents up to 16 MiB reuse a parser per
// thread, larger ones get their own; a padded body is parsed where it is; threads do not share.
#include <gtest/gtest.h>

#include <cstddef>
#include <string>
#include <thread>
#include <vector>

#include "api/json/json.h"
#include "json_test_support.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api {
namespace {

using google::protobuf::Message;
using json_test::Agree;
using json_test::Fast;
using json_test::LargeFitRequest;
using json_test::Outcome;
using json_test::Protobuf;
using json_test::SameMessage;

const Message& kFit = v1::FitRequest::default_instance();

TEST(FastJsonSizes, LargeRequestsParseAsInProtobuf) {
  // Over the size up to which a thread reuses its parser (16 MiB), then under it, then small again
  // on the same thread.
  const std::string large = LargeFitRequest(4, 36000, 3);
  ASSERT_GT(large.size(), std::size_t{16} << 20);
  EXPECT_TRUE(Agree(kFit, large));
  const std::string medium = LargeFitRequest(4, 5000, 3);
  ASSERT_GT(medium.size(), std::size_t{1} << 20);
  EXPECT_TRUE(Agree(kFit, medium));
  EXPECT_TRUE(Agree(kFit, LargeFitRequest(2, 10, 4)));
  EXPECT_TRUE(Agree(kFit, medium.substr(0, medium.size() - 1)));  // truncated
}

// A body read into a string with room for the padding is parsed where it is: what lies in the
// capacity past its size (here the rest of another document) is not read as text.
TEST(FastJsonSizes, InPlaceParseReadsOnlyTheText) {
  const std::string json = LargeFitRequest(2, 300, 5);
  const std::string trailing = R"(, "unknownField": 1} garbage)";
  for (const bool padded : {true, false}) {
    std::string body;
    if (padded) {
      body.reserve(json.size() + trailing.size() + kJsonPadding_bytes);
      body.append(json).append(trailing);
      body.resize(json.size());
    } else {
      body = json;
      body.shrink_to_fit();
    }
    ASSERT_EQ(padded, body.capacity() - body.size() >= kJsonPadding_bytes);
    v1::FitRequest in_place, copied;
    ASSERT_FALSE(ParseJsonInPlace(body, &in_place).has_value()) << padded;
    ASSERT_FALSE(ParseJson(json, &copied).has_value());
    EXPECT_EQ(in_place.SerializeAsString(), copied.SerializeAsString()) << padded;
    // A malformed body gets the same error either way.
    std::string bad = json.substr(0, json.size() - 1);
    bad.reserve(bad.size() + kJsonPadding_bytes);
    const auto error = ParseJsonInPlace(bad, &in_place);
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(error->message, ParseJson(bad, &copied)->message);
  }
}

TEST(FastJsonSizes, ThreadsParseIndependently) {
  std::vector<std::string> documents;
  for (int i = 0; i < 4; ++i) documents.push_back(LargeFitRequest(2, 50 + 400 * i, 10 + i));
  std::vector<std::thread> threads;
  std::vector<int> mismatches(documents.size(), 0);
  for (std::size_t i = 0; i < documents.size(); ++i) {
    threads.emplace_back([&, i] {
      const Outcome reference = Protobuf(kFit, documents[i]);
      for (int round = 0; round < 20; ++round) {
        const Outcome fast = Fast(kFit, documents[(i + round) % documents.size()]);
        if (round % documents.size() == 0 &&
            (!fast.ok || !SameMessage(*fast.message, *reference.message))) {
          ++mismatches[i];
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  for (int m : mismatches) EXPECT_EQ(m, 0);
}

}  // namespace
}  // namespace radalign::api
