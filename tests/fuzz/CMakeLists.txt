# SPDX-License-Identifier: MIT
# libFuzzer targets (GRIPFORCE_FUZZ=ON, clang++; the `fuzz` preset), each built from tests/fuzz/<name>_fuzz.cpp
# and seeded from corpus/<name>/ (gp_model_fixed shares gp_model's). tools/fuzz builds them (target
# gripforce_fuzz) and runs every target listed in <build>/fuzz_targets.txt ("executable corpus-dir" lines).
# docs/testing.md "Fuzzing".
add_custom_target(gripforce_fuzz)
set(_fuzz_list ${CMAKE_BINARY_DIR}/fuzz_targets.txt)
file(WRITE ${_fuzz_list} "")

# gripforce_fuzz_target(<name> LIBS ... [CORPUS c]): executable <name>_fuzz from <name>_fuzz.cpp, seeds in
# corpus/<c>/ (default: corpus/<name>/).
function(gripforce_fuzz_target name)
  cmake_parse_arguments(ARG "" "CORPUS" "LIBS" ${ARGN})
  if(NOT ARG_CORPUS)
    set(ARG_CORPUS ${name})
  endif()
  add_executable(${name}_fuzz ${name}_fuzz.cpp)
  target_link_libraries(${name}_fuzz PRIVATE ${ARG_LIBS} gripforce_options)
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
  add_dependencies(gripforce_fuzz ${name}_fuzz)
  file(APPEND ${_fuzz_list} "${CMAKE_CURRENT_BINARY_DIR}/${name}_fuzz ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${ARG_CORPUS}\n")
endfunction()

gripforce_fuzz_target(candump_line LIBS gripforce_drivers)
gripforce_fuzz_target(cycle_engine LIBS gripforce_daemon_core)
gripforce_fuzz_target(gp_model LIBS gripforce_estimators)
gripforce_fuzz_target(gp_model_fixed CORPUS gp_model LIBS gripforce_estimators)
gripforce_fuzz_target(daemon_config LIBS gripforce_daemon_core)
