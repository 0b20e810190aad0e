// JSON speed of the API layer (issue 3, "JSON speed"): protobuf 3.21's util/json_util parser and
// printer against api::ParseJson and api::PrintJson, in MB/s of JSON text, with binary protobuf as
// the yardstick. Documents:
//   - fit_noisy_raw.json's request (../shared/vectors, 4 tracks x 300 samples, ~150 KB);
//   - a 100,000-sample FitRequest: run 0 of a simulation, 4 targets x 25,000 samples (~12 MB);
//   - the responses to them: a FitResponse with include_residuals and a SimulateResponse with
//     include_tracks (4 targets x 25,000 samples x 12 series);
// and, for scale, api::Fit on the 100,000-sample request.
// Results and the command are in BENCHMARKS.md ("JSON parse and print").
#include <benchmark/benchmark.h>
#include <google/protobuf/util/json_util.h>
#include <simdjson.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>

#include "api/alignment_api.h"
#include "api/json/json.h"
#include "radalign/v1/alignment.pb.h"

namespace {

namespace api = radalign::api;
namespace v1 = radalign::v1;

[[noreturn]] void Die(const std::string& what) {
  std::fprintf(stderr, "bench_json: %s\n", what.c_str());
  std::exit(1);
}

// The "request" object of a shared-vector file, as the bytes stand in the file.
std::string VectorRequest(const std::string& name) {
  const std::string path = std::string(RADALIGN_VECTORS_DIR) + "/" + name;
  std::ifstream in(path, std::ios::binary);
  if (!in) Die("cannot open " + path);
  std::stringstream text;
  text << in.rdbuf();
  simdjson::ondemand::parser parser;
  const simdjson::padded_string padded(text.str());
  simdjson::ondemand::document doc = parser.iterate(padded);
  simdjson::ondemand::object request;
  std::string_view raw;
  if (doc["request"].get_object().get(request) || request.raw_json().get(raw)) {
    Die("no request in " + path);
  }
  return std::string(raw);
}

// The paper's scenario, one run, at the rate that gives run 0's fit request `samples` samples in
// all (250 Hz over 100 s for 100,000), and the fit of that request with its residuals.
struct Large {
  v1::SimulateResponse simulated;
  v1::FitResponse fit;
};

const Large& LargeDocuments(int samples) {
  static const Large large = [samples] {
    v1::SimulateRequest request = api::PaperScenario(1);
    request.clear_report_times_s();
    // The forward filter's track starts at the second measurement: one more a target.
    request.set_rate_hz((samples / 4 + 1) / request.duration_s());
    api::Limits limits;
    auto simulated = api::Simulate(request, {}, limits);
    if (!simulated.ok()) Die("simulate: " + simulated.error().message);
    v1::FitRequest fit_request = simulated->fit_request();
    fit_request.set_include_residuals(true);
    auto fit = api::Fit(fit_request, limits);
    if (!fit.ok()) Die("fit: " + fit.error().message);
    return Large{*simulated, *fit};
  }();
  return large;
}

std::string ProtobufJson(const google::protobuf::Message& message) {
  std::string json;
  if (!google::protobuf::util::MessageToJsonString(message, &json).ok()) Die("print");
  return json;
}

void Bytes(benchmark::State& state, std::size_t size) {
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * size));
  state.counters["MB"] = static_cast<double>(size) / 1e6;
}

void ParseProtobuf(benchmark::State& state, const std::string* json) {
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  for (auto _ : state) {
    v1::FitRequest request;
    const auto status = google::protobuf::util::JsonStringToMessage(*json, &request, options);
    if (!status.ok()) state.SkipWithError("protobuf refused the document");
    benchmark::DoNotOptimize(request);
  }
  Bytes(state, json->size());
}

void ParseFast(benchmark::State& state, const std::string* json) {
  for (auto _ : state) {
    auto request = api::ParseJsonAs<v1::FitRequest>(*json);
    if (!request.ok()) state.SkipWithError("ParseJson refused the document");
    benchmark::DoNotOptimize(request);
  }
  Bytes(state, json->size());
}

// Binary protobuf of the same message; MB/s counts the JSON text's size, so the figure compares
// with the JSON parsers' as the time to get the same message.
void ParseBinary(benchmark::State& state, const std::string* json) {
  v1::FitRequest message;
  if (!google::protobuf::util::JsonStringToMessage(*json, &message).ok()) Die("parse");
  const std::string binary = message.SerializeAsString();
  for (auto _ : state) {
    v1::FitRequest request;
    if (!request.ParseFromString(binary)) state.SkipWithError("binary parse failed");
    benchmark::DoNotOptimize(request);
  }
  Bytes(state, json->size());
  state.counters["binary_MB"] = static_cast<double>(binary.size()) / 1e6;
}

void PrintProtobuf(benchmark::State& state, const google::protobuf::Message* message) {
  std::size_t size = 0;
  for (auto _ : state) {
    std::string json;
    if (!google::protobuf::util::MessageToJsonString(*message, &json).ok()) {
      state.SkipWithError("print failed");
    }
    size = json.size();
    benchmark::DoNotOptimize(json);
  }
  Bytes(state, size);
}

void PrintApi(benchmark::State& state, const google::protobuf::Message* message) {
  std::size_t size = 0;
  for (auto _ : state) {
    auto json = api::PrintJson(*message, api::JsonStyle::kCompact);
    if (!json.ok()) state.SkipWithError("print failed");
    size = json->size();
    benchmark::DoNotOptimize(json);
  }
  Bytes(state, size);
}

void SerializeBinary(benchmark::State& state, const google::protobuf::Message* message) {
  const std::size_t json_size = ProtobufJson(*message).size();
  for (auto _ : state) {
    std::string binary = message->SerializeAsString();
    benchmark::DoNotOptimize(binary);
  }
  Bytes(state, json_size);
}

// What the bytes are for: api::Fit on the parsed request, residuals included (the response
// that BM_Print*/fit_response_100k_residuals prints).
void FitApi(benchmark::State& state, const v1::FitRequest* request) {
  for (auto _ : state) {
    auto response = api::Fit(*request);
    if (!response.ok()) state.SkipWithError("fit failed");
    benchmark::DoNotOptimize(response);
  }
}

}  // namespace

int main(int argc, char** argv) {
  constexpr int kLargeSamples = 100'000;
  static const std::string file = VectorRequest("fit_noisy_raw.json");
  const Large& large = LargeDocuments(kLargeSamples);
  static const std::string large_request = ProtobufJson(large.simulated.fit_request());
  if (large.simulated.fit_request().tracks_size() != 4 ||
      large.simulated.fit_request().tracks(0).range_m_size() * 4 != kLargeSamples) {
    Die("the large request has " +
        std::to_string(large.simulated.fit_request().tracks(0).range_m_size()) +
        " samples a track, not " + std::to_string(kLargeSamples / 4));
  }

  const std::pair<const char*, const std::string*> requests[] = {
      {"fit_noisy_raw", &file}, {"fit_100k_samples", &large_request}};
  for (const auto& [name, json] : requests) {
    benchmark::RegisterBenchmark((std::string("BM_ParseProtobuf/") + name).c_str(), ParseProtobuf,
                                 json);
    benchmark::RegisterBenchmark((std::string("BM_ParseFast/") + name).c_str(), ParseFast, json);
    benchmark::RegisterBenchmark((std::string("BM_ParseBinary/") + name).c_str(), ParseBinary,
                                 json);
  }
  static v1::FitRequest large_fit_request = large.simulated.fit_request();
  large_fit_request.set_include_residuals(true);
  benchmark::RegisterBenchmark("BM_FitApi/fit_100k_samples", FitApi, &large_fit_request);
  const std::pair<const char*, const google::protobuf::Message*> responses[] = {
      {"fit_response_100k_residuals", &large.fit},
      {"simulate_response_100k_tracks", &large.simulated}};
  for (const auto& [name, message] : responses) {
    benchmark::RegisterBenchmark((std::string("BM_PrintProtobuf/") + name).c_str(), PrintProtobuf,
                                 message);
    benchmark::RegisterBenchmark((std::string("BM_PrintApi/") + name).c_str(), PrintApi, message);
    benchmark::RegisterBenchmark((std::string("BM_SerializeBinary/") + name).c_str(),
                                 SerializeBinary, message);
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
}
