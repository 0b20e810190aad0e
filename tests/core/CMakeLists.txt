# Every test here carries the label core (ctest -L core; .ci/sanitize selects by it).
set_property(DIRECTORY PROPERTY LABELS core)
radalign_add_test(frames_test frames_test.cc)
radalign_add_test(scenario_test scenario_test.cc)
radalign_add_test(fit_test fit_test.cc)
radalign_add_test(fit_options_test fit_options_test.cc)
radalign_add_test(crlb_test crlb_test.cc)
radalign_add_test(extended_fit_test extended_fit_test.cc)
target_link_libraries(extended_fit_test PRIVATE Threads::Threads)
radalign_add_test(tracker_test tracker_test.cc)
radalign_add_test(monte_carlo_test monte_carlo_test.cc)
# Monte Carlo efficiency and robustness of the extended model: about a minute on two cores.
radalign_add_test(efficiency_test LABEL acceptance efficiency_test.cc)
# The internal cost models (core/src/cost_models.h), tested against each other.
radalign_add_test(cost_models_test cost_models_test.cc)
target_include_directories(cost_models_test PRIVATE ${PROJECT_SOURCE_DIR}/core/src)
radalign_add_test(fit_interruption_test fit_interruption_test.cc)
# The reported uncertainty against the Monte Carlo, for every input kind (issue 12).
radalign_add_test(uncertainty_test LABEL acceptance uncertainty_test.cc)
# The smoother propagation against finite differences of the whole chain.
radalign_add_test(uncertainty_propagation_test uncertainty_propagation_test.cc)
