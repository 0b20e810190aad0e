include(GoogleTest)

# The shared vectors live beside the checkout (../shared/vectors); CI lays them out the same way.
set(RADALIGN_VECTORS_DIR "${PROJECT_SOURCE_DIR}/../shared/vectors" CACHE PATH "Shared test vectors")

function(radalign_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE radalign::core protobuf::libprotobuf GTest::gtest_main
                                        radalign::warnings)
  target_compile_definitions(${name} PRIVATE RADALIGN_VECTORS_DIR="${RADALIGN_VECTORS_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

radalign_add_test(frames_test frames_test.cc)
radalign_add_test(scenario_test scenario_test.cc)
radalign_add_test(fit_test fit_test.cc)
radalign_add_test(crlb_test crlb_test.cc)
radalign_add_test(tracker_test tracker_test.cc)
radalign_add_test(monte_carlo_test monte_carlo_test.cc)

# The API layer (server/api) and the `radalign` command line.
radalign_add_test(api_test api_test.cc)
target_link_libraries(api_test PRIVATE radalign::api)
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME cli_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.py
                 $<TARGET_FILE:radalign> ${RADALIGN_VECTORS_DIR})

# api::ParseJson against protobuf's JSON parser, on alignment.proto and on a test schema with
# every kind of field.
add_library(radalign_json_test_types STATIC json_test_types.proto)
target_link_libraries(radalign_json_test_types PUBLIC protobuf::libprotobuf)
target_include_directories(radalign_json_test_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET radalign_json_test_types LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
radalign_add_test(fast_json_test fast_json_test.cc)
target_link_libraries(fast_json_test PRIVATE radalign::api radalign_json_test_types
                                             simdjson::simdjson)
