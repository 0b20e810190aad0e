# The JSON codec (api/json/), unit by unit, against protobuf's own parser and printer.

# A test schema with every kind of field the codec handles, and one of each it refuses.
add_library(radalign_json_test_types STATIC json_test_types.proto)
add_library(radalign::json_test_types ALIAS radalign_json_test_types)
target_link_libraries(radalign_json_test_types PUBLIC protobuf::libprotobuf)
target_include_directories(radalign_json_test_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET radalign_json_test_types LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})

# The two parsers side by side, random messages, protobuf's printer (json_test_support.h).
add_library(radalign_json_test_support STATIC json_test_support.cc)
target_include_directories(radalign_json_test_support PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(radalign_json_test_support
  PUBLIC radalign::api radalign::json_test_types GTest::gtest
  PRIVATE simdjson::simdjson radalign::warnings)

radalign_add_test(json_number_reader_test number_reader_test.cc)
target_link_libraries(json_number_reader_test PRIVATE radalign_json_test_support simdjson::simdjson)

radalign_add_test(json_parse_test parse_test.cc)
target_link_libraries(json_parse_test PRIVATE radalign_json_test_support simdjson::simdjson)

radalign_add_test(json_print_test print_test.cc)
target_link_libraries(json_print_test PRIVATE radalign_json_test_support)

radalign_add_test(json_thread_parser_test thread_parser_test.cc)
target_link_libraries(json_thread_parser_test PRIVATE radalign_json_test_support)

radalign_add_test(json_schema_coverage_test schema_coverage_test.cc)
target_link_libraries(json_schema_coverage_test PRIVATE radalign::api radalign::json_test_types)
