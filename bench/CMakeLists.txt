# Benchmarks: see BENCHMARKS.md

add_executable(radalign_bench_core bench_core.cc)
target_link_libraries(radalign_bench_core PRIVATE radalign::core benchmark::benchmark_main
                                                  radalign::warnings)

# Times one fit of a shared-vector file; bench/peer_scipy.py compares it with SciPy.
add_executable(radalign_bench_fit_file bench_fit_file.cc)
# It reads the file with tests/vectors.h, as the tests do.
target_include_directories(radalign_bench_fit_file PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(radalign_bench_fit_file PRIVATE radalign::core protobuf::libprotobuf
                                                      radalign::warnings)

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
