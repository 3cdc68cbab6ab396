find_package(GTest REQUIRED)
include(GoogleTest)

# omnicap_test_area(AREA DEPS ...): every tests/AREA/*.cpp becomes one test binary test_AREA;
# CTest names each test AREA/Suite.Test, so `ctest -R '^core/'` runs one area.
function(omnicap_test_area area)
  cmake_parse_arguments(ARG "SERIAL" "" "DEPS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${area}/*.cpp")
  if(NOT sources)
    message(FATAL_ERROR "tests/${area}/ has no test sources")
  endif()
  set(target test_${area})
  add_executable(${target} ${sources})
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  target_include_directories(${target} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
  target_compile_definitions(${target} PRIVATE
    OMNICAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    OMNICAP_CLI_PATH="$<TARGET_FILE:omnicap>")
  omnicap_settings(${target})
  set(serial FALSE)
  if(ARG_SERIAL)
    set(serial TRUE)
  endif()
  gtest_discover_tests(${target} TEST_PREFIX "${area}/" DISCOVERY_TIMEOUT 60
                       PROPERTIES LABELS ${area} RUN_SERIAL ${serial})
endfunction()

omnicap_test_area(core DEPS omnicap::core opencv_core opencv_calib3d)
omnicap_test_area(config DEPS omnicap::config yaml-cpp)
omnicap_test_area(tools DEPS omnicap::pipeline omnicap::image_quality omnicap::drivers_sim omnicap::config fmt::fmt nlohmann_json::nlohmann_json opencv_core
                              opencv_imgproc opencv_imgcodecs)
add_dependencies(test_tools omnicap)
omnicap_test_area(sim DEPS omnicap::pipeline omnicap::drivers_sim omnicap::config omnicap::core opencv_imgcodecs
                            nlohmann_json::nlohmann_json)
add_dependencies(test_sim omnicap)
# Calibration (issue 26): board files, boards filmed by the sim with a known lens, intrinsics
# recovered from them; the ring's poses from sim16 filmed with perturbed rigs; in process and by
# `omnicap calibrate` run as a user runs it.
omnicap_test_area(calib DEPS omnicap::calib omnicap::drivers_sim omnicap::config omnicap::core fmt::fmt
                             nlohmann_json::nlohmann_json opencv_core opencv_imgproc
                             opencv_imgcodecs opencv_calib3d opencv_aruco)
add_dependencies(test_calib omnicap)
target_compile_definitions(test_calib PRIVATE OMNICAP_CALIB_VIEWS_DIR="${CMAKE_CURRENT_BINARY_DIR}/calib-views")
omnicap_test_area(drivers DEPS omnicap::drivers_v4l2 omnicap::pipeline opencv_imgcodecs)
# The pipeline's tests film their scenes with the sim; no other backend (test_pipeline links no
# Aravis, GLib or libjpeg).
omnicap_test_area(pipeline DEPS omnicap::pipeline omnicap::drivers_sim omnicap::image_quality
                           opencv_imgproc)
# The sim camera driver and the capture path end to end. They run in real time, so they run alone
# (RUN_SERIAL): a render test on both cores beside them would hold their threads back.
omnicap_test_area(capture SERIAL DEPS omnicap::pipeline omnicap::drivers_sim omnicap::drivers_v4l2
                                      omnicap::config)
# The Aravis driver against real arv-fake-gv-camera-0.8 processes over UDP. Each test process
# moves into a private network namespace of its own (tests/aravis/fake_camera.h; needs root) so
# its fakes get their own addresses; real time and the network, so they run alone too.
# In process only, so that the TSan build (scripts/test-tsan) builds it without the CLI; the
# CLI's commands against the fakes are test_aravis_cli, its tests named aravis/... too.
omnicap_test_area(aravis SERIAL DEPS omnicap::testing omnicap::gv_emulator omnicap::pipeline omnicap::drivers_aravis
                            omnicap::rig_cameras omnicap::drivers_sim omnicap::config fmt::fmt
                            nlohmann_json::nlohmann_json)
# The emulated cameras (tests/support/gv_emulator) run as processes of their own, as real ones.
target_compile_definitions(test_aravis PRIVATE
  OMNICAP_GV_EMULATOR_PATH="$<TARGET_FILE:omnicap-gv-emulator>")
add_dependencies(test_aravis omnicap-gv-emulator)
add_executable(test_aravis_cli aravis/cli/aravis_cli_test.cpp aravis/fake_camera.cpp
                               aravis/emulated_camera.cpp)
target_link_libraries(test_aravis_cli PRIVATE omnicap::drivers_aravis omnicap::record fmt::fmt nlohmann_json::nlohmann_json GTest::gtest
                      GTest::gtest_main)
target_include_directories(test_aravis_cli PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
target_compile_definitions(test_aravis_cli PRIVATE
  OMNICAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  OMNICAP_CLI_PATH="$<TARGET_FILE:omnicap>"
  OMNICAP_GV_EMULATOR_PATH="$<TARGET_FILE:omnicap-gv-emulator>")
omnicap_settings(test_aravis_cli)
add_dependencies(test_aravis_cli omnicap omnicap-gv-emulator)
gtest_discover_tests(test_aravis_cli TEST_PREFIX "aravis/" DISCOVERY_TIMEOUT 60
                     PROPERTIES LABELS aravis RUN_SERIAL TRUE)

# The preview window (issue 10): the real omnicap preview under a real X server (Xvfb + Mesa),
# capturing in real time, in-process and against the real omnicapd: alone, like capture/.
omnicap_test_area(preview SERIAL DEPS omnicap::pipeline omnicap::config fmt::fmt
                                      nlohmann_json::nlohmann_json opencv_core opencv_imgproc
                                      opencv_imgcodecs)
add_dependencies(test_preview omnicap omnicapd)
target_compile_definitions(test_preview PRIVATE OMNICAP_DAEMON_PATH="$<TARGET_FILE:omnicapd>")

# The layering of DESIGN.md, checked on the sources: a folder includes only the layers below it.
add_test(NAME layout/layering
         COMMAND "${PROJECT_SOURCE_DIR}/scripts/check-layering" "${PROJECT_SOURCE_DIR}")
# ...and it does catch a violation: a fixture tree where core/ includes config/ must fail.
add_test(NAME layout/layering_catches_violations
         COMMAND "${PROJECT_SOURCE_DIR}/scripts/check-layering" "${CMAKE_CURRENT_BINARY_DIR}/layering-fixture")
# One planted violation per rule; the order is the script's (layers bottom to top, then tools/).
set_tests_properties(layout/layering_catches_violations PROPERTIES PASS_REGULAR_EXPRESSION
  "core/uses_config\\.cpp:2: core/ must not include omnicap/config/.*config/uses_drivers\\.cpp:2: config/ must not include omnicap/drivers/.*pipeline/capture/uses_stereo\\.cpp:3: pipeline/capture/ must not include omnicap/pipeline/flow\\.h \\(pipeline/stereo/\\).*pipeline/stereo/uses_drivers\\.cpp:3: pipeline/stereo/ must not include omnicap/drivers/.*calib/uses_drivers\\.cpp:2: calib/ must not include omnicap/drivers/.*calib/uses_live_preview\\.cpp:3: calib/ must not include omnicap/pipeline/live_preview\\.h \\(pipeline/\\).*record/uses_stereo\\.cpp:3: record/ must not include omnicap/pipeline/flow\\.h \\(pipeline/stereo/\\).*render/uses_live_preview\\.cpp:3: render/ must not include omnicap/pipeline/live_preview\\.h \\(pipeline/\\).*farm/uses_drivers\\.cpp:2: farm/ must not include omnicap/drivers/.*preview/uses_record\\.cpp:2: preview/ must not include omnicap/record/.*record/uses_tools\\.cpp:3: record/ must not include the CLI's sources")
# The fixture's files end in .txt in the repo so that no glob builds them; copy them as .cpp/.h.
file(GLOB_RECURSE layering_fixture RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}/layout/fixture"
     "${CMAKE_CURRENT_SOURCE_DIR}/layout/fixture/*.txt")
foreach(f ${layering_fixture})
  string(REGEX REPLACE "\\.txt$" "" out "${f}")
  configure_file("layout/fixture/${f}" "${CMAKE_CURRENT_BINARY_DIR}/layering-fixture/${out}" COPYONLY)
endforeach()
# Recording takes (issue 8): the MCAP format in process, and `omnicap record` / `omnicap take`
# run as a user runs them (real-time capture: alone, like capture/).
omnicap_test_area(record SERIAL DEPS omnicap::record omnicap::config fmt::fmt
                                     nlohmann_json::nlohmann_json opencv_core opencv_imgcodecs
                                     opencv_imgproc opencv_videoio)
add_dependencies(test_record omnicap)
target_compile_definitions(test_record PRIVATE OMNICAP_NPM_DIR="${CMAKE_BINARY_DIR}/npm-mcap")
if(OMNICAP_FUZZ)
  # The reader's sources are compiled into the target itself, so that libFuzzer's coverage
  # instrumentation (which applies to what this target compiles) sees the code it fuzzes; linking
  # omnicap::record would leave the reader uninstrumented. scripts/fuzz-mcap builds and runs it.
  add_executable(fuzz_mcap record/fuzz/mcap_fuzz.cpp
                 "${PROJECT_SOURCE_DIR}/record/src/mcap.cpp"
                 "${PROJECT_SOURCE_DIR}/record/src/mcap_reader.cpp"
                 "${PROJECT_SOURCE_DIR}/record/src/mcap_compression.cpp"
                 "${PROJECT_SOURCE_DIR}/record/src/take_format.cpp"
                 "${PROJECT_SOURCE_DIR}/record/src/take.cpp"
                 "${PROJECT_SOURCE_DIR}/record/src/mcap_writer.cpp")
  target_include_directories(fuzz_mcap PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/record"
                             "${PROJECT_SOURCE_DIR}/record/include" "${PROJECT_SOURCE_DIR}/drivers/include"
                             "${PROJECT_SOURCE_DIR}/core/include")
  find_package(ZLIB REQUIRED)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(FUZZ_ZSTD REQUIRED IMPORTED_TARGET libzstd)
  pkg_check_modules(FUZZ_LZ4 REQUIRED IMPORTED_TARGET liblz4)
  pkg_check_modules(FUZZ_DEFLATE REQUIRED IMPORTED_TARGET libdeflate)
  target_link_libraries(fuzz_mcap PRIVATE ZLIB::ZLIB PkgConfig::FUZZ_ZSTD PkgConfig::FUZZ_LZ4
                                          PkgConfig::FUZZ_DEFLATE
                                          fmt::fmt tl::expected nlohmann_json::nlohmann_json)
  target_compile_options(fuzz_mcap PRIVATE -fsanitize=fuzzer,address,undefined -g -O1
                                           -fno-sanitize-recover=undefined)
  target_link_options(fuzz_mcap PRIVATE -fsanitize=fuzzer,address,undefined)
endif()
# Rendering takes (issue 25): `omnicap render --take` and `omnicap video` on takes that `omnicap
# record` films in real time (alone, like record/), read back through libavformat.
omnicap_test_area(render SERIAL DEPS omnicap::render omnicap::record omnicap::pipeline omnicap::config
                                     omnicap::image_quality fmt::fmt nlohmann_json::nlohmann_json opencv_core
                                     opencv_imgcodecs opencv_imgproc)
add_dependencies(test_render omnicap)
# The farm (issue 29): its plan and Slurm's output read in process, and `omnicap farm` on a real
# one-node Slurm cluster that the test starts (munged, slurmctld, slurmd; its files under the
# build folder), rendering takes that `omnicap record` films: alone, like render/.
omnicap_test_area(farm SERIAL DEPS omnicap::farm omnicap::render omnicap::config fmt::fmt
                                   nlohmann_json::nlohmann_json opencv_core)
target_compile_definitions(test_farm PRIVATE OMNICAP_TEST_BUILD_DIR="${CMAKE_BINARY_DIR}")
add_dependencies(test_farm omnicap)
# omnicapd (issue 9): its state machine and config in process; the real daemon process driven
# through the omnicap CLI and raw HTTP, its notify protocol and its systemd unit. Real time and
# real processes: alone, like capture/ and record/.
omnicap_test_area(daemon SERIAL DEPS omnicap::daemon omnicap::calib omnicap::config omnicap::core fmt::fmt
                                     nlohmann_json::nlohmann_json opencv_core opencv_imgcodecs)
add_dependencies(test_daemon omnicap omnicapd)
# promtool (Debian's prometheus) lints /metrics; a missing one fails that test, naming it.
find_program(OMNICAP_PROMTOOL promtool)
target_compile_definitions(test_daemon PRIVATE
  OMNICAP_DAEMON_PATH="$<TARGET_FILE:omnicapd>"
  OMNICAP_TEST_UNIT="${CMAKE_BINARY_DIR}/daemon/test/omnicapd.service"
  OMNICAP_PROMTOOL="${OMNICAP_PROMTOOL}"
  OMNICAP_VERSION="${PROJECT_VERSION}")
# ...and on fake GigE cameras: a binary of its own, since the fakes' private network namespace
# (tests/aravis/fake_camera.cpp, entered at load) would hide the host's addresses from the test
# of remote clients above. Its tests are named daemon/... too.
add_executable(test_daemon_aravis daemon/aravis/daemon_aravis_test.cpp aravis/fake_camera.cpp
                                  aravis/emulated_camera.cpp)
target_link_libraries(test_daemon_aravis PRIVATE omnicap::drivers_aravis omnicap::config fmt::fmt
                      nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
target_include_directories(test_daemon_aravis PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
target_compile_definitions(test_daemon_aravis PRIVATE
  OMNICAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  OMNICAP_CLI_PATH="$<TARGET_FILE:omnicap>"
  OMNICAP_DAEMON_PATH="$<TARGET_FILE:omnicapd>"
  OMNICAP_GV_EMULATOR_PATH="$<TARGET_FILE:omnicap-gv-emulator>")
omnicap_settings(test_daemon_aravis)
add_dependencies(test_daemon_aravis omnicap omnicapd omnicap-gv-emulator)
gtest_discover_tests(test_daemon_aravis TEST_PREFIX "daemon/" DISCOVERY_TIMEOUT 60
                     PROPERTIES LABELS daemon RUN_SERIAL TRUE)
