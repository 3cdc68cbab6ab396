# The daemon layer and the omnicapd executable, in three libraries:
#   omnicap_daemon         src/: the core (state machine, daemon, sd_notify, journald lines), no
#                          HTTP; JSON only for a take's omnicap.config record (take_options.cpp)
#   omnicap_daemon_api     api/: the control API (httplib), the core's answers as JSON, HTTP
#                          statuses and the Prometheus text
#   omnicap_daemon_client  client/: the API's client, for the omnicap CLI (tools/)
# cpp-httplib is Debian's compiled library (libcpp-httplib-dev); the notify protocol is our own
# (notify.h), so libsystemd is not needed.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
omnicap_layer(daemon DEPS omnicap::record omnicap::pipeline omnicap::config
              PRIVATE_DEPS omnicap::calib omnicap::rig_cameras nlohmann_json::nlohmann_json
                           spdlog::spdlog fmt::fmt opencv_imgcodecs opencv_imgproc)
file(GLOB api_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/api/*.cpp")
omnicap_layer(daemon_api SOURCES ${api_sources} DEPS omnicap::daemon nlohmann_json::nlohmann_json
              PRIVATE_DEPS PkgConfig::HTTPLIB spdlog::spdlog fmt::fmt)
# /metrics' omnicap_build_info{version}.
target_compile_definitions(omnicap_daemon_api PRIVATE OMNICAP_VERSION="${PROJECT_VERSION}")
file(GLOB client_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/client/*.cpp")
omnicap_layer(daemon_client SOURCES ${client_sources} DEPS omnicap::config
              PRIVATE_DEPS PkgConfig::HTTPLIB nlohmann_json::nlohmann_json fmt::fmt)

add_executable(omnicapd main/omnicapd.cpp)
target_link_libraries(omnicapd PRIVATE omnicap::daemon_api CLI11::CLI11 spdlog::spdlog fmt::fmt
                                       opencv_core)
target_compile_definitions(omnicapd PRIVATE OMNICAP_VERSION="${PROJECT_VERSION}")
omnicap_settings(omnicapd)

include(GNUInstallDirs)
install(TARGETS omnicapd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# systemd: the unit (paths filled in), its config and the user. A second copy of the unit runs
# the binary in the build tree, for the test that checks it with systemd-analyze verify.
set(OMNICAP_SYSTEMD_UNIT_DIR "${CMAKE_INSTALL_PREFIX}/lib/systemd/system"
    CACHE PATH "Where the install puts omnicapd.service")
set(OMNICAPD_EXEC "${CMAKE_INSTALL_FULL_BINDIR}/omnicapd")
set(OMNICAP_DOC_DIR "${CMAKE_INSTALL_FULL_DOCDIR}")
set(OMNICAPD_CONFIG "${CMAKE_INSTALL_FULL_SYSCONFDIR}/omnicap/omnicapd.yaml")
configure_file("${PROJECT_SOURCE_DIR}/systemd/omnicapd.service.in"
               "${CMAKE_CURRENT_BINARY_DIR}/omnicapd.service" @ONLY)
set(OMNICAPD_EXEC "${CMAKE_CURRENT_BINARY_DIR}/omnicapd")
set(OMNICAP_DOC_DIR "${PROJECT_SOURCE_DIR}/docs")
configure_file("${PROJECT_SOURCE_DIR}/systemd/omnicapd.service.in"
               "${CMAKE_CURRENT_BINARY_DIR}/test/omnicapd.service" @ONLY)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/omnicapd.service" DESTINATION "${OMNICAP_SYSTEMD_UNIT_DIR}")
install(FILES "${PROJECT_SOURCE_DIR}/systemd/omnicap.sysusers.conf"
        DESTINATION "${CMAKE_INSTALL_PREFIX}/lib/sysusers.d" RENAME omnicap.conf)
install(FILES "${PROJECT_SOURCE_DIR}/systemd/omnicapd.yaml"
        DESTINATION "${CMAKE_INSTALL_FULL_SYSCONFDIR}/omnicap")
install(FILES "${PROJECT_SOURCE_DIR}/config/rigs/sim16.yaml"
        DESTINATION "${CMAKE_INSTALL_FULL_SYSCONFDIR}/omnicap" RENAME rig.yaml)
# The unit's Documentation= names the installed docs/daemon.md.
install(FILES "${PROJECT_SOURCE_DIR}/docs/daemon.md" DESTINATION "${CMAKE_INSTALL_DOCDIR}")
