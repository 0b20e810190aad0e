add_library(radalign_core
  src/alignment_reduction.cc
  src/cost_models.cc
  src/crlb.cc
  src/fit.cc
  src/fit_extended.cc
  src/fit_paper.cc
  src/fit_summary.cc
  src/observability.cc
  src/solvers.cc
  src/frames.cc
  src/monte_carlo.cc
  src/random.cc
  src/scenario.cc
  src/tracker.cc
  src/uncertainty.cc)
add_library(radalign::core ALIAS radalign_core)
target_include_directories(radalign_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(radalign_core PUBLIC cxx_std_20)
# sqrt without errno: the fit's lanes take it as one vector instruction.
target_compile_options(radalign_core PRIVATE -fno-math-errno)
target_link_libraries(radalign_core
  PUBLIC Eigen3::Eigen
  PRIVATE NLopt::nlopt Threads::Threads radalign::warnings)
