// In-process costs of one Fit request in the service's stages, without a transport: decode (JSON
// or binary protobuf to FitRequest), compute (api::Fit = validation, conversion to core, the fit,
// conversion back; and its parts), encode (FitResponse to JSON or binary). BENCHMARKS.md "Service
// load" sets these beside the server's radalign_request_stage_seconds under load.
//
// api::CheckWire's two scans (api/wire_check.h) beside the binary parse: the one that every
// parsed gRPC request gets (kWideVarints) and the one for bytes that protobuf refused
// (kEveryFault), on the requests below and on 100,000 tracks of 3 samples.
//
// Requests: 1200 = the request of ../shared/vectors/fit_noisy_raw.json; 100000 = the paper's
// scenario at 250 Hz over 100.004 s, run 0's fitRequest from api::Simulate (bench/make_requests.py
// makes the same request through the CLI).
#include <benchmark/benchmark.h>
#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "api/alignment_api.h"
#include "api/json/json.h"
#include "api/wire_check.h"
#include "radalign/core/fit.h"
#include "radalign/v1/alignment.pb.h"

namespace {

namespace api = radalign::api;
namespace core = radalign::core;
namespace v1 = radalign::v1;

[[noreturn]] void Die(const std::string& message) {
  std::fprintf(stderr, "radalign_bench_api: %s\n", message.c_str());
  std::exit(1);
}

std::string VectorRequestJson() {
  const std::string path = std::string(RADALIGN_VECTORS_DIR) + "/fit_noisy_raw.json";
  std::ifstream in(path);
  if (!in) Die("cannot open " + path);
  std::stringstream text;
  text << in.rdbuf();
  google::protobuf::Value file;
  if (!google::protobuf::util::JsonStringToMessage(text.str(), &file).ok()) Die(path);
  std::string request;
  google::protobuf::util::MessageToJsonString(file.struct_value().fields().at("request"), &request);
  return request;
}

v1::FitRequest LargeRequest() {
  v1::SimulateRequest simulate = api::PaperScenario(1);
  simulate.set_rate_hz(250.0);
  simulate.set_duration_s(100.004);  // 25,001 samples a target; the filter's track has 25,000
  simulate.clear_report_times_s();
  simulate.set_include_tracks(false);
  auto response = api::Simulate(simulate);
  if (!response.ok()) Die("simulate: " + response.error().message);
  return response->fit_request();
}

// One request in every form the stages see.
struct Request {
  std::string json;
  std::string binary;
  v1::FitRequest message;
  v1::FitResponse response;
};

const Request& Get(std::int64_t samples) {
  static std::map<std::int64_t, Request> requests;
  auto it = requests.find(samples);
  if (it != requests.end()) return it->second;
  Request r;
  if (samples == 1200) {
    r.json = VectorRequestJson();
    auto parsed = api::ParseJsonAs<v1::FitRequest>(r.json);
    if (!parsed.ok()) Die(parsed.error().message);
    r.message = *parsed;
  } else if (samples == 100000) {
    r.message = LargeRequest();
    auto json = api::PrintJson(r.message, api::JsonStyle::kCompact);
    if (!json.ok()) Die(json.error().message);
    r.json = *json;
  } else {
    Die("no request of " + std::to_string(samples) + " samples");
  }
  r.message.SerializeToString(&r.binary);
  auto response = api::Fit(r.message);
  if (!response.ok()) Die(response.error().message);
  if (response->samples() != samples) Die("request has " + std::to_string(response->samples()));
  r.response = *response;
  return requests.emplace(samples, std::move(r)).first->second;
}

void Bytes(benchmark::State& state, std::size_t bytes) {
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * bytes));
  state.counters["bytes"] = static_cast<double>(bytes);
}

void BM_DecodeJson(benchmark::State& state) {  // the API layer's parser (what HTTP uses)
  const Request& r = Get(state.range(0));
  for (auto _ : state) {
    v1::FitRequest message;
    auto error = api::ParseJson(r.json, &message);
    benchmark::DoNotOptimize(error);
  }
  Bytes(state, r.json.size());
}

void BM_DecodeJsonProtobuf(benchmark::State& state) {  // protobuf 3.21's own, for reference
  const Request& r = Get(state.range(0));
  for (auto _ : state) {
    v1::FitRequest message;
    auto status = google::protobuf::util::JsonStringToMessage(r.json, &message);
    benchmark::DoNotOptimize(status);
  }
  Bytes(state, r.json.size());
}

void BM_DecodeBinary(benchmark::State& state) {  // what gRPC's deserializer does
  const Request& r = Get(state.range(0));
  for (auto _ : state) {
    v1::FitRequest message;
    benchmark::DoNotOptimize(message.ParseFromString(r.binary));
  }
  Bytes(state, r.binary.size());
}

void BM_DecodeBinaryChecked(benchmark::State& state) {  // what the server's DecodeBinary does
  const Request& r = Get(state.range(0));
  for (auto _ : state) {
    v1::FitRequest message;
    benchmark::DoNotOptimize(message.ParseFromString(r.binary));
    benchmark::DoNotOptimize(
        api::CheckWire(r.binary, *v1::FitRequest::descriptor(), api::WireScan::kWideVarints));
  }
  Bytes(state, r.binary.size());
}

api::WireScan Scan(std::int64_t every_fault) {
  return every_fault != 0 ? api::WireScan::kEveryFault : api::WireScan::kWideVarints;
}

void BM_CheckWire(benchmark::State& state) {
  const Request& r = Get(state.range(0));
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        api::CheckWire(r.binary, *v1::FitRequest::descriptor(), Scan(state.range(1))));
  }
  Bytes(state, r.binary.size());
}

// The most fields for the bytes: 100,000 tracks of 3 samples (values that need not fit).
const std::string& ManyTracksBinary() {
  static const std::string binary = [] {
    v1::FitRequest request;
    for (int i = 0; i < 100'000; ++i) {
      v1::Track& track = *request.add_tracks();
      track.set_target_id(std::to_string(i));
      for (int k = 0; k < 3; ++k) {
        for (auto* column :
             {track.mutable_time_s(), track.mutable_range_m(), track.mutable_sin_phi_b(),
              track.mutable_sin_phi_h(), track.mutable_ref_north_m(), track.mutable_ref_up_m(),
              track.mutable_ref_east_m()}) {
          column->Add(k);
        }
      }
    }
    request.mutable_options()->set_max_evaluations(100);
    return request.SerializeAsString();
  }();
  return binary;
}

void BM_DecodeBinaryManyTracks(benchmark::State& state) {
  const std::string& binary = ManyTracksBinary();
  for (auto _ : state) {
    v1::FitRequest message;
    benchmark::DoNotOptimize(message.ParseFromString(binary));
  }
  Bytes(state, binary.size());
}

void BM_CheckWireManyTracks(benchmark::State& state) {
  const std::string& binary = ManyTracksBinary();
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        api::CheckWire(binary, *v1::FitRequest::descriptor(), Scan(state.range(0))));
  }
  Bytes(state, binary.size());
}

void BM_Validate(benchmark::State& state) {
  const Request& r = Get(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(api::ValidateFitRequest(r.message));
}

void BM_ApiFit(benchmark::State& state) {  // validate, convert, core, convert: the compute stage
  const Request& r = Get(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(api::Fit(r.message));
}

void BM_CoreFit(benchmark::State& state) {  // core::Fit alone, on converted tracks
  const Request& r = Get(state.range(0));
  std::vector<core::FitTrack> tracks;
  for (const auto& t : r.message.tracks()) {
    core::FitTrack track;
    track.target_id = t.target_id();
    track.time_s.assign(t.time_s().begin(), t.time_s().end());
    for (int k = 0; k < t.time_s_size(); ++k) {
      track.radar.push_back({t.range_m(k), t.sin_phi_b(k), t.sin_phi_h(k)});
      track.reference_m.emplace_back(t.ref_north_m(k), t.ref_up_m(k), t.ref_east_m(k));
    }
    tracks.push_back(std::move(track));
  }
  const auto& n = r.message.nominal();
  const core::Orientation nominal{n.epsilon_rad(), n.tau_rad(), n.beta_a_rad(), n.epsilon_a_rad()};
  for (auto _ : state) {
    benchmark::DoNotOptimize(core::Fit(nominal, tracks, core::FitOptions{}));
  }
}

void BM_EncodeJson(benchmark::State& state) {
  const Request& r = Get(state.range(0));
  for (auto _ : state) {
    benchmark::DoNotOptimize(api::PrintJson(r.response, api::JsonStyle::kCompact));
  }
}

void BM_EncodeBinary(benchmark::State& state) {
  const Request& r = Get(state.range(0));
  for (auto _ : state) {
    std::string out;
    r.response.SerializeToString(&out);
    benchmark::DoNotOptimize(out);
  }
}

#define RADALIGN_SIZES Arg(1200)->Arg(100000)->ArgName("samples")->Unit(benchmark::kMicrosecond)
BENCHMARK(BM_DecodeJson)->RADALIGN_SIZES;
BENCHMARK(BM_DecodeJsonProtobuf)->RADALIGN_SIZES;
BENCHMARK(BM_DecodeBinary)->RADALIGN_SIZES;
BENCHMARK(BM_DecodeBinaryChecked)->RADALIGN_SIZES;
BENCHMARK(BM_CheckWire)
    ->ArgsProduct({{1200, 100000}, {0, 1}})
    ->ArgNames({"samples", "every_fault"})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DecodeBinaryManyTracks)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_CheckWireManyTracks)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("every_fault")
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Validate)->RADALIGN_SIZES;
BENCHMARK(BM_ApiFit)->RADALIGN_SIZES;
BENCHMARK(BM_CoreFit)->RADALIGN_SIZES;
BENCHMARK(BM_EncodeJson)->RADALIGN_SIZES;
BENCHMARK(BM_EncodeBinary)->RADALIGN_SIZES;

}  // namespace

BENCHMARK_MAIN();
