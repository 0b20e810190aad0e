// api::CheckWire (api/wire_check.h): every fault of the wire format, named by field path and byte,
// held to protobuf's own parser: the scan calls malformed exactly what protobuf refuses (a table,
// every short UTF-8 string, and randomly mutated requests), and refuses the varints that protobuf
// cuts without a word.
#include "api/wire_check.h"

#include <google/protobuf/stubs/logging.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "api/alignment_api.h"
#include "common/api_vectors.h"
#include "json_test_types.pb.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::Message;

constexpr int kVarint = 0, kFixed64 = 1, kDelimited = 2, kStartGroup = 3, kEndGroup = 4;
// What every message of a malformed input's error holds, and no other error's.
constexpr std::string_view kMalformed = "invalid binary protobuf at byte ";

std::string Varint(std::uint64_t value) {
  std::string bytes;
  for (; value >= 0x80; value >>= 7) bytes += static_cast<char>((value & 0x7F) | 0x80);
  return bytes + static_cast<char>(value);
}

std::string Tag(int number, int wire_type) {
  return Varint(static_cast<std::uint64_t>(number) << 3 | static_cast<std::uint64_t>(wire_type));
}

std::string VarintField(int number, std::uint64_t value) {
  return Tag(number, kVarint) + Varint(value);
}

std::string Delimited(int number, const std::string& payload) {
  return Tag(number, kDelimited) + Varint(payload.size()) + payload;
}

std::string Repeat(const std::string& bytes, int times) {
  std::string out;
  for (int i = 0; i < times; ++i) out += bytes;
  return out;
}

// A negative number as encoders write it: sign-extended to 64 bits.
std::uint64_t Negative(std::int64_t value) { return static_cast<std::uint64_t>(value); }

std::optional<std::string> Scan(const std::string& bytes, const Descriptor& type,
                                WireScan scan = WireScan::kEveryFault) {
  auto error = CheckWire(bytes, type, scan);
  if (!error) return std::nullopt;
  EXPECT_EQ(error->code, ErrorCode::kInvalidArgument);
  return error->message;
}

bool ProtobufParses(const std::string& bytes, const Message& prototype) {
  const google::protobuf::LogSilencer quiet;  // protobuf logs a string's invalid UTF-8
  std::unique_ptr<Message> message(prototype.New());
  return message->ParseFromString(bytes);
}

bool IsMalformed(const std::optional<std::string>& error) {
  return error && error->find(kMalformed) != std::string::npos;
}

struct Row {
  std::string name;
  const Message& type;
  std::string bytes;
  std::string error;
};

const v1::FitRequest kFit;
const v1::SimulateRequest kSimulate;
const test::AllTypes kAll;

// A small valid FitRequest: three tracks of three samples, the extended model's options.
std::string ValidFit() {
  v1::FitRequest request;
  request.mutable_nominal()->set_beta_a_rad(0.5);
  for (int i = 0; i < 3; ++i) {
    v1::Track& track = *request.add_tracks();
    track.set_target_id(std::string("t") += std::to_string(i));
    for (int k = 0; k < 3; ++k) {
      track.add_time_s(k);
      track.add_range_m(1e4 + 100 * k);
      track.add_sin_phi_b(0.1 * k);
      track.add_sin_phi_h(0.2);
      track.add_ref_north_m(9e3);
      track.add_ref_up_m(1e3 * k);
      track.add_ref_east_m(4e3);
    }
  }
  v1::FitOptions& options = *request.mutable_options();
  options.set_solver(v1::LEVENBERG_MARQUARDT);
  options.add_parameters(v1::EPSILON);
  options.add_parameters(v1::RANGE_BIAS);
  options.set_max_evaluations(500);
  return request.SerializeAsString();
}

// Faults that protobuf refuses; the scan says where and why.
std::vector<Row> MalformedRows() {
  const std::string track_a = Delimited(2, Delimited(1, "a"));  // bytes 0-4
  return {
      {"truncated tag", kFit, "\xff\xff\xff\xff",
       "invalid binary protobuf at byte 0: truncated tag, reading a radalign.v1.FitRequest"},
      {"truncated varint", kFit, Tag(4, kVarint) + "\x80",
       "include_residuals: invalid binary protobuf at byte 1: truncated varint"},
      {"varint over 10 bytes", kFit, Tag(4, kVarint) + std::string(10, '\x80') + '\0',
       "include_residuals: invalid binary protobuf at byte 1: varint over 10 bytes"},
      {"tag over 5 bytes", kFit, "\x80\x80\x80\x80\x80\x01",
       "invalid binary protobuf at byte 0: tag over 5 bytes, reading a radalign.v1.FitRequest"},
      {"field number 0", kFit, std::string("\0\0", 2),
       "invalid binary protobuf at byte 0: field number 0, reading a radalign.v1.FitRequest"},
      {"wire type 6 on a known field", kFit, Tag(1, 6) + '\0',
       "nominal: invalid binary protobuf at byte 0: wire type 6 does not exist"},
      {"wire type 7 on an unknown field", kFit, Tag(99, 7),
       "#99: invalid binary protobuf at byte 0: wire type 7 does not exist"},
      {"end group unopened", kFit, Tag(1, kEndGroup),
       "invalid binary protobuf at byte 0: end-group tag with no group open, reading a "
       "radalign.v1.FitRequest"},
      {"end group unopened in tracks[0]", kFit, Delimited(2, Tag(1, kEndGroup)),
       "tracks[0]: invalid binary protobuf at byte 2: end-group tag with no group open"},
      {"group not closed", kFit, Tag(50, kStartGroup) + VarintField(1, 1),
       "#50: invalid binary protobuf at byte 0: group of field 50 not closed before the end"},
      {"group closed by another field", kFit, Tag(50, kStartGroup) + Tag(51, kEndGroup),
       "#50: invalid binary protobuf at byte 2: end-group tag of field 51 in the group of field "
       "50"},
      {"groups nested 200,000 deep", kFit, Repeat(Tag(50, kStartGroup), 200'000),
       "#50: invalid binary protobuf at byte 200: nested deeper than 100 messages and groups"},
      {"truncated length", kFit, Tag(2, kDelimited),
       "tracks[0]: invalid binary protobuf at byte 1: truncated length"},
      {"length varint over 5 bytes", kFit, Tag(2, kDelimited) + "\x80\x80\x80\x80\x80" + '\0',
       "tracks[0]: invalid binary protobuf at byte 1: length varint over 5 bytes"},
      {"length past the end", kFit, Tag(2, kDelimited) + Varint(1000) + '\0',
       "tracks[0]: invalid binary protobuf at byte 1: length 1000 past the end (1 byte left)"},
      {"length past the end of tracks[1]", kFit,
       track_a + Delimited(2, Tag(1, kDelimited) + Varint(10) + "x"),
       "tracks[1].target_id: invalid binary protobuf at byte 8: length 10 past the end (1 byte "
       "left)"},
      {"a known field of another wire type, cut off", kFit, Tag(1, kFixed64) + "abc",
       "nominal: invalid binary protobuf at byte 1: 8 bytes past the end (3 bytes left)"},
      {"a double cut off", kFit, Delimited(1, Tag(1, kFixed64) + "ab"),
       "nominal.epsilon_rad: invalid binary protobuf at byte 3: 8 bytes past the end (2 bytes "
       "left)"},
      {"packed doubles not whole", kFit, Delimited(2, Delimited(2, std::string(7, '\0'))),
       "tracks[0].time_s: invalid binary protobuf at byte 3: packed length 7 is not a multiple of "
       "8"},
      {"packed enum cut off", kFit, Delimited(3, Delimited(6, "\x01\x80")),
       "options.parameters[1]: invalid binary protobuf at byte 5: truncated varint"},
      {"invalid UTF-8", kFit, Delimited(2, Delimited(1, "\xff")),
       "tracks[0].target_id: invalid binary protobuf at byte 4: invalid UTF-8"},
      {"UTF-8 cut off in tracks[1]", kFit, track_a + Delimited(2, Delimited(1, "ok\xe2\x82")),
       "tracks[1].target_id: invalid binary protobuf at byte 11: invalid UTF-8"},
      {"a double cut off in Simulate's targets[1]", kSimulate,
       Delimited(3, "") + Delimited(3, Delimited(1, Tag(1, kFixed64) + "1234567")),
       "targets[1].position_m.north: invalid binary protobuf at byte 7: 8 bytes past the end (7 "
       "bytes left)"},
      {"a repeated string's element", kAll, Delimited(27, "ok") + Delimited(27, "\xed\xa0\x80"),
       "r_str[1]: invalid binary protobuf at byte 8: invalid UTF-8"},
  };
}

// Varints that protobuf cuts to their field's width and parses on.
std::vector<Row> WideVarintRows() {
  return {
      {"uint32 past 32 bits", kSimulate, VarintField(9, (std::uint64_t{1} << 32) + 1),
       "monte_carlo_runs: varint 4294967297 at byte 1 does not fit a uint32"},
      {"uint32 given -1", kSimulate, VarintField(9, Negative(-1)),
       "monte_carlo_runs: varint 18446744073709551615 (int64 -1) at byte 1 does not fit a uint32"},
      {"uint32 in options", kFit, Delimited(3, VarintField(4, std::uint64_t{1} << 32)),
       "options.max_evaluations: varint 4294967296 at byte 3 does not fit a uint32"},
      {"enum past int32", kFit, Delimited(3, VarintField(1, std::uint64_t{1} << 31)),
       "options.solver: varint 2147483648 at byte 3 does not fit an enum (int32)"},
      {"enum below int32", kFit, Delimited(3, VarintField(1, Negative(-2147483649))),
       "options.solver: varint 18446744071562067967 (int64 -2147483649) at byte 3 does not fit "
       "an enum (int32)"},
      {"packed enum", kFit, Delimited(3, Delimited(6, Varint(1) + Varint((1ULL << 32) + 2))),
       "options.parameters[1]: varint 4294967298 at byte 5 does not fit an enum (int32)"},
      {"unpacked enum after a packed one", kFit,
       Delimited(3, Delimited(6, Varint(1)) + VarintField(6, 1ULL << 40)),
       "options.parameters[1]: varint 1099511627776 at byte 6 does not fit an enum (int32)"},
      {"enum in Simulate's fit", kSimulate, Delimited(12, VarintField(1, 1ULL << 33)),
       "fit.solver: varint 8589934592 at byte 3 does not fit an enum (int32)"},
      {"int32", kAll, VarintField(1, 1ULL << 31),
       "i32: varint 2147483648 at byte 1 does not fit an int32"},
      {"sint32", kAll, VarintField(5, 1ULL << 32),
       "s32: varint 4294967296 at byte 1 does not fit a sint32"},
      {"packed int32 in a child", kAll,
       Delimited(17, Delimited(20, Varint(5) + Varint(1ULL << 35))),
       "child.r_i32[1]: varint 34359738368 at byte 7 does not fit an int32"},
      {"uint32 in r_child[1]", kAll, Delimited(30, "") + Delimited(30, VarintField(3, 1ULL << 32)),
       "r_child[1].u32: varint 4294967296 at byte 7 does not fit a uint32"},
      {"uint64 past 64 bits", kSimulate, Tag(8, kVarint) + std::string(9, '\xff') + '\x7f',
       "seed: varint at byte 1 does not fit 64 bits"},
      {"tag past 32 bits, read by protobuf as nominal's", kFit,
       std::string("\x8a\x80\x80\x80\x10\0", 6),
       "tag at byte 0 does not fit 32 bits, reading a radalign.v1.FitRequest"},
  };
}

TEST(WireCheck, EachMalformedInputNamesItsFieldAndByte) {
  for (const Row& row : MalformedRows()) {
    SCOPED_TRACE(row.name);
    EXPECT_FALSE(ProtobufParses(row.bytes, row.type));
    EXPECT_EQ(Scan(row.bytes, *row.type.GetDescriptor()), row.error);
  }
}

TEST(WireCheck, EachVarintThatProtobufCutsIsRefusedInBothScans) {
  for (const Row& row : WideVarintRows()) {
    SCOPED_TRACE(row.name);
    EXPECT_TRUE(ProtobufParses(row.bytes, row.type));
    EXPECT_EQ(Scan(row.bytes, *row.type.GetDescriptor()), row.error);
    EXPECT_EQ(Scan(row.bytes, *row.type.GetDescriptor(), WireScan::kWideVarints), row.error);
  }
}

TEST(WireCheck, VarintsInTheirFieldsRangeAreAccepted) {
  const std::vector<std::pair<const Message*, std::string>> fine = {
      {&kSimulate, VarintField(9, 0xFFFF'FFFF)},
      {&kSimulate, VarintField(8, Negative(-1))},  // seed is a uint64
      {&kFit, Delimited(3, VarintField(1, Negative(-1)))},
      {&kFit, Delimited(3, VarintField(1, Negative(-2147483648)))},
      {&kFit, Delimited(3, VarintField(1, 0x7FFF'FFFF))},
      {&kFit, VarintField(4, 2)},  // a bool other than 0 and 1 reads as true, nothing is lost
      {&kAll, VarintField(2, 1ULL << 63)},
      {&kAll, VarintField(5, 0xFFFF'FFFF)},
      {&kAll, Tag(4, kVarint) + std::string(9, '\xff') + '\x01'},  // 2^64 - 1 in 10 bytes
      {&kAll, Tag(1, kVarint) + std::string(9, '\x80') + '\0'},    // 0 in 10 bytes
  };
  for (const auto& [type, bytes] : fine) {
    EXPECT_TRUE(ProtobufParses(bytes, *type));
    EXPECT_EQ(Scan(bytes, *type->GetDescriptor()), std::nullopt);
    EXPECT_EQ(Scan(bytes, *type->GetDescriptor(), WireScan::kWideVarints), std::nullopt);
  }
}

TEST(WireCheck, ValidRequestsPassBothScans) {
  v1::FitRequest fit = testing::VectorRequest("fit_noisy_raw.json");
  fit.mutable_options()->add_parameters(v1::RANGE_BIAS);
  fit.mutable_options()->set_max_evaluations(0xFFFF'FFFF);
  test::AllTypes all;
  all.set_i32(INT32_MIN);
  all.set_s32(INT32_MIN);
  all.set_u32(UINT32_MAX);
  all.set_color(static_cast<test::Color>(-7));
  all.add_r_i32(-1);
  all.add_r_color(test::GREEN);
  all.add_r_str("\xf4\x8f\xbf\xbf");  // U+10FFFF
  all.mutable_child()->add_r_child()->set_str("caf\xc3\xa9");
  const v1::SimulateRequest simulate = api::PaperScenario(3);
  const std::vector<const Message*> messages = {&fit, &simulate, &all};
  for (const Message* message : messages) {
    const std::string bytes = message->SerializeAsString();
    EXPECT_EQ(Scan(bytes, *message->GetDescriptor()), std::nullopt);
    EXPECT_EQ(Scan(bytes, *message->GetDescriptor(), WireScan::kWideVarints), std::nullopt);
  }
}

// The scan skips what protobuf keeps aside; validation refuses it after the parse, so the
// transports give one answer (validation.cc, CheckNoUnknownFields).
TEST(WireCheck, UnknownFieldsAndOtherWireTypesAreLeftToValidation) {
  const std::string good = ValidFit();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {VarintField(1, 5) + good, "nominal: wire type varint does not match the field's type"},
      {VarintField(99, 5) + good, "#99: unknown field (binary protobuf, wire type varint)"},
      {good + Delimited(2, VarintField(99, 1)),
       "tracks[3].#99: unknown field (binary protobuf, wire type varint)"},
      {Tag(50, kStartGroup) + VarintField(1, 1 << 30) + Tag(50, kEndGroup) + good,
       "#50: unknown field (binary protobuf, wire type group)"},
      {Repeat(Tag(50, kStartGroup), 100) + Repeat(Tag(50, kEndGroup), 100) + good,
       "#50: unknown field (binary protobuf, wire type group)"},
  };
  for (const auto& [bytes, refusal] : cases) {
    SCOPED_TRACE(refusal);
    EXPECT_EQ(Scan(bytes, *kFit.GetDescriptor()), std::nullopt);
    EXPECT_EQ(Scan(bytes, *kFit.GetDescriptor(), WireScan::kWideVarints), std::nullopt);
    v1::FitRequest parsed;
    ASSERT_TRUE(parsed.ParseFromString(bytes));
    const auto error = ValidateFitRequest(parsed);
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(error->message.rfind(refusal, 0), 0u) << error->message;
  }
  // 101 nested groups are one too many for protobuf, and for the scan.
  const std::string deep = Repeat(Tag(50, kStartGroup), 101) + Repeat(Tag(50, kEndGroup), 101);
  EXPECT_FALSE(ProtobufParses(deep, kFit));
  EXPECT_EQ(Scan(deep, *kFit.GetDescriptor()),
            "#50: invalid binary protobuf at byte 200: nested deeper than 100 messages and groups");
}

TEST(WireCheck, MessagesNestAsDeepAsProtobufAllows) {
  for (const int levels : {100, 101}) {
    SCOPED_TRACE(levels);
    test::AllTypes top;
    test::AllTypes* deepest = &top;
    for (int i = 0; i < levels; ++i) deepest = deepest->mutable_child();
    deepest->set_i32(1);
    const std::string bytes = top.SerializeAsString();
    const auto error = Scan(bytes, *kAll.GetDescriptor());
    EXPECT_EQ(ProtobufParses(bytes, kAll), levels == 100);
    if (levels == 100) {
      EXPECT_EQ(error, std::nullopt);
      continue;
    }
    std::string path = "child";
    for (int i = 1; i < levels; ++i) path += ".child";
    ASSERT_TRUE(error.has_value());
    EXPECT_EQ(error->rfind(path + ": " + std::string(kMalformed), 0), 0u) << *error;
    EXPECT_NE(error->find(": nested deeper than 100 messages and groups"), std::string::npos);
  }
}

// Protobuf's UTF-8 rule and the scan's agree on every string of one or two bytes, and on every
// three- and four-byte one built from the bytes at the edges of UTF-8's ranges.
TEST(WireCheck, Utf8AsProtobufChecksIt) {
  std::vector<std::string> strings;
  for (int a = 0; a < 256; ++a) {
    strings.push_back(std::string(1, static_cast<char>(a)));
    for (int b = 0; b < 256; ++b) strings.push_back({static_cast<char>(a), static_cast<char>(b)});
  }
  const std::vector<char> edges = {'\x00', '\x7f', '\x80', '\x8f', '\x90',
                                   '\x9f', '\xa0', '\xbf', '\xc0', '\xff'};
  for (int lead = 0xC0; lead < 0x100; ++lead) {
    for (const char b : edges) {
      for (const char c : edges) {
        strings.push_back({static_cast<char>(lead), b, c});
        for (const char d : edges) strings.push_back({static_cast<char>(lead), b, c, d});
      }
    }
  }
  int refused = 0;
  for (const std::string& text : strings) {
    const std::string bytes = Delimited(2, Delimited(1, "id" + text));
    const bool parses = ProtobufParses(bytes, kFit);
    const auto error = Scan(bytes, *kFit.GetDescriptor());
    refused += parses ? 0 : 1;
    ASSERT_EQ(parses, !error.has_value())
        << ::testing::PrintToString(text) << ": " << error.value_or("accepted");
    if (error) {
      EXPECT_EQ(error->rfind("tracks[0].target_id: invalid binary protobuf", 0), 0u);
    }
  }
  EXPECT_GT(refused, 100'000);  // the edge bytes make most of them ill-formed
}

// Random bytes that protobuf refuses are malformed to the scan, and none that it parses are.
TEST(WireCheck, AgreesWithProtobufOnMutatedRequests) {
  test::AllTypes all;
  all.set_i32(-3);
  all.set_str("x\xc3\xa9");
  all.add_r_i32(7);
  all.add_r_dbl(1.5);
  all.mutable_child()->add_r_str("y");
  v1::SimulateRequest simulate = api::PaperScenario(3);
  simulate.mutable_fit()->add_parameters(v1::TIME_BIAS);
  const std::vector<std::pair<const Message*, std::string>> seeds = {
      {&kFit, ValidFit()},
      {&kSimulate, simulate.SerializeAsString()},
      {&kAll, all.SerializeAsString()}};
  const std::string special = std::string("\x00\x01\x7f\x80\xff\x08\x0a\x12\x1a\x0b\x0c\x07", 12);
  std::mt19937 random(11);
  int malformed = 0, parsed = 0;
  for (int iteration = 0; iteration < 30'000; ++iteration) {
    const auto& [type, seed] = seeds[random() % seeds.size()];
    std::string bytes = seed;
    for (int edits = 1 + static_cast<int>(random() % 3); edits > 0 && !bytes.empty(); --edits) {
      const std::size_t at = random() % bytes.size();
      const char byte =
          random() % 2 ? special[random() % special.size()] : static_cast<char>(random() % 256);
      switch (random() % 4) {
        case 0:
          bytes[at] = byte;
          break;
        case 1:
          bytes.insert(at, 1, byte);
          break;
        case 2:
          bytes.erase(at, 1);
          break;
        default:
          bytes.resize(at);
          break;
      }
    }
    const bool parses = ProtobufParses(bytes, *type);
    const auto every = Scan(bytes, *type->GetDescriptor());
    SCOPED_TRACE(::testing::PrintToString(bytes));
    if (!parses) {
      ++malformed;
      ASSERT_TRUE(every.has_value());
      continue;
    }
    ++parsed;
    ASSERT_FALSE(IsMalformed(every)) << *every;
    ASSERT_FALSE(IsMalformed(Scan(bytes, *type->GetDescriptor(), WireScan::kWideVarints)));
  }
  EXPECT_GT(malformed, 5'000);
  EXPECT_GT(parsed, 3'000);
}

}  // namespace
}  // namespace radalign::api
