// api::ParseJson (the descriptor walker over simdjson, api/json/descriptor_walker.cc) against
// protobuf's own JSON parser, the reference: on the shared vectors byte for byte, on every message
// of alignment.proto and of a schema with every kind of field the codec handles
// (json_test_types.proto), on a table of malformed and tricky inputs, and on randomly mutated
// documents. The two must agree (both accept with equal messages, or both refuse) except where
// api/json/json.h documents that ParseJson is stricter.
#include <google/protobuf/descriptor.h>
#include <gtest/gtest.h>
#include <simdjson.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "api/alignment_api.h"
#include "api/json/json.h"
#include "common/vectors.h"
#include "json_test_support.h"
#include "json_test_types.pb.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::api {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::Message;
using json_test::Agree;
using json_test::EveryMessageType;
using json_test::Fast;
using json_test::Outcome;
using json_test::Printed;
using json_test::Protobuf;
using json_test::RandomMessages;
using json_test::RawObjects;
using json_test::ReadFile;
using json_test::SameMessage;

// ---------------------------------------------------------------------------------------------
// The shared vectors: the request parts of each file, as the bytes stand in the file.

// Which parts of a shared file are which message. A file without an entry fails the test, so a
// new shared file cannot slip past.
struct VectorPart {
  std::vector<std::string> path;
  const Message* prototype;
};

// The real-reference vectors use names of issue 13 that the schema does not have yet; the CLI test
// checks that they are refused by name.
bool IsRealReferenceVector(const std::string& name) {
  return name == "fit_geodetic_reference.json" || name == "fit_reference_radar.json";
}

std::vector<VectorPart> PartsOf(const std::string& name) {
  if (name.starts_with("fit_")) return {{{"request"}, &v1::FitRequest::default_instance()}};
  if (name == "transforms.json") {
    return {{{"cases", "*", "orientationRad"}, &v1::Orientation::default_instance()}};
  }
  return {};
}

TEST(FastJsonVectors, EverySharedFileParsesAsProtobufParsesIt) {
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(RADALIGN_VECTORS_DIR)) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() != ".json" || IsRealReferenceVector(name)) continue;
    SCOPED_TRACE(name);
    ++files;
    const std::string text = ReadFile(entry.path().string());
    const auto parts = PartsOf(name);
    ASSERT_FALSE(parts.empty()) << "no request parts known for " << name << "; add it to PartsOf";
    for (const VectorPart& part : parts) {
      const auto raws = RawObjects(text, part.path);
      ASSERT_FALSE(raws.empty()) << "nothing at the part's path";
      for (const std::string& raw : raws) {
        const Outcome fast = Fast(*part.prototype, raw);
        ASSERT_TRUE(fast.ok) << fast.error;
        const Outcome reference = Protobuf(*part.prototype, raw);
        ASSERT_TRUE(reference.ok) << reference.error;
        EXPECT_TRUE(SameMessage(*fast.message, *reference.message));
        // Byte for byte as well: no sign of zero or NaN payload differs in these files.
        EXPECT_EQ(fast.message->SerializeAsString(), reference.message->SerializeAsString());
      }
    }
    // The whole file is not a request: its "name" is an unknown field to both parsers.
    for (const VectorPart& part : parts) EXPECT_TRUE(Agree(*part.prototype, text));
  }
  EXPECT_GE(files, 3);
}

TEST(FastJsonVectors, FitRequestHasTheFileSamples) {
  const std::string text = ReadFile(testing::VectorPath("fit_noisy_raw.json"));
  const auto raw = RawObjects(text, {"request"});
  ASSERT_EQ(raw.size(), 1u);
  auto request = ParseJsonAs<v1::FitRequest>(raw[0]);
  ASSERT_TRUE(request.ok()) << request.error().message;
  // Against the test helper's independent read (protobuf's Struct mapping).
  const testing::FitCase c = testing::LoadFitCase("fit_noisy_raw.json");
  ASSERT_EQ(request->tracks_size(), static_cast<int>(c.tracks.size()));
  for (int i = 0; i < request->tracks_size(); ++i) {
    const auto& track = request->tracks(i);
    ASSERT_EQ(track.range_m_size(), static_cast<int>(c.tracks[i].radar.size()));
    for (int k = 0; k < track.range_m_size(); ++k) {
      EXPECT_EQ(track.range_m(k), c.tracks[i].radar[k].range_m);
      EXPECT_EQ(track.ref_east_m(k), c.tracks[i].reference_m[k].z());
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Random messages of every type, printed by protobuf in each of its styles.

TEST(FastJsonMessages, EveryMessageTypeRoundTripsAsInProtobuf) {
  RandomMessages random(20240611);
  random.set_no_negative_zero(true);  // protobuf prints -0.0 as "-0", which reads back as +0
  int compared = 0;
  for (const Message* prototype : EveryMessageType()) {
    SCOPED_TRACE(prototype->GetTypeName());
    for (int trial = 0; trial < 40; ++trial) {
      std::unique_ptr<Message> message(prototype->New());
      random.Fill(message.get(), 0);
      for (const std::string& json : Printed(*message)) {
        const Outcome fast = Fast(*prototype, json);
        ASSERT_TRUE(fast.ok) << fast.error << "\n" << json;
        EXPECT_TRUE(SameMessage(*fast.message, *message)) << json;
        EXPECT_TRUE(Agree(*prototype, json));
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 1000);
}

TEST(FastJsonMessages, ApiResponsesParseAsInProtobuf) {
  // Real responses: a fit with residuals and a simulation with its tracks.
  const std::string text = ReadFile(testing::VectorPath("fit_noiseless.json"));
  auto request = ParseJsonAs<v1::FitRequest>(RawObjects(text, {"request"}).at(0));
  ASSERT_TRUE(request.ok()) << request.error().message;
  request.value().set_include_residuals(true);
  const auto fit = Fit(*request);
  ASSERT_TRUE(fit.ok()) << fit.error().message;
  v1::SimulateRequest scenario = PaperScenario(2);
  scenario.set_duration_s(20);
  scenario.clear_report_times_s();
  scenario.add_report_times_s(10);
  scenario.add_report_times_s(20);
  const auto simulated = Simulate(scenario);
  ASSERT_TRUE(simulated.ok()) << simulated.error().message;
  for (const Message* message :
       {static_cast<const Message*>(&*fit), static_cast<const Message*>(&*simulated),
        static_cast<const Message*>(&scenario)}) {
    for (const std::string& json : Printed(*message)) {
      const Outcome fast = Fast(*message, json);
      ASSERT_TRUE(fast.ok) << fast.error;
      EXPECT_TRUE(SameMessage(*fast.message, *message));
      EXPECT_TRUE(Agree(*message, json));
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Malformed and tricky inputs: both accept with equal messages, or both refuse.

const Message& kFit = v1::FitRequest::default_instance();
const Message& kSimulate = v1::SimulateRequest::default_instance();
const Message& kAll = test::AllTypes::default_instance();

struct Case {
  const Message* prototype;
  std::string json;
};

std::string Nested(int objects) {  // `objects` nested AllTypes objects, the root included
  std::string json;
  for (int i = 1; i < objects; ++i) json += R"({"child": )";
  json += "{}";
  for (int i = 1; i < objects; ++i) json += "}";
  return json;
}

std::vector<Case> AgreementCases() {
  std::vector<Case> cases = {
      // Both name forms, alone and mixed (a field given twice is refused: StricterCases).
      {&kFit, R"({"includeResiduals": true, "options": {"maxEvaluations": 7}})"},
      {&kFit, R"({"include_residuals": true, "options": {"max_evaluations": 7}})"},
      {&kAll, R"({"customName": "x"})"},
      {&kAll, R"({"custom": "x"})"},
      {&kAll, R"({"customname": "x"})"},
      {&kAll, R"({"I32": 1})"},
      {&kAll, R"({"\u0069\u0033\u0032": 5})"},  // an escaped key
      // Unknown fields, at depth.
      {&kFit, R"({"tracs": []})"},
      {&kFit, R"({"tracks": [{}, {"foo": 1}]})"},
      {&kFit, R"({"nominal": {"foo": {"bar": 1}}})"},
      {&kFit, R"({"Nominal": {}})"},
      {&kSimulate, R"({"fit": {"solver": "NELDER_MEAD", "bogus": null}})"},
      {&kAll, R"({"child": {"child": {"nope": 1}}})"},
      // null is the default.
      {&kFit, R"({"nominal": null, "tracks": null, "includeResiduals": null})"},
      {&kFit, R"({"tracks": [{"targetId": null, "rangeM": null}]})"},
      {&kFit, R"({"options": {"solver": null}})"},
      {&kAll, R"({"u64": null, "color": null})"},
      // Empty arrays and objects.
      {&kFit, R"({"tracks": []})"},
      {&kFit, R"({"tracks": [{}]})"},
      {&kFit, R"({"tracks": [{"rangeM": []}]})"},
      {&kAll, R"({"child": {}, "r_child": [{}]})"},
      // Doubles: numbers, the three special strings and numeric strings.
      {&kFit,
       R"({"nominal": {"epsilonRad": "NaN", "tauRad": "Infinity", "betaARad": "-Infinity"}})"},
      {&kFit, R"({"tracks": [{"rangeM": ["NaN", "Infinity", "-Infinity", "1.5", "-2e3", 7]}]})"},
      {&kFit, R"({"nominal": {"epsilonRad": "nan"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "inf"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "infinity"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "-NaN"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": " 1"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1 "}})"},
      {&kFit, R"({"nominal": {"epsilonRad": ""}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "x"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1e400"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1e-400"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "+1"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": ".5"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "0x10"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "\t1"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1\n"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": "1\u00002"}})"},
      {&kFit, R"({"nominal": {"epsilonRad": true}})"},
      {&kFit, R"({"nominal": {"epsilonRad": [1]}})"},
      {&kFit, R"({"nominal": {"epsilonRad": {}}})"},
      {&kFit, R"({"tracks": [{"rangeM": [1, "x"]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [1, true]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [1, {}]}]})"},
      // Huge and tiny exponents, long mantissas, integers beyond 64 bits.
      {&kFit, R"({"nominal": {"epsilonRad": 1e308}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1e309}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -1e400}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1e-400}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 2.4703282292062328e-324}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 4.9e-324}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1E+2}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1e0000000000000000000000001}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 0.1000000000000000055511151231257827}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 18446744073709551616}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 123456789012345678901234567890}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -123456789012345678901234567890}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 9007199254740993}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -0.0}})"},
      {&kFit, R"({"tracks": [{"rangeM": [1e400]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [123456789012345678901234567890, -1e-400]}]})"},
      // Numbers that are not JSON.
      {&kFit, R"({"nominal": {"epsilonRad": 01}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -01}})"},
      {&kFit, R"({"nominal": {"epsilonRad": +1}})"},
      {&kFit, R"({"nominal": {"epsilonRad": .5}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1.5e}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 1x}})"},
      {&kFit, R"({"nominal": {"epsilonRad": -}})"},
      {&kFit, R"({"nominal": {"epsilonRad": 0x10}})"},
      {&kFit, R"({"nominal": {"epsilonRad": NaN}})"},
      {&kFit, R"({"nominal": {"epsilonRad": Infinity}})"},
      // 32-bit integers.
      {&kFit, R"({"options": {"maxEvaluations": 4294967295}})"},
      {&kFit, R"({"options": {"maxEvaluations": 4294967296}})"},
      {&kFit, R"({"options": {"maxEvaluations": -1}})"},
      {&kFit, R"({"options": {"maxEvaluations": 1.0}})"},
      {&kFit, R"({"options": {"maxEvaluations": 1e2}})"},
      {&kFit, R"({"options": {"maxEvaluations": 1.5}})"},
      {&kFit, R"({"options": {"maxEvaluations": -0}})"},
      {&kFit, R"({"options": {"maxEvaluations": -0.0}})"},
      {&kFit, R"({"options": {"maxEvaluations": 1e400}})"},
      {&kFit, R"({"options": {"maxEvaluations": "7"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "+7"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "007"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "-0"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "1e2"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "1.0"}})"},
      {&kFit, R"({"options": {"maxEvaluations": " 1"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "0x10"}})"},
      {&kFit, R"({"options": {"maxEvaluations": "4294967296"}})"},
      {&kFit, R"({"options": {"maxEvaluations": true}})"},
      {&kFit, R"({"options": {"maxEvaluations": [1]}})"},
      {&kSimulate, R"({"randomTargets": 3, "monteCarloRuns": "5"})"},
      {&kAll, R"({"i32": 2147483647, "s32": -2147483648, "sf32": "-2147483648"})"},
      {&kAll, R"({"i32": 2147483648})"},
      {&kAll, R"({"i32": -2147483649})"},
      {&kAll, R"({"i32": 2147483647.0})"},
      {&kAll, R"({"i32": 2147483648.0})"},
      {&kAll, R"({"i32": -2147483648.0})"},
      {&kAll, R"({"i32": 1e10})"},
      {&kAll, R"({"i32": "2147483648"})"},
      {&kAll, R"({"i32": "-2147483649"})"},
      {&kAll, R"({"i32": "\t1"})"},
      {&kAll, R"({"i32": "1\n"})"},
      {&kAll, R"({"i32": "+-1"})"},
      {&kAll, R"({"i32": "-"})"},
      {&kAll, R"({"i32": ""})"},
      {&kAll, R"({"u32": "4294967295", "f32": 4294967295})"},
      {&kAll, R"({"r_i32": [1, 2.0, "3", -4e0]})"},
      // 64-bit integers: numbers and decimal strings.
      {&kAll, R"({"i64": "9223372036854775807", "u64": "18446744073709551615"})"},
      {&kAll, R"({"i64": 9223372036854775807, "u64": 18446744073709551615})"},
      {&kAll, R"({"i64": "9223372036854775808"})"},
      {&kAll, R"({"i64": 9223372036854775808})"},
      {&kAll, R"({"i64": -9223372036854775808, "s64": "-9223372036854775808"})"},
      {&kAll, R"({"i64": -9223372036854775809})"},
      {&kAll, R"({"i64": "-9223372036854775809"})"},
      {&kAll, R"({"i64": 9223372036854775807.0})"},
      {&kAll, R"({"i64": 9.2233720368547748e18})"},
      {&kAll, R"({"i64": 1e18, "sf64": -1e18})"},
      {&kAll, R"({"i64": "1e18"})"},
      {&kAll, R"({"i64": " 5"})"},
      {&kAll, R"({"u64": 18446744073709551616})"},
      {&kAll, R"({"u64": 1.8446744073709552e19})"},
      {&kAll, R"({"u64": 9.2233720368547758e18})"},
      {&kAll, R"({"u64": "-1"})"},
      {&kAll, R"({"u64": -1})"},
      {&kAll, R"({"u64": -1.0})"},
      {&kAll, R"({"f64": "18446744073709551615", "r_u64": ["1", 2, 3.0]})"},
      {&kAll, R"({"r_i64": ["-9223372036854775808", 9007199254740993]})"},
      // Bools.
      {&kFit, R"({"includeResiduals": true})"},
      {&kFit, R"({"includeResiduals": false})"},
      {&kFit, R"({"includeResiduals": 1})"},
      {&kFit, R"({"includeResiduals": 0})"},
      {&kFit, R"({"includeResiduals": "2"})"},
      {&kFit, R"({"includeResiduals": tru})"},
      {&kFit, R"({"includeResiduals": True})"},
      {&kAll, R"({"r_b": [true, false, true]})"},
      // Enums by name or number.
      {&kFit, R"({"options": {"solver": "CLOSED_FORM"}})"},
      {&kFit, R"({"options": {"solver": 1}})"},
      {&kFit, R"({"options": {"solver": 1.0}})"},
      {&kFit, R"({"options": {"solver": "1"}})"},
      {&kFit, R"({"options": {"solver": 7}})"},
      {&kFit, R"({"options": {"solver": -7}})"},
      {&kFit, R"({"options": {"solver": "7"}})"},
      {&kFit, R"({"options": {"solver": 1.5}})"},
      {&kFit, R"({"options": {"solver": 2147483648}})"},
      {&kFit, R"({"options": {"solver": "closed_form"}})"},
      {&kFit, R"({"options": {"solver": "closedForm"}})"},
      {&kFit, R"({"options": {"solver": "CLOSED_FORM "}})"},
      {&kFit, R"({"options": {"solver": "BOGUS"}})"},
      {&kFit, R"({"options": {"solver": true}})"},
      {&kFit, R"({"options": {"solver": ["CLOSED_FORM"]}})"},
      {&kSimulate, R"({"smoother": "RTS_SMOOTHER", "fit": {"input": "RAW"}})"},
      {&kAll, R"({"r_color": ["RED", 2, "1", 9]})"},
      {&kAll, R"({"r_color": ["RED", "bogus"]})"},
      // Strings: escapes, UTF-8, surrogates.
      {&kFit, R"({"tracks": [{"targetId": "T1 \"quoted\" \\ \/ \b\f\n\r\t"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\u00e9\u4e2d\ud83d\ude00 é中😀"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "a\u0000b"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\ud83d"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\ude00"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\ud83d\u0041"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\u12"}]})"},
      {&kFit, R"({"tracks": [{"targetId": "\uZZZZ"}]})"},
      {&kFit, "{\"tracks\": [{\"targetId\": \"\xff\"}]}"},
      {&kFit, "{\"tracks\": [{\"targetId\": \"\xc3\"}]}"},
      {&kFit, "{\"tracks\": [{\"targetId\": \"\xed\xa0\x80\"}]}"},  // a surrogate in UTF-8
      {&kFit, "{\"tracks\": [{\"targetId\": \"\xc0\xaf\"}]}"},      // overlong
      {&kFit, R"({"tracks": [{"targetId": 1}]})"},
      {&kFit, R"({"tracks": [{"targetId": ["x"]}]})"},
      {&kAll, R"({"r_str": ["a", "", "b"]})"},
      // Messages and repeated fields given the wrong JSON type.
      {&kFit, R"({"nominal": 1})"},
      {&kFit, R"({"nominal": "x"})"},
      {&kFit, R"({"nominal": []})"},
      {&kFit, R"({"nominal": true})"},
      {&kFit, R"({"tracks": [1]})"},
      {&kFit, R"({"tracks": ["x"]})"},
      {&kFit, R"({"tracks": "x"})"},
      {&kFit, R"({"tracks": true})"},
      {&kFit, R"({"tracks": [{"rangeM": "x"}]})"},
      {&kFit, R"({"tracks": [{"rangeM": {"a": 1}}]})"},
      {&kAll, R"({"str": ["x"]})"},
      {&kAll, R"({"r_i32": {"x": 1}})"},
      // Broken and truncated JSON; trailing garbage.
      {&kFit, ""},
      {&kFit, "   "},
      {&kFit, "{"},
      {&kFit, "}"},
      {&kFit, "{}"},
      {&kFit, " \n\t{}\r\n "},
      {&kFit, "{} x"},
      {&kFit, "{}{}"},
      {&kFit, "{} {"},
      {&kFit, "{}}"},
      {&kFit, "{},"},
      {&kFit, "null"},
      {&kFit, "[]"},
      {&kFit, "[{}]"},
      {&kFit, R"("x")"},
      {&kFit, "1"},
      {&kFit, "true"},
      {&kFit, R"({"tracks": [{"rangeM": [1)"},
      {&kFit, R"({"tracks": [{"rangeM": [1, 2]})"},
      {&kFit, R"({"tracks": [{"rangeM": [1, 2]}])"},
      {&kFit, R"({"tracks": [{"targetId": "abc)"},
      {&kFit, R"({"tracks": [{"targetId": "abc\)"},
      {&kFit, R"({"tracks": [{"rangeM": [1,, 2]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [1 2]}]})"},
      {&kFit, R"({"tracks": [{"rangeM": [,1]}]})"},
      {&kFit, R"({"nominal" {}})"},
      {&kFit, R"({"nominal": {},, "tracks": []})"},
      {&kFit, R"({"nominal": {} "tracks": []})"},
      {&kFit, R"({, "nominal": {}})"},
      {&kFit, R"({"nominal": })"},
      {&kFit, R"({"nominal"})"},
      {&kFit, R"({"nominal": {]})"},
      {&kFit, R"({"nominal": [}})"},
      {&kFit, R"({"includeResiduals": nul})"},
      {&kFit, R"({"includeResiduals": truex})"},
      {&kFit, R"({"includeResiduals": true false})"},
      {&kFit, "\xef\xbb\xbf{}"},  // a byte order mark
      {&kFit, "{}\xef\xbb\xbf"},
      {&kFit, "{\"nominal\": {}}\x00"},
      {&kFit, "\xff"},
      // Nesting depth: protobuf allows 100 objects, the root included.
      {&kAll, Nested(99)},
      {&kAll, Nested(100)},
      {&kAll, Nested(101)},
      {&kAll, Nested(300)},
  };
  return cases;
}

TEST(FastJsonTable, MalformedAndTrickyInputsAgreeWithProtobuf) {
  for (const Case& c : AgreementCases()) {
    EXPECT_TRUE(Agree(*c.prototype, c.json));
  }
}

// Where ParseJson is stricter than protobuf 3.21 (api/json/json.h): protobuf accepts these and
// ParseJson refuses them, naming the field.
struct Stricter {
  const Message* prototype;
  std::string json;
  std::string error_prefix;  // what ParseJson's message starts with
};

std::vector<Stricter> StricterCases() {
  return {
      // Not JSON (RFC 8259) at all.
      {&kFit, R"({"tracks": [{"rangeM": [1,]}]})", "tracks[0].range_m[1]: invalid JSON at byte "},
      {&kFit, R"({"nominal": {},})", "invalid JSON at byte "},
      {&kFit, R"({tracks: []})", "invalid JSON at byte "},
      {&kFit, R"({'tracks': []})", "invalid JSON at byte "},
      {&kFit, R"({"tracks": [{"targetId": 'x'}]})", "tracks[0].target_id: invalid JSON"},
      {&kFit, R"({"tracks": [{"targetId": "a\qb"}]})", "tracks[0].target_id: invalid JSON"},
      {&kFit, "{\"tracks\": [{\"targetId\": \"a\x01\"}]}", "invalid JSON: "},
      {&kFit, R"({"nominal": {"epsilonRad": 5.}})", "nominal.epsilon_rad: invalid number"},
      {&kFit, R"({"nominal": {"epsilonRad": -.5}})", "nominal.epsilon_rad: invalid"},
      {&kFit, R"({"nominal": {"epsilonRad": 00.5}})", "nominal.epsilon_rad: invalid number"},
      {&kFit, R"({"nominal": {"epsilonRad": 0x1.8}})", "nominal.epsilon_rad: invalid number"},
      // Outside the proto3 JSON mapping: bools are true or false.
      {&kFit, R"({"includeResiduals": "true"})",
       "include_residuals: expected true or false, got the string \"true\""},
      {&kFit, R"({"includeResiduals": "yes"})", "include_residuals: expected true or false"},
      // A repeated field is an array of non-null values; protobuf drops a null element, wraps a
      // scalar or object into one element and flattens nested arrays.
      {&kFit, R"({"tracks": [{"rangeM": [1, null, 2]}]})", "tracks[0].range_m[1]: null is not"},
      {&kFit, R"({"tracks": [null]})", "tracks[0]: null is not allowed"},
      {&kFit, R"({"tracks": [{"rangeM": 1}]})", "tracks[0].range_m: expected an array"},
      {&kFit, R"({"tracks": {}})", "tracks: expected an array, got an object"},
      {&kAll, R"({"r_str": "x"})", "r_str: expected an array"},
      {&kFit, R"({"tracks": [{"rangeM": [[1]]}]})",
       "tracks[0].range_m[0]: expected a number, got an array"},
      {&kFit, R"({"tracks": [[]]})", "tracks[0]: expected an object, got an array"},
      // An empty key, which protobuf ignores with a null value inside an array's element (and
      // refuses elsewhere).
      {&kFit, R"({"tracks": [{"": null}]})", R"(tracks[0][""]: unknown field)"},
      // A field given twice in one object, by one name or both: protobuf keeps the later value.
      {&kFit, R"({"nominal": {"betaARad": 1, "beta_a_rad": 2}})",
       "nominal.beta_a_rad: given twice"},
      {&kFit, R"({"nominal": {"tauRad": 1}, "nominal": {"epsilonRad": 2}})",
       "nominal: given twice"},
      {&kFit, R"({"tracks": [{"rangeM": [1]}], "tracks": [{"rangeM": [2]}]})",
       "tracks: given twice"},
      {&kFit, R"({"includeResiduals": true, "include_residuals": false})",
       "include_residuals: given twice"},
      {&kAll, R"({"rI32": [1], "r_i32": [2]})", "r_i32: given twice"},
      {&kAll, R"({"i32": 1, "i32": null})", "i32: given twice"},
      {&kAll, R"({"child": {"i32": 1}, "child": null})", "child: given twice"},
      {&kAll, R"({"str": "x", "str": null})", "str: given twice"},
  };
}

TEST(FastJsonTable, StricterThanProtobufWhereDocumented) {
  for (const Stricter& c : StricterCases()) {
    SCOPED_TRACE(c.json);
    const Outcome reference = Protobuf(*c.prototype, c.json);
    EXPECT_TRUE(reference.ok) << "protobuf refuses it too now: " << reference.error;
    const Outcome fast = Fast(*c.prototype, c.json);
    ASSERT_FALSE(fast.ok);
    EXPECT_EQ(fast.error.rfind(c.error_prefix, 0), 0u) << fast.error;
  }
}

// The messages name the field path in proto field names and the reason.
TEST(FastJsonErrors, NameTheFieldAndTheReason) {
  const std::pair<std::string, std::string> cases[] = {
      {R"({"tracks": [{"timeS": [0]}, {"foo": 1}]})", "tracks[1].foo: unknown field"},
      {R"({"tracs": []})", "tracs: unknown field"},
      {R"({"nominal": {"tau\nRad": 1}})", R"(nominal["tau\u000aRad"]: unknown field)"},
      {R"({"tracks": [{"sinPhiB": [0.1, "x"]}]})", R"(tracks[0].sin_phi_b[1]: invalid number "x")"},
      {R"({"tracks": [{"sinPhiB": [0.1, true]}]})",
       R"(tracks[0].sin_phi_b[1]: expected a number, got true)"},
      {R"({"tracks": [{"sinPhiB": [0.1, "1e9999"]}]})",
       R"(tracks[0].sin_phi_b[1]: invalid number "1e9999")"},
      {R"({"tracks": [{"sinPhiB": [0.1, 1e9999]}]})",
       R"(tracks[0].sin_phi_b[1]: the number "1e9999" exceeds a double's range)"},
      {R"({"options": {"maxEvaluations": 4294967296}})",
       "options.max_evaluations: 4294967296 is out of range for uint32"},
      {R"({"options": {"maxEvaluations": 2.5}})",
       "options.max_evaluations: expected an integer, got 2.5"},
      {R"({"options": {"solver": "BOGUS"}})",
       R"(options.solver: unknown value "BOGUS" of enum radalign.v1.Solver)"},
      {R"({"nominal": []})", "nominal: expected an object, got an array"},
      {R"({"tracks": [{"targetId": 7}]})",
       "tracks[0].target_id: expected a string, got the number 7"},
      {"[1]", "the top level must be a JSON object (radalign.v1.FitRequest)"},
      {"", "invalid JSON: empty input"},
      {"{} {}", "invalid JSON at byte 3: trailing content after the top-level object"},
      // simdjson reports these two at byte 0 as one error; the message tells which, and where.
      {"{}x", "invalid JSON at byte 2: trailing content after the top-level object"},
      {R"({"targetId": "}\"{"} x)",
       "invalid JSON at byte 21: trailing content after the top-level object"},
      {R"({"tracks": [)",
       "invalid JSON: truncated JSON (the input ends inside 2 objects or arrays)"},
      {R"({"nominal": 1)",
       "invalid JSON: truncated JSON (the input ends inside 1 object or array)"},
  };
  for (const auto& [json, want] : cases) {
    const auto parsed = ParseJsonAs<v1::FitRequest>(json);
    ASSERT_FALSE(parsed.ok()) << json;
    EXPECT_EQ(parsed.error().code, ErrorCode::kInvalidArgument);
    EXPECT_EQ(parsed.error().message, want) << json;
  }
  const auto truncated = ParseJsonAs<v1::FitRequest>(R"({"tracks": [{"rangeM": [1, 2)");
  ASSERT_FALSE(truncated.ok());
  EXPECT_NE(truncated.error().message.find("truncated JSON"), std::string::npos)
      << truncated.error().message;
  const auto deep = ParseJsonAs<test::AllTypes>(Nested(101));
  ASSERT_FALSE(deep.ok());
  EXPECT_NE(deep.error().message.find("more than 100 nested objects"), std::string::npos)
      << deep.error().message;
}

// A failed parse leaves the message empty; a successful one replaces what was there.
TEST(FastJsonErrors, ParseJsonReplacesTheMessage) {
  v1::FitRequest request;
  request.set_include_residuals(true);
  EXPECT_TRUE(ParseJson(R"({"nominal": {"tauRad": 1}, "bogus": 1})", &request).has_value());
  EXPECT_EQ(request.ByteSizeLong(), 0u);
  request.set_include_residuals(true);
  EXPECT_FALSE(ParseJson(R"({"nominal": {"tauRad": 1}})", &request).has_value());
  EXPECT_FALSE(request.include_residuals());
  EXPECT_EQ(request.nominal().tau_rad(), 1.0);
}

// "-0" is the integer zero to protobuf's tokenizer, so +0.0 in a double field; "-0.0" keeps its
// sign.
TEST(FastJsonNumbers, NegativeZeroAsProtobufReadsIt) {
  const std::string json = R"({"nominal": {"tauRad": -0, "epsilonRad": -0.0},)"
                           R"( "tracks": [{"rangeM": [-0, -0.0, -0e0]}]})";
  const auto parsed = ParseJsonAs<v1::FitRequest>(json);
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  EXPECT_FALSE(std::signbit(parsed->nominal().tau_rad()));
  EXPECT_TRUE(std::signbit(parsed->nominal().epsilon_rad()));
  EXPECT_FALSE(std::signbit(parsed->tracks(0).range_m(0)));
  EXPECT_TRUE(std::signbit(parsed->tracks(0).range_m(1)));
  EXPECT_TRUE(std::signbit(parsed->tracks(0).range_m(2)));
  const Outcome reference = Protobuf(kFit, json);
  ASSERT_TRUE(reference.ok);
  EXPECT_EQ(parsed->SerializeAsString(), reference.message->SerializeAsString());
}

// Tokens that are not JSON numbers (protobuf takes "01.5" and "1."; README: JSON), after a good
// one in a column with and without spaces: refused, and the error names the element, whichever
// reader met them first.
TEST(FastJsonNumbers, MalformedColumnTokensNameTheElement) {
  for (const char* token :
       {"01.5", "1.", ".5", "1.2.3", "--1", "-", "+1", "1-", "0x1", "1e", "00", "-01", "1.5."}) {
    for (const char* format :
         {R"({"tracks": [{"rangeM": [2.5,%s]}]})", R"({"tracks": [{"rangeM": [ 2.5 , %s ]}]})"}) {
      char json[128];
      std::snprintf(json, sizeof json, format, token);
      const auto parsed = ParseJsonAs<v1::FitRequest>(json);
      ASSERT_FALSE(parsed.ok()) << json;
      EXPECT_NE(parsed.error().message.find("tracks[0].range_m[1]"), std::string::npos)
          << json << ": " << parsed.error().message;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Randomly mutated documents. Whatever ParseJson accepts, protobuf accepts with the same message;
// whatever protobuf accepts and ParseJson refuses is outside strict JSON or one of the documented
// stricter rules.

bool IsStrictJson(const std::string& text) {
  simdjson::dom::parser parser;
  return parser.parse(text).error() == simdjson::SUCCESS;
}

bool IsDocumentedStricterRule(const std::string& error) {
  for (const std::string_view rule :
       {"null is not allowed as an element", "null is not a number", "expected an array",
        "expected true or false, got the string", "got an array", "[\"\"]: unknown field",
        "given twice in one object"}) {
    if (error.find(rule) != std::string::npos) return true;
  }
  return false;
}

// Byte edits, mostly breaking the syntax.
void MutateBytes(RandomMessages& random, std::string* json) {
  static constexpr std::string_view kAlphabet = "{}[],:\" \\-+.0123456789eEnulltruefalseNaIy'x";
  const std::size_t at = random.Int(0, json->size() - 1);
  const char c = kAlphabet[random.Int(0, kAlphabet.size() - 1)];
  switch (random.Int(0, 4)) {
    case 0:
      json->erase(at, 1);
      break;
    case 1:
      json->insert(at, 1, c);
      break;
    case 2:
      (*json)[at] = c;
      break;
    case 3:
      json->resize(at);  // truncated
      break;
    default: {  // a span repeated, e.g. a key or an element given twice
      const std::size_t length = random.Int(1, std::min<std::size_t>(24, json->size() - at));
      json->insert(at, json->substr(at, length));
    }
  }
}

// Values that probe the conversions.
constexpr std::string_view kValues[] = {"0",
                                        "-0",
                                        "1",
                                        "-1",
                                        "1.5",
                                        "1e2",
                                        "-2.5e-3",
                                        "1e400",
                                        "1e-400",
                                        "2147483648",
                                        "-2147483649",
                                        "4294967296",
                                        "9223372036854775808",
                                        "18446744073709551616",
                                        "123456789012345678901234567890",
                                        "0.1000000000000000055511151231257827",
                                        "\"NaN\"",
                                        "\"Infinity\"",
                                        "\"-Infinity\"",
                                        "\"1\"",
                                        "\"-1\"",
                                        "\"+1\"",
                                        "\"1.5\"",
                                        "\"1e2\"",
                                        "\"x\"",
                                        "\"\"",
                                        "\"AQID\"",
                                        "\"RED\"",
                                        "\"CLOSED_FORM\"",
                                        "\"RTS_SMOOTHER\"",
                                        "\"true\"",
                                        "\"2020-01-01T00:00:00Z\"",
                                        "\"1s\"",
                                        "null",
                                        "true",
                                        "false",
                                        "[]",
                                        "{}",
                                        "[1]",
                                        "[null]",
                                        "[\"x\"]",
                                        "[{}]",
                                        "{\"a\": 1}"};

// Token edits that keep the JSON well formed: a scalar value replaced, or a member inserted with
// a field name of the schema (either form), a misspelt one, or a key given twice.
void MutateTokens(RandomMessages& random, const Descriptor& root, std::string* json) {
  std::vector<std::size_t> scalars, objects;
  char previous = 0;
  bool in_string = false;
  for (std::size_t i = 0; i < json->size(); ++i) {
    const char c = (*json)[i];
    if (in_string) {
      if (c == '\\') ++i;
      if (c == '"') in_string = false;
      continue;
    }
    if (c == ' ' || c == '\n') continue;
    if ((previous == ':' || previous == '[' || previous == ',') && c != '{' && c != '[' &&
        c != ']') {
      scalars.push_back(i);
    }
    if (c == '{') objects.push_back(i + 1);
    if (c == '"') in_string = true;
    previous = c;
  }
  const std::string_view value = kValues[random.Int(0, std::size(kValues) - 1)];
  if (!scalars.empty() && random.Int(0, 1) == 0) {
    const std::size_t at = scalars[random.Int(0, scalars.size() - 1)];
    std::size_t end = at;
    if ((*json)[at] == '"') {
      for (++end; end < json->size() && (*json)[end] != '"'; ++end) {
        if ((*json)[end] == '\\') ++end;
      }
      ++end;
    } else {
      while (end < json->size() &&
             std::string_view(",]} \n").find((*json)[end]) == std::string_view::npos) {
        ++end;
      }
    }
    json->replace(at, end - at, value);
    return;
  }
  if (objects.empty()) return;
  // A field name from anywhere in the schema: the member may land in any object.
  std::vector<std::string> names = {"nope", "tracs"};
  const google::protobuf::FileDescriptor* file = root.file();
  for (int m = 0; m < file->message_type_count(); ++m) {
    for (int f = 0; f < file->message_type(m)->field_count(); ++f) {
      names.push_back(file->message_type(m)->field(f)->name());
      names.push_back(file->message_type(m)->field(f)->json_name());
    }
  }
  const std::string& name = names[random.Int(0, names.size() - 1)];
  const std::size_t at = objects[random.Int(0, objects.size() - 1)];
  const bool empty_object = at < json->size() && (*json)[at] == '}';
  json->insert(at, "\"" + name + "\": " + std::string(value) + (empty_object ? "" : ", "));
}

TEST(FastJsonFuzz, MutatedDocumentsNeverDisagreeBeyondTheDocumentedRules) {
  RandomMessages random(77);
  std::vector<std::pair<const Message*, std::string>> seeds;
  for (const Case& c : AgreementCases()) seeds.emplace_back(c.prototype, c.json);
  for (const Message* prototype : EveryMessageType()) {
    for (int i = 0; i < 5; ++i) {
      std::unique_ptr<Message> m(prototype->New());
      random.Fill(m.get(), 1);
      for (const std::string& json : Printed(*m)) seeds.emplace_back(prototype, json);
    }
  }
  int both_accept = 0, both_refuse = 0, only_protobuf = 0;
  constexpr int kMutants = 8000;
  for (int n = 0; n < kMutants; ++n) {
    const auto& [prototype, seed] = seeds[random.Int(0, seeds.size() - 1)];
    std::string json = seed;
    for (int edits = random.Int(1, 2); edits > 0 && !json.empty(); --edits) {
      if (random.Int(0, 3) == 0) {
        MutateBytes(random, &json);
      } else {
        MutateTokens(random, *prototype->GetDescriptor(), &json);
      }
    }
    const Outcome fast = Fast(*prototype, json);
    const Outcome reference = Protobuf(*prototype, json);
    if (fast.ok) {
      ASSERT_TRUE(reference.ok) << "only ParseJson accepts " << json;
      ASSERT_TRUE(SameMessage(*fast.message, *reference.message)) << json;
      ++both_accept;
    } else if (!reference.ok) {
      ++both_refuse;
    } else {
      ++only_protobuf;
      EXPECT_TRUE(!IsStrictJson(json) || IsDocumentedStricterRule(fast.error))
          << "only protobuf accepts " << json << "\n  ParseJson: " << fast.error;
    }
  }
  // The mutations must exercise both sides, or the comparison says little.
  EXPECT_GT(both_accept, kMutants / 20);
  EXPECT_GT(both_refuse, kMutants / 20);
  std::printf("mutants: %d both accept, %d both refuse, %d only protobuf accepts\n", both_accept,
              both_refuse, only_protobuf);
}

}  // namespace
}  // namespace radalign::api
