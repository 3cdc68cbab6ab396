# The daemon layer (omnicap_daemon: state machine, daemon core, control API, sd_notify) and the
# omnicapd executable. cpp-httplib is Debian's compiled library (libcpp-httplib-dev); the notify
# protocol is our own (notify.h), so libsystemd is not needed.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
omnicap_layer(daemon DEPS omnicap::record omnicap::pipeline omnicap::config
              nlohmann_json::nlohmann_json
              PRIVATE_DEPS PkgConfig::HTTPLIB spdlog::spdlog fmt::fmt opencv_imgcodecs
                           opencv_imgproc)

add_executable(omnicapd main/omnicapd.cpp)
target_link_libraries(omnicapd PRIVATE omnicap::daemon CLI11::CLI11 spdlog::spdlog fmt::fmt)
target_compile_definitions(omnicapd PRIVATE OMNICAP_VERSION="${PROJECT_VERSION}")
omnicap_settings(omnicapd)

include(GNUInstallDirs)
install(TARGETS omnicapd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
