# The drivers layer, one library per backend so that a target links only the device libraries
# of the backends it uses (README.md):
#   omnicap::drivers_interface  the Camera interface (include/, src/): camera.h, camera_state.h,
#                               unique_fd.h; core only
#   omnicap::drivers_sim        sim/: scene ray casting, the renderer, perturbed rigs, the sim
#                               camera driver; config, OpenCV (aruco for boards)
#   omnicap::drivers_aravis     aravis/: GigE Vision / USB3 Vision on Aravis 0.8 (pkg-config
#                               aravis-0.8, which needs libusb-1.0's headers too) and the GVCP
#                               action sender; Aravis and GLib stay private to it: no public
#                               header names them
#   omnicap::drivers_v4l2       v4l2/: Video4Linux behind a thin syscall interface; libjpeg-turbo
#                               for MJPEG, private
#   omnicap::drivers            every backend, for what opens cameras of any driver (the CLI,
#                               pipeline/capture/rig_cameras)
# Each backend's public headers are under its own folder's include/, so that a target that does
# not link a backend cannot include its headers either. The layer may use core, config and OpenCV.
find_package(Threads REQUIRED)
find_package(JPEG REQUIRED)
find_package(PkgConfig REQUIRED)
# GLOBAL: tests/ builds its Aravis helper (omnicap::testing) on it too.
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET GLOBAL aravis-0.8)

file(GLOB interface_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
omnicap_layer(drivers_interface SOURCES ${interface_sources}
              INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/include"
              DEPS omnicap::core)

file(GLOB sim_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp")
omnicap_layer(drivers_sim SOURCES ${sim_sources}
              INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/sim/include"
              DEPS omnicap::drivers_interface omnicap::config omnicap::core opencv_core
              PRIVATE_DEPS fmt::fmt Threads::Threads opencv_aruco)

file(GLOB aravis_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/aravis/*.cpp")
omnicap_layer(drivers_aravis SOURCES ${aravis_sources}
              INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/aravis/include"
              DEPS omnicap::drivers_interface omnicap::core
              PRIVATE_DEPS fmt::fmt Threads::Threads PkgConfig::ARAVIS)

file(GLOB v4l2_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/v4l2/*.cpp")
omnicap_layer(drivers_v4l2 SOURCES ${v4l2_sources}
              INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/v4l2/include"
              DEPS omnicap::drivers_interface omnicap::core
              PRIVATE_DEPS fmt::fmt Threads::Threads JPEG::JPEG)

add_library(omnicap_drivers INTERFACE)
target_link_libraries(omnicap_drivers INTERFACE omnicap::drivers_interface omnicap::drivers_sim
                                                omnicap::drivers_aravis omnicap::drivers_v4l2)
add_library(omnicap::drivers ALIAS omnicap_drivers)
