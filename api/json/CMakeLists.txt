# proto3 JSON, driven by the message descriptors (json.h): parse with simdjson, print as protobuf.
add_library(radalign_json json.cc json_print.cc)
add_library(radalign::json ALIAS radalign_json)
target_compile_features(radalign_json PUBLIC cxx_std_20)
target_link_libraries(radalign_json
  PUBLIC radalign::error protobuf::libprotobuf
  PRIVATE simdjson::simdjson radalign::warnings)
