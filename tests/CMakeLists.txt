include(GoogleTest)

# The shared vectors live beside the checkout (../shared/vectors); CI lays them out the same way.
set(RADALIGN_VECTORS_DIR "${PROJECT_SOURCE_DIR}/../shared/vectors" CACHE PATH "Shared test vectors")

# radalign_add_test(name [LABEL label] sources...): a label marks long suites (ctest -LE label).
function(radalign_add_test name)
  cmake_parse_arguments(ARG "" "LABEL" "" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE radalign::core protobuf::libprotobuf GTest::gtest_main
                                        radalign::warnings)
  target_compile_definitions(${name} PRIVATE RADALIGN_VECTORS_DIR="${RADALIGN_VECTORS_DIR}")
  if(ARG_LABEL)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${ARG_LABEL})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

radalign_add_test(frames_test frames_test.cc)
radalign_add_test(scenario_test scenario_test.cc)
radalign_add_test(fit_test fit_test.cc)
radalign_add_test(crlb_test crlb_test.cc)
radalign_add_test(extended_fit_test extended_fit_test.cc)
target_link_libraries(extended_fit_test PRIVATE Threads::Threads)
radalign_add_test(tracker_test tracker_test.cc)
radalign_add_test(monte_carlo_test monte_carlo_test.cc)
# Monte Carlo efficiency and robustness of the extended model: about a minute on two cores.
radalign_add_test(efficiency_test LABEL acceptance efficiency_test.cc)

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

# The service (server/service): adapters, router, error mapping, settings and metrics without a
# socket, and one in-process server on free ports.
radalign_add_test(service_test service_test.cc)
target_link_libraries(service_test PRIVATE radalign::service)
radalign_add_test(server_test server_test.cc)
target_link_libraries(server_test PRIVATE radalign::service)

# End-to-end: the started radalign-server over gRPC (grpcio), HTTP (curl), the CLI, promtool and a
# real Prometheus; Debian's python3-grpcio, grpc-proto, curl and prometheus.
add_test(NAME e2e_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e/e2e_test.py
                 --server $<TARGET_FILE:radalign-server> --cli $<TARGET_FILE:radalign>
                 --vectors ${RADALIGN_VECTORS_DIR} --proto ${PROJECT_SOURCE_DIR}/proto)
set_tests_properties(e2e_test PROPERTIES TIMEOUT 300)

# The container (docker/): the manifests must agree with each other and the Dockerfile; the image is
# built and run with podman and checked over both transports. Both exit 77 (skipped) when their tools
# are missing. The container test takes minutes cold, so it starts first (COST) and runs beside the rest.
add_test(NAME docker_manifests_test
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/docker/check-manifests.py
                 ${PROJECT_SOURCE_DIR}/docker)
add_test(NAME container_test
         COMMAND bash ${PROJECT_SOURCE_DIR}/docker/test-container.sh
                 ${RADALIGN_VECTORS_DIR}/fit_noisy_raw.json)
set_tests_properties(docker_manifests_test container_test PROPERTIES SKIP_RETURN_CODE 77)
set_tests_properties(container_test PROPERTIES TIMEOUT 1800 COST 10000 LABELS container)
