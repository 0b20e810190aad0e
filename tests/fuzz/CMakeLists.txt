# Fuzz harnesses, one per door (issue 11). On every build their kept corpus and past crashes are
# replayed (ctest -L fuzz); with -DRADALIGN_FUZZ=ON (clang) they are also built as libFuzzer
# programs, which bench/fuzz.sh runs. The HTTP harness runs the server's own session, so it links
# the service.
set(RADALIGN_FUZZ_HARNESSES json_request proto_request http_request)
set(_libs_json_request radalign::api)
set(_libs_proto_request radalign::api)
set(_libs_http_request radalign::service)
foreach(harness ${RADALIGN_FUZZ_HARNESSES})
  add_executable(fuzz_replay_${harness} ${harness}_fuzz.cc replay_main.cc)
  set_property(GLOBAL APPEND PROPERTY RADALIGN_TEST_PROGRAMS fuzz_replay_${harness})
  target_link_libraries(fuzz_replay_${harness} PRIVATE ${_libs_${harness}} radalign::warnings)
  set(_dirs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${harness})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/crashes/${harness})
    list(APPEND _dirs ${CMAKE_CURRENT_SOURCE_DIR}/crashes/${harness})
  endif()
  add_test(NAME fuzz_${harness} COMMAND fuzz_replay_${harness} ${_dirs})
  set_tests_properties(fuzz_${harness} PROPERTIES LABELS fuzz)
  if(RADALIGN_FUZZ)
    add_executable(${harness}_fuzzer ${harness}_fuzz.cc)
    target_link_libraries(${harness}_fuzzer PRIVATE ${_libs_${harness}} radalign::warnings)
    target_link_options(${harness}_fuzzer PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()
