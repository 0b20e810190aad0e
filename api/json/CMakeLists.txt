# The JSON codec: proto3 JSON driven by the message descriptors (json.h), for the constructs of
# schema_support.h. Parse: number_reader (the text of numbers), descriptor_walker (simdjson
# On-Demand over the descriptors), thread_parser (the per-thread parser reuse). Print: json_print;
# a well-known type at the top level by protobuf (well_known_json).
add_library(radalign_json number_reader.cc descriptor_walker.cc thread_parser.cc json_print.cc
                          schema_support.cc well_known_json.cc)
add_library(radalign::json ALIAS radalign_json)
target_compile_features(radalign_json PUBLIC cxx_std_20)
target_link_libraries(radalign_json
  PUBLIC radalign::error protobuf::libprotobuf
  PRIVATE simdjson::simdjson radalign::warnings)
