# Test-only helpers that the tests and the benchmarks share (tests/README.md); no product code
# links them.
# omnicap::testing: the sim served over real GigE Vision (sim_gv_camera.h).
add_library(omnicap_testing STATIC sim_gv_camera.cpp)
target_include_directories(omnicap_testing PUBLIC "${PROJECT_SOURCE_DIR}/tests"
                           PRIVATE "${PROJECT_SOURCE_DIR}/drivers/aravis")
target_link_libraries(omnicap_testing PUBLIC omnicap::drivers_sim omnicap::core opencv_core
                                      PRIVATE PkgConfig::ARAVIS)
omnicap_settings(omnicap_testing)
add_library(omnicap::testing ALIAS omnicap_testing)
# omnicap::image_quality: PSNR, SSIM and a stereo pair's vertical disparity, what the renderer's
# tests and benchmarks score against the ground truth with (image_quality.h).
add_library(omnicap_image_quality STATIC image_quality.cpp)
target_include_directories(omnicap_image_quality PUBLIC "${PROJECT_SOURCE_DIR}/tests")
target_link_libraries(omnicap_image_quality PUBLIC opencv_core PRIVATE opencv_imgproc opencv_video)
omnicap_settings(omnicap_image_quality)
add_library(omnicap::image_quality ALIAS omnicap_image_quality)
# omnicap::gv_emulator: a GigE Vision camera of our own (issue 30; the program
# omnicap-gv-emulator and the tests that take it apart): its clock with PTP, and the protocol.
add_library(omnicap_gv_emulator STATIC gv_emulator/device_clock.cpp gv_emulator/gvcp.cpp
                                       gv_emulator/registers.cpp gv_emulator/genicam_xml.cpp
                                       gv_emulator/emulator.cpp)
target_include_directories(omnicap_gv_emulator PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}")
target_link_libraries(omnicap_gv_emulator PUBLIC omnicap::core PRIVATE fmt::fmt Threads::Threads)
omnicap_settings(omnicap_gv_emulator)
add_library(omnicap::gv_emulator ALIAS omnicap_gv_emulator)
add_executable(omnicap-gv-emulator gv_emulator/main.cpp)
target_link_libraries(omnicap-gv-emulator PRIVATE omnicap::gv_emulator CLI11::CLI11 fmt::fmt)
omnicap_settings(omnicap-gv-emulator)
