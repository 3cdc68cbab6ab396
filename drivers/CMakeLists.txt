# The drivers layer: the Camera interface (src/, to come) and the drivers. sim/ is the simulated
# backend (scene ray casting, renderer, perturbed rigs). It may use core, config and OpenCV.
find_package(Threads REQUIRED)
find_package(JPEG REQUIRED)
file(GLOB drivers_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp"
     "${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp" "${CMAKE_CURRENT_SOURCE_DIR}/v4l2/*.cpp")
add_library(omnicap_drivers STATIC ${drivers_sources})
target_include_directories(omnicap_drivers PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(omnicap_drivers PUBLIC omnicap::config omnicap::core opencv_core
                                      PRIVATE fmt::fmt Threads::Threads JPEG::JPEG)
omnicap_settings(omnicap_drivers)
if(OMNICAP_SANITIZE)
  target_link_options(omnicap_drivers PUBLIC ${OMNICAP_SANITIZER_FLAGS})
endif()
add_library(omnicap::drivers ALIAS omnicap_drivers)
