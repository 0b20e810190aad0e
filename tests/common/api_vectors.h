// The request of a shared vector file as a FitRequest, for the tests that link the API layer.
#pragma once

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <string>

#include "api/json/json.h"
#include "common/vectors.h"
#include "radalign/v1/alignment.pb.h"

namespace radalign::testing {

inline v1::FitRequest VectorRequest(const std::string& file) {
  const auto vector = LoadJson(VectorPath(file));
  std::string json;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(Field(vector, "request"), &json).ok());
  auto request = api::ParseJsonAs<v1::FitRequest>(json);
  EXPECT_TRUE(request.ok()) << request.error().message;
  return *request;
}

}  // namespace radalign::testing
