# The API layer (api/): validation, proto <-> core conversion, orchestration.
radalign_add_test(api_test api_test.cc)
target_link_libraries(api_test PRIVATE radalign::api)

# api::ParseJson against protobuf's JSON parser, on alignment.proto and on a test schema with
# every kind of field.
add_library(radalign_json_test_types STATIC json_test_types.proto)
add_library(radalign::json_test_types ALIAS radalign_json_test_types)
target_link_libraries(radalign_json_test_types PUBLIC protobuf::libprotobuf)
target_include_directories(radalign_json_test_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET radalign_json_test_types LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
radalign_add_test(fast_json_test fast_json_test.cc)
target_link_libraries(fast_json_test PRIVATE radalign::api radalign::json_test_types
                                             simdjson::simdjson)

# api::EstimateCost and the request-level cost caps (api/cost.h).
radalign_add_test(cost_test cost_test.cc)
target_link_libraries(cost_test PRIVATE radalign::api)
