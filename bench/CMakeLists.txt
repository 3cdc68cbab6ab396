# Benchmarks: each prints what it measured and on what. Run: build/bench/bench_ring_camera
find_package(benchmark REQUIRED)
file(GLOB bench_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp")
foreach(source ${bench_sources})
  get_filename_component(name ${source} NAME_WE)
  string(REGEX REPLACE "_bench$" "" name ${name})
  add_executable(bench_${name} ${source})
  target_link_libraries(bench_${name} PRIVATE omnicap::core benchmark::benchmark benchmark::benchmark_main)
  omnicap_settings(bench_${name})
endforeach()
target_link_libraries(bench_frame_ring PRIVATE omnicap::pipeline)
# The sim renderer's benchmark renders the example scenes with the sim backend.
target_link_libraries(bench_sim_render PRIVATE omnicap::drivers_sim)
target_compile_definitions(bench_sim_render PRIVATE OMNICAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The capture path on the real sim driver (drivers + pipeline).
target_link_libraries(bench_capture PRIVATE omnicap::pipeline omnicap::drivers_sim omnicap::config)
# The renderer's rectify and flow stages on sim16.
target_link_libraries(bench_rectify_flow PRIVATE omnicap::pipeline omnicap::drivers_sim omnicap::config)
# The renderer's speed against error; its plot is drawn by the CLI's plot writer.
target_sources(bench_omnistereo PRIVATE "${PROJECT_SOURCE_DIR}/tools/src/plot.cpp")
target_include_directories(bench_omnistereo PRIVATE "${PROJECT_SOURCE_DIR}/tools/src")
target_link_libraries(bench_omnistereo PRIVATE omnicap::pipeline omnicap::image_quality omnicap::drivers_sim omnicap::config
                      CLI11::CLI11 fmt::fmt opencv_imgcodecs opencv_imgproc)
# Its --csv and --plot go to the build folder by default, not the current directory.
target_compile_definitions(bench_omnistereo PRIVATE OMNICAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           OMNICAP_BENCH_OUTPUT_DIR="${CMAKE_BINARY_DIR}")
# The renderer's temporal reuse over a sequence of sim16 sets (issue 31).
target_link_libraries(bench_reuse PRIVATE omnicap::pipeline omnicap::image_quality omnicap::drivers_sim omnicap::config
                      CLI11::CLI11 fmt::fmt opencv_imgcodecs opencv_imgproc)
target_compile_definitions(bench_reuse PRIVATE OMNICAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           OMNICAP_BENCH_OUTPUT_DIR="${CMAKE_BINARY_DIR}")
# Ichimura's virtual view of the sim16 ring: time per view against its error.
target_link_libraries(bench_virtual_view PRIVATE omnicap::pipeline omnicap::image_quality omnicap::drivers_sim omnicap::config
                      CLI11::CLI11 fmt::fmt opencv_imgcodecs)
# The Aravis driver against real fake cameras in a private network namespace (needs root); it
# shares the tests' fake-camera helper.
target_sources(bench_aravis PRIVATE "${PROJECT_SOURCE_DIR}/tests/aravis/fake_camera.cpp")
target_include_directories(bench_aravis PRIVATE "${PROJECT_SOURCE_DIR}/tests")
target_link_libraries(bench_aravis PRIVATE omnicap::pipeline omnicap::drivers_aravis fmt::fmt)
# The recorder's sustained write rate beside the disk's own (issue 8).
target_link_libraries(bench_record PRIVATE omnicap::record omnicap::pipeline CLI11::CLI11 fmt::fmt)
# A take rendered end to end against the renderer alone (issue 25).
target_link_libraries(bench_render_take PRIVATE omnicap::render omnicap::pipeline CLI11::CLI11 fmt::fmt)
# 16 cameras' intrinsics from board views the sim filmed (issue 26); it renders them with the
# tests' board-view helpers.
target_include_directories(bench_calib_intrinsics PRIVATE "${PROJECT_SOURCE_DIR}/tests")
target_link_libraries(bench_calib_intrinsics PRIVATE omnicap::calib omnicap::drivers_sim omnicap::config
                      CLI11::CLI11 fmt::fmt opencv_imgcodecs opencv_imgproc)
target_compile_definitions(bench_calib_intrinsics PRIVATE
                           OMNICAP_CALIB_VIEWS_DIR="/tmp/omnicap-calib-bench")
# sim16's ring poses from scene frames the sim filmed, timed against the truth (issue 26).
target_link_libraries(bench_calib_extrinsics PRIVATE omnicap::calib omnicap::drivers_sim omnicap::config
                      CLI11::CLI11 fmt::fmt)
target_compile_definitions(bench_calib_extrinsics PRIVATE OMNICAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
