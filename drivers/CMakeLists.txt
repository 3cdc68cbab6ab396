# The drivers layer: the Camera interface (src/) and the drivers. sim/ is the simulated backend
# (scene ray casting, renderer, perturbed rigs). aravis/ is the GigE Vision / USB3 Vision driver
# on Aravis 0.8 (pkg-config aravis-0.8, which needs libusb-1.0's headers too); Aravis and GLib stay
# private to it: no public header names them. It may use core, config and OpenCV.
find_package(Threads REQUIRED)
find_package(JPEG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET aravis-0.8)
file(GLOB drivers_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp"
     "${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp" "${CMAKE_CURRENT_SOURCE_DIR}/aravis/*.cpp"
     "${CMAKE_CURRENT_SOURCE_DIR}/v4l2/*.cpp")
add_library(omnicap_drivers STATIC ${drivers_sources})
target_include_directories(omnicap_drivers PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(omnicap_drivers PUBLIC omnicap::config omnicap::core opencv_core
                                      PRIVATE fmt::fmt Threads::Threads PkgConfig::ARAVIS JPEG::JPEG
                                              opencv_aruco)
omnicap_settings(omnicap_drivers)
if(OMNICAP_SANITIZE)
  target_link_options(omnicap_drivers PUBLIC ${OMNICAP_SANITIZER_FLAGS})
endif()
add_library(omnicap::drivers ALIAS omnicap_drivers)
