// Reads the shared vectors (../shared/vectors) into core types for the tests. JSON is parsed with
// protobuf's Struct mapping, so the tests need no JSON library of their own.
#pragma once

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>

#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "radalign/core/fit.h"
#include "radalign/core/frames.h"

namespace radalign::testing {

// core::Fit with FitOptions::include_residuals set, as the tests call it (rows or column views).
template <class Tracks>
core::StatusOr<core::FitSummary> FitWith(const core::Orientation& nominal, const Tracks& tracks,
                                         core::FitOptions options, bool include_residuals) {
  options.include_residuals = include_residuals;
  return core::Fit(nominal, tracks, options);
}

#ifdef RADALIGN_VECTORS_DIR
inline std::string VectorPath(const std::string& name) {
  return std::string(RADALIGN_VECTORS_DIR) + "/" + name;
}
#endif

inline google::protobuf::Value LoadJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::stringstream text;
  text << in.rdbuf();
  google::protobuf::Value value;
  const auto status = google::protobuf::util::JsonStringToMessage(text.str(), &value);
  if (!status.ok()) throw std::runtime_error(path + ": " + status.ToString());
  return value;
}

inline const google::protobuf::Value& Field(const google::protobuf::Value& v,
                                            const std::string& k) {
  const auto& fields = v.struct_value().fields();
  const auto it = fields.find(k);
  if (it == fields.end()) throw std::runtime_error("missing field " + k);
  return it->second;
}

inline double Number(const google::protobuf::Value& v, const std::string& k) {
  return Field(v, k).number_value();
}

inline std::vector<double> Numbers(const google::protobuf::Value& v, const std::string& k) {
  std::vector<double> out;
  for (const auto& e : Field(v, k).list_value().values()) out.push_back(e.number_value());
  return out;
}

inline core::Orientation OrientationOf(const google::protobuf::Value& v) {
  return {Number(v, "epsilonRad"), Number(v, "tauRad"), Number(v, "betaARad"),
          Number(v, "epsilonARad")};
}

inline core::AngleBias BiasOf(const google::protobuf::Value& v) {
  return {Number(v, "epsilonRad"), Number(v, "tauRad"), Number(v, "betaARad")};
}

inline core::Vec3 Vec3Of(const google::protobuf::Value& v, const std::string& k) {
  const std::vector<double> x = Numbers(v, k);
  return {x.at(0), x.at(1), x.at(2)};
}

// A fit_*.json case: the request's tracks as core types.
struct FitCase {
  google::protobuf::Value json;
  core::Orientation nominal;
  std::vector<core::FitTrack> tracks;
  const google::protobuf::Value& expected() const { return Field(json, "expected"); }
};

inline FitCase LoadFitCaseFile(const std::string& path) {
  FitCase c;
  c.json = LoadJson(path);
  const auto& request = Field(c.json, "request");
  c.nominal = OrientationOf(Field(request, "nominal"));
  for (const auto& t : Field(request, "tracks").list_value().values()) {
    core::FitTrack track;
    track.target_id = Field(t, "targetId").string_value();
    track.time_s = Numbers(t, "timeS");
    const auto range = Numbers(t, "rangeM"), u = Numbers(t, "sinPhiB"), v = Numbers(t, "sinPhiH");
    const auto n = Numbers(t, "refNorthM"), up = Numbers(t, "refUpM"), e = Numbers(t, "refEastM");
    for (std::size_t k = 0; k < range.size(); ++k) {
      track.radar.push_back({range[k], u[k], v[k]});
      track.reference_m.emplace_back(n.at(k), up.at(k), e.at(k));
    }
    c.tracks.push_back(std::move(track));
  }
  return c;
}

#ifdef RADALIGN_VECTORS_DIR
inline FitCase LoadFitCase(const std::string& name) { return LoadFitCaseFile(VectorPath(name)); }
#endif

}  // namespace radalign::testing
