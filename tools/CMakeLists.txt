# The `omnicap` command-line tool. May use every layer; holds no logic of its own beyond parsing
# arguments and formatting results.
file(GLOB sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_executable(omnicap ${sources})
target_link_libraries(omnicap PRIVATE omnicap::preview omnicap::render omnicap::record omnicap::calib omnicap::pipeline omnicap::drivers omnicap::config omnicap::core CLI11::CLI11
                                      nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt
                                      opencv_core opencv_imgproc opencv_imgcodecs
                                      yaml-cpp PkgConfig::HTTPLIB)
target_compile_definitions(omnicap PRIVATE OMNICAP_VERSION="${PROJECT_VERSION}")
omnicap_settings(omnicap)
include(GNUInstallDirs)
install(TARGETS omnicap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
