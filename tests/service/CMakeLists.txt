# Every test here carries the label service (ctest -L service; .ci/sanitize selects by it).
set_property(DIRECTORY PROPERTY LABELS service)
# The service (server/service): adapters, router, error mapping, settings and metrics without a
# socket, and one in-process server on free ports.
radalign_add_test(service_test service_test.cc)
target_link_libraries(service_test PRIVATE radalign::service)
radalign_add_test(server_test server_test.cc)
target_link_libraries(server_test PRIVATE radalign::service)
# Hostile input without a socket: request framing (RFC 9112) and the escaping of logged strings.
radalign_add_test(hostile_input_test hostile_input_test.cc)
target_link_libraries(hostile_input_test PRIVATE radalign::service)
radalign_add_test(security_test security_test.cc)
target_link_libraries(security_test PRIVATE radalign::service)
# The rate limit of libprotobuf's log, which a client's bad strings would otherwise flood.
radalign_add_test(log_rate_limit_test log_rate_limit_test.cc)
target_link_libraries(log_rate_limit_test PRIVATE radalign::service)
