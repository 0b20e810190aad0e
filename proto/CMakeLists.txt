# Messages of radalign.v1 for C++ (radalign::proto) and the gRPC stubs of AlignmentService
# (radalign::grpc), which only the server and the CLI's gRPC transport link.
add_library(radalign_proto STATIC radalign/v1/alignment.proto)
add_library(radalign::proto ALIAS radalign_proto)
target_link_libraries(radalign_proto PUBLIC protobuf::libprotobuf)
target_compile_features(radalign_proto PUBLIC cxx_std_20)
target_include_directories(radalign_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET radalign_proto LANGUAGE cpp
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})

add_library(radalign_grpc STATIC radalign/v1/alignment.proto)
add_library(radalign::grpc ALIAS radalign_grpc)
target_link_libraries(radalign_grpc PUBLIC radalign::proto gRPC::grpc++)
target_compile_features(radalign_grpc PUBLIC cxx_std_20)
target_include_directories(radalign_grpc PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
# Debian's gRPC package has only the None configuration, hence the generator expression.
protobuf_generate(TARGET radalign_grpc LANGUAGE grpc
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
                  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
add_dependencies(radalign_grpc radalign_proto)
