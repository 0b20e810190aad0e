// The rate limit of the logs a client can make the server write (request_log.h): LogRateLimit on
// a clock of the test's, and libprotobuf's log through it (RouteProtobufLog), captured on stderr.
#include <gtest/gtest.h>

#include <chrono>
#include <sstream>
#include <string>

#include "radalign/v1/alignment.pb.h"
#include "service/request_log.h"

namespace radalign::service {
namespace {

using std::chrono::seconds;
using Time = std::chrono::steady_clock::time_point;

TEST(LogRateLimit, WritesABurstPerWindowAndCountsWhatItDrops) {
  LogRateLimit limit(3, seconds(60));
  const Time start{seconds(1000)};
  for (int i = 0; i < 3; ++i) EXPECT_EQ(limit.Admit(start + seconds(i)), 0) << "line " << i;
  EXPECT_EQ(limit.Admit(start + seconds(10)), -1);
  EXPECT_EQ(limit.Admit(start + seconds(59)), -1);
  // The next window: its first line carries the count of the two dropped.
  EXPECT_EQ(limit.Admit(start + seconds(60)), 2);
  EXPECT_EQ(limit.Admit(start + seconds(61)), 0);
  EXPECT_EQ(limit.Admit(start + seconds(62)), 0);
  EXPECT_EQ(limit.Admit(start + seconds(63)), -1);
}

TEST(RouteProtobufLog, AFloodOfBadStringsWritesAtMostABurst) {
  RouteProtobufLog();
  // FitRequest{tracks: [Track{target_id: "\xff\xfe"}]}: libprotobuf logs an ERROR per parse.
  const std::string bad_utf8("\x12\x04\x0a\x02\xff\xfe", 6);
  testing::internal::CaptureStderr();
  for (int i = 0; i < 200; ++i) {
    v1::FitRequest request;
    EXPECT_FALSE(request.ParseFromString(bad_utf8));
  }
  const std::string captured = testing::internal::GetCapturedStderr();
  std::istringstream lines(captured);
  int count = 0;
  for (std::string line; std::getline(lines, line); ++count) {
    EXPECT_NE(line.find(" level=error msg=\"protobuf: String field 'radalign.v1.Track.target_id'"
                        " contains invalid UTF-8"),
              std::string::npos)
        << line;
  }
  EXPECT_GE(count, 1);
  EXPECT_LE(count, kProtobufLogBurst) << captured;
}

}  // namespace
}  // namespace radalign::service
