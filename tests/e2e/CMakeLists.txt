# Every test here carries the label e2e (ctest -L e2e; .ci/sanitize selects by it).
set_property(DIRECTORY PROPERTY LABELS e2e)
# The `radalign` command line, in-process and against missing servers.
add_test(NAME cli_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.py
                 $<TARGET_FILE:radalign> ${RADALIGN_VECTORS_DIR})

# End-to-end: the started radalign-server over gRPC (grpcio), HTTP (curl), the CLI, promtool and a
# real Prometheus; Debian's python3-grpcio, grpc-proto, curl and prometheus.
add_test(NAME e2e_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/e2e_test.py
                 --server $<TARGET_FILE:radalign-server> --cli $<TARGET_FILE:radalign>
                 --vectors ${RADALIGN_VECTORS_DIR} --proto ${PROJECT_SOURCE_DIR}/proto)
set_tests_properties(e2e_test PROPERTIES TIMEOUT 300)

# Hostile input and connections over raw sockets (issue 11): HTTP framing, one row per case; caps,
# descriptor limits, accept back-off, idle gRPC connections, the memory of announced bodies.
add_test(NAME http_protocol_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/http_protocol_test.py
                 --server $<TARGET_FILE:radalign-server> --vectors ${RADALIGN_VECTORS_DIR})
add_test(NAME connections_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/connections_test.py
                 --server $<TARGET_FILE:radalign-server>)
set_tests_properties(http_protocol_test connections_test PROPERTIES TIMEOUT 120)

# Every row of docs/bad-input.md (issue 11, "Bad input") over the transports it applies to, against
# one started server: the body, the samples, Simulate, binary protobuf; the HTTP framing rows are
# http_protocol_test's, and this test checks that the document and both tables hold the same rows.
add_test(NAME bad_input_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/bad_input_test.py
                 --server $<TARGET_FILE:radalign-server> --vectors ${RADALIGN_VECTORS_DIR}
                 --proto ${PROJECT_SOURCE_DIR}/proto --doc ${PROJECT_SOURCE_DIR}/docs/bad-input.md)
set_tests_properties(bad_input_test PROPERTIES TIMEOUT 120)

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

# Security: TLS, mutual TLS, bearer tokens, the metrics listener and the CLI over TLS, with
# certificates made at test time by openssl.
add_test(NAME security_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/security_test.py
                 --server $<TARGET_FILE:radalign-server> --cli $<TARGET_FILE:radalign>
                 --vectors ${RADALIGN_VECTORS_DIR} --proto ${PROJECT_SOURCE_DIR}/proto)
set_tests_properties(security_test PROPERTIES TIMEOUT 300)

# libprotobuf's log (one line per message with a string that is not UTF-8) stays bounded on stderr.
add_test(NAME protobuf_log_test
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/protobuf_log_test.py
                 --server $<TARGET_FILE:radalign-server>)
set_tests_properties(protobuf_log_test PROPERTIES TIMEOUT 120)
