# SPDX-License-Identifier: MIT
# Labels: unit (pure, fast), vcan (real SocketCAN via tools/with-vcan), eval (accuracy on recordings), soak (long).
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(gripforce_test_support OBJECT support/alloc_counter.cpp)
target_include_directories(gripforce_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gripforce_test_support PUBLIC gripforce_options GTest::gtest)

set(GRIPFORCE_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)
# The shared folder (datasets/, papers/): the environment's GRIPFORCE_SHARED_DIR if set (a clone elsewhere, e.g. a
# clean clone in /tmp), else ../shared beside the checkout. Without it, the real-data tests skip, saying so.
if(DEFINED ENV{GRIPFORCE_SHARED_DIR})
  set(_gripforce_shared $ENV{GRIPFORCE_SHARED_DIR})
else()
  set(_gripforce_shared ${CMAKE_SOURCE_DIR}/../shared)
endif()
set(GRIPFORCE_SHARED_DIR ${_gripforce_shared} CACHE PATH "folder with datasets/ for the real-data tests")

# gripforce_unit_test(<module> LIBS ... [FIXTURES name]): tests/<module>_test.cpp, every TEST registered with
# label "unit" (and requiring the ctest fixture, e.g. daemon_data, if given).
function(gripforce_unit_test module)
  cmake_parse_arguments(ARG "" "FIXTURES" "LIBS" ${ARGN})
  add_executable(${module}_test ${module}_test.cpp)
  target_link_libraries(${module}_test PRIVATE ${ARG_LIBS} gripforce_test_support GTest::gtest_main)
  target_compile_definitions(${module}_test PRIVATE GRIPFORCE_TEST_DATA_DIR="${GRIPFORCE_TEST_DATA_DIR}"
    GRIPFORCE_SOURCE_DIR="${CMAKE_SOURCE_DIR}" GRIPFORCE_SHARED_DIR="${GRIPFORCE_SHARED_DIR}"
    GRIPFORCE_BINARY_DIR="${CMAKE_BINARY_DIR}")
  if(ARG_FIXTURES)
    gtest_discover_tests(${module}_test PROPERTIES LABELS unit FIXTURES_REQUIRED ${ARG_FIXTURES}
                         DISCOVERY_TIMEOUT 60)
  else()
    gtest_discover_tests(${module}_test PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

# gripforce_vcan_test(<name> LIBS ...): tests/<name>_test.cpp run as one ctest inside tools/with-vcan.
# RESOURCE_LOCK: on a host kernel all vcan tests share vcan0/vcan1, so they never run at the same time.
function(gripforce_vcan_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "LIBS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  add_executable(${name}_test ${name}_test.cpp)
  target_link_libraries(${name}_test PRIVATE ${ARG_LIBS} gripforce_test_support GTest::gtest_main)
  target_compile_definitions(${name}_test PRIVATE GRIPFORCE_TEST_DATA_DIR="${GRIPFORCE_TEST_DATA_DIR}"
    GRIPFORCE_SOURCE_DIR="${CMAKE_SOURCE_DIR}" GRIPFORCE_SHARED_DIR="${GRIPFORCE_SHARED_DIR}"
    GRIPFORCE_BINARY_DIR="${CMAKE_BINARY_DIR}")
  add_test(NAME ${name} COMMAND ${CMAKE_SOURCE_DIR}/tools/with-vcan $<TARGET_FILE:${name}_test>)
  set_tests_properties(${name} PROPERTIES LABELS vcan RESOURCE_LOCK vcan TIMEOUT ${ARG_TIMEOUT})
endfunction()

# --- unit ---------------------------------------------------------------------------------------------------
gripforce_unit_test(velocity_filter LIBS gripforce_estimators)
gripforce_unit_test(session_offset LIBS gripforce_estimators)
gripforce_unit_test(ukf LIBS gripforce_estimators)
gripforce_unit_test(rk4 LIBS gripforce_estimators)
gripforce_unit_test(dynamic_model LIBS gripforce_estimators)
gripforce_unit_test(dynamic_ukf LIBS gripforce_sim gripforce_estimators)
gripforce_unit_test(gp_ukf LIBS gripforce_sim gripforce_training)
gripforce_unit_test(gp LIBS gripforce_training)
gripforce_unit_test(gp_kernel LIBS gripforce_training)
gripforce_unit_test(simulator LIBS gripforce_sim)
gripforce_unit_test(mrdlab_import LIBS gripforce_cli)
add_dependencies(mrdlab_import_test gripforce)  # its CLI cases run tools/gripforce
gripforce_unit_test(gp_model_format LIBS gripforce_training)
gripforce_unit_test(log_cycles LIBS gripforce_cli)
gripforce_unit_test(dynamic_identification LIBS gripforce_cli)
gripforce_unit_test(model_file LIBS gripforce_drivers gripforce_training)
gripforce_unit_test(model_writer LIBS gripforce_cli)
gripforce_unit_test(sha256 LIBS gripforce_cli)
gripforce_unit_test(train_model LIBS gripforce_cli gripforce_sim)
gripforce_unit_test(candump_log LIBS gripforce_drivers)
gripforce_unit_test(output_file LIBS gripforce_drivers)
gripforce_unit_test(can_error LIBS gripforce_drivers)
gripforce_unit_test(can_socket LIBS gripforce_drivers)
gripforce_unit_test(link_monitor LIBS gripforce_drivers)
gripforce_unit_test(protocol LIBS gripforce_drivers)
gripforce_unit_test(config_toml LIBS gripforce_drivers)
gripforce_unit_test(cycle_assembler LIBS gripforce_daemon_core)
gripforce_unit_test(cycle_processor LIBS gripforce_daemon_core)
gripforce_unit_test(cycle_engine LIBS gripforce_daemon_core)
gripforce_unit_test(loop_stats LIBS gripforce_daemon_rt)
gripforce_unit_test(flight_recorder LIBS gripforce_daemon_rt)
gripforce_unit_test(instance_lock LIBS gripforce_daemon_rt)
gripforce_unit_test(realtime LIBS gripforce_daemon_rt)
gripforce_unit_test(logging LIBS gripforce_daemon_log)
gripforce_unit_test(daemon_config LIBS gripforce_daemon_core)
gripforce_unit_test(evaluation LIBS gripforce_cli)
gripforce_unit_test(eval_report LIBS gripforce_cli)
gripforce_unit_test(estimator_factory LIBS gripforce_daemon_core FIXTURES daemon_data)

add_test(NAME format_check COMMAND ${CMAKE_SOURCE_DIR}/tools/check-format)
add_test(NAME build_structure COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/build_structure_test.sh ${CMAKE_BINARY_DIR})
set_tests_properties(build_structure PROPERTIES LABELS unit)
set_tests_properties(format_check PROPERTIES LABELS unit)
# gripforced links no offline training code (NLopt, gripforce_training, trainGpModel); the second test runs
# the same check on the CLI, which must contain it, so the check is seen to fail where it should.
add_test(NAME gripforced_links_no_training COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/no_training_code_test.sh
                                                   $<TARGET_FILE:gripforced> $<TARGET_FILE:gripforce_training>)
add_test(NAME no_training_check_detects_the_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/no_training_code_test.sh
  $<TARGET_FILE:gripforce> $<TARGET_FILE:gripforce_training> --expect-training)
set_tests_properties(gripforced_links_no_training no_training_check_detects_the_cli PROPERTIES LABELS unit)

# --- vcan -----------------------------------------------------------------------------------------------------
# The harness's QEMU path, whatever this host's default path is (docs/testing.md).
add_test(NAME with_vcan_qemu COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/with_vcan_test.sh ${CMAKE_SOURCE_DIR})
# PROCESSORS 2: a TCG guest starved by parallel tests once ran past its timeout (18 s alone).
set_tests_properties(with_vcan_qemu PROPERTIES LABELS vcan RESOURCE_LOCK vcan TIMEOUT 300 PROCESSORS 2)
gripforce_vcan_test(vcan_smoke LIBS gripforce_drivers)
gripforce_vcan_test(socketcan_vcan LIBS gripforce_drivers)
gripforce_vcan_test(log_replay LIBS gripforce_sim)

# --- benchmarks (Google Benchmark; not registered with ctest: docs/performance.md) ------------------------------
find_package(benchmark REQUIRED)
# Not in `all`: build with `cmake --build --preset release --target gp_bench ukf_bench`.
add_executable(gp_bench EXCLUDE_FROM_ALL bench/gp_bench.cpp)
target_link_libraries(gp_bench PRIVATE gripforce_training benchmark::benchmark)
add_executable(ukf_bench EXCLUDE_FROM_ALL bench/ukf_bench.cpp)
target_link_libraries(ukf_bench PRIVATE gripforce_training benchmark::benchmark)
# The I/O floor of the gripforced latency benchmark (tests/bench/latency_bench.sh).
add_executable(can_echo EXCLUDE_FROM_ALL bench/can_echo.cpp)
target_link_libraries(can_echo PRIVATE gripforce_drivers)

# --- systemd ----------------------------------------------------------------------------------------------------
add_test(NAME systemd_unit COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/systemd_unit_test.sh ${CMAKE_BINARY_DIR}
                                   $<TARGET_FILE:gripforced>)
set_tests_properties(systemd_unit PROPERTIES LABELS unit)

# --- the Debian package: built by the test itself (cpack), unpacked into a scratch root and checked -------------
# Not in sanitizer builds: their binaries need the sanitizer runtimes (a .deb of them would depend on libasan),
# and no package is ever made from one. The default preset, which CI runs first, has it.
if(NOT GRIPFORCE_SANITIZE AND NOT GRIPFORCE_TSAN)
  add_test(NAME package COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package_test.sh ${CMAKE_BINARY_DIR} ${CMAKE_SOURCE_DIR}
                                ${PROJECT_VERSION} ${CMAKE_BINARY_DIR}/test-data/daemon/gp2.gpm)
  set_tests_properties(package PROPERTIES LABELS unit TIMEOUT 300 FIXTURES_REQUIRED daemon_data
                                          RESOURCE_LOCK package)
endif()

# --- gripforced end to end --------------------------------------------------------------------------------------
add_test(NAME daemon_test_data COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/make_daemon_test_data.sh $<TARGET_FILE:gripforce>
                                       ${CMAKE_BINARY_DIR}/test-data/daemon)
set_tests_properties(daemon_test_data PROPERTIES FIXTURES_SETUP daemon_data LABELS "vcan;unit")
gripforce_vcan_test(daemon_vcan LIBS gripforce_daemon_rt gripforce_cli TIMEOUT 600)
set_tests_properties(daemon_vcan PROPERTIES FIXTURES_REQUIRED daemon_data)
if(GRIPFORCE_TSAN)
  # Eleven daemon runs under ThreadSanitizer in an emulated (QEMU/TCG) guest: minutes each on a busy machine.
  set_tests_properties(daemon_vcan PROPERTIES TIMEOUT 2400)
endif()
gripforce_vcan_test(rt_loop LIBS gripforce_daemon_rt TIMEOUT 900)
set_tests_properties(rt_loop PROPERTIES FIXTURES_REQUIRED daemon_data LABELS "vcan;soak")

# --- files the CLI writes: whole or not at all (drivers/output_file.hpp) ---------------------------------------
add_test(NAME cli_output_files COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_output_files_test.sh $<TARGET_FILE:gripforce>)
set_tests_properties(cli_output_files PROPERTIES LABELS unit TIMEOUT 120)
add_test(NAME predict_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/predict_cli_test.sh $<TARGET_FILE:gripforce>)
set_tests_properties(predict_cli PROPERTIES LABELS unit TIMEOUT 120)
add_test(NAME cli_commands COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_commands_test.sh $<TARGET_FILE:gripforce>
                                   $<TARGET_FILE:gripforced>)
set_tests_properties(cli_commands PROPERTIES LABELS unit TIMEOUT 120)
add_test(NAME inspect_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/inspect_cli_test.sh $<TARGET_FILE:gripforce>)
set_tests_properties(inspect_cli PROPERTIES LABELS unit TIMEOUT 120)

# --- gripforce eval over every estimator -------------------------------------------------------------------------
add_test(NAME eval_estimators COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/eval_estimators_test.sh $<TARGET_FILE:gripforce>
                                      ${CMAKE_SOURCE_DIR})
set_tests_properties(eval_estimators PROPERTIES LABELS eval TIMEOUT 120)
# train --rest-input: the at-rest cycles of MRDLab L_2 (../shared) and no harm on a simulated pair
add_test(NAME rest_input_eval COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/rest_input_eval_test.sh $<TARGET_FILE:gripforce>
                                      ${CMAKE_SOURCE_DIR} ${GRIPFORCE_SHARED_DIR})
set_tests_properties(rest_input_eval PROPERTIES LABELS eval TIMEOUT 180)
# The σ of the true force, its calibration, eval's matching σ and the OOD flag's catch/false-flag rates
add_test(NAME eval_sigma COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/eval_sigma_test.sh $<TARGET_FILE:gripforce>)
set_tests_properties(eval_sigma PROPERTIES LABELS eval TIMEOUT 180)
add_test(NAME eval_session_offset COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/eval_session_offset_test.sh $<TARGET_FILE:gripforce>)
set_tests_properties(eval_session_offset PROPERTIES LABELS eval TIMEOUT 180)
add_test(NAME eval_identify COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/eval_identify_test.sh $<TARGET_FILE:gripforce>)
set_tests_properties(eval_identify PROPERTIES LABELS eval TIMEOUT 240)
add_test(NAME eval_report_cli COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/eval_report_cli_test.sh $<TARGET_FILE:gripforce>)
set_tests_properties(eval_report_cli PROPERTIES LABELS eval TIMEOUT 180)
# tools/reproduce --quick: the results page's structure and numbers (the real section with ../shared's data)
add_test(NAME reproduce COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/reproduce_test.sh $<TARGET_FILE:gripforce>
                                ${CMAKE_SOURCE_DIR} ${GRIPFORCE_SHARED_DIR})
set_tests_properties(reproduce PROPERTIES LABELS eval TIMEOUT 600)
