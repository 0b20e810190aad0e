# Benchmarks: see BENCHMARKS.md

add_executable(radalign_bench_core bench_core.cc)
target_link_libraries(radalign_bench_core PRIVATE radalign::core benchmark::benchmark_main
                                                  radalign::warnings)

# Times one fit of a shared-vector file; bench/peer_scipy.py compares it with SciPy.
add_executable(radalign_bench_fit_file bench_fit_file.cc)
# It reads the file with tests/common/vectors.h, as the tests do.
target_include_directories(radalign_bench_fit_file PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(radalign_bench_fit_file PRIVATE radalign::core protobuf::libprotobuf
                                                      radalign::warnings)

# One FitRequest JSON file -> a gRPC-framed request body for h2load (bench/load.py).
add_executable(radalign_bench_grpc_frame grpc_frame.cc)
target_link_libraries(radalign_bench_grpc_frame PRIVATE radalign::api radalign::warnings)

if(RADALIGN_BUILD_TESTS)
  # The peer service and the framer are measuring instruments: check them (not their speed).
  add_test(NAME bench_tools_test
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/bench_tools_test.py
                   $<TARGET_FILE:radalign_bench_grpc_frame> ${RADALIGN_VECTORS_DIR})
endif()

# The stages of one Fit request in-process (decode, validate, fit, encode), for "Service load".
add_executable(radalign_bench_api bench_api.cc)
# The same cache entry as the tests' (tests/CMakeLists.txt), so one -D moves both.
set(RADALIGN_VECTORS_DIR "${PROJECT_SOURCE_DIR}/../shared/vectors" CACHE PATH "Shared test vectors")
target_compile_definitions(radalign_bench_api PRIVATE RADALIGN_VECTORS_DIR="${RADALIGN_VECTORS_DIR}")
target_link_libraries(radalign_bench_api PRIVATE radalign::api radalign::core
                                                 benchmark::benchmark radalign::warnings)

# The extended fit: each solver and parameter set at 10^3 .. 10^6 samples.
add_executable(radalign_bench_extended_fit bench_extended_fit.cc)
target_link_libraries(radalign_bench_extended_fit PRIVATE radalign::core benchmark::benchmark_main
                                                          radalign::warnings)

# JSON parse and print speed: protobuf's util/json_util against api::ParseJson and api::PrintJson.
add_executable(radalign_bench_json bench_json.cc)
if(NOT DEFINED RADALIGN_VECTORS_DIR)
  set(RADALIGN_VECTORS_DIR "${PROJECT_SOURCE_DIR}/../shared/vectors")
endif()
target_compile_definitions(radalign_bench_json PRIVATE RADALIGN_VECTORS_DIR="${RADALIGN_VECTORS_DIR}")
target_link_libraries(radalign_bench_json PRIVATE radalign::api simdjson::simdjson
                                                  benchmark::benchmark radalign::warnings)
