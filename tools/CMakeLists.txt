# The `omnicap` command-line tool. May use every layer; holds no logic of its own beyond parsing
# arguments and formatting results.
file(GLOB sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_executable(omnicap ${sources})
target_link_libraries(omnicap PRIVATE omnicap::preview omnicap::farm omnicap::render omnicap::record omnicap::calib omnicap::pipeline omnicap::rig_cameras omnicap::drivers omnicap::config omnicap::core CLI11::CLI11
                                      nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt
                                      opencv_core opencv_imgproc opencv_imgcodecs
                                      yaml-cpp)
# The daemon's API client (daemon/api_client.h), for the commands that talk to omnicapd; the
# HTTP library comes with it, the CLI itself includes none.
target_link_libraries(omnicap PRIVATE omnicap::daemon_client)
target_compile_definitions(omnicap PRIVATE OMNICAP_VERSION="${PROJECT_VERSION}")
omnicap_settings(omnicap)
include(GNUInstallDirs)
install(TARGETS omnicap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# Man pages (man1) and shell completions (bash, zsh), generated after each link by the built
# omnicap from its own command tree (`omnicap man`, `omnicap completion`), so that they match it.
# Leak checks off: an ASan build's omnicap must not fail the build over a library's statics.
set(gen "${CMAKE_BINARY_DIR}/generated")
add_custom_command(TARGET omnicap POST_BUILD
  COMMAND "${CMAKE_COMMAND}" -E make_directory "${gen}/completions"
  COMMAND "${CMAKE_COMMAND}" -E env ASAN_OPTIONS=detect_leaks=0
          $<TARGET_FILE:omnicap> man --out "${gen}/man" > /dev/null
  COMMAND "${CMAKE_COMMAND}" -E env ASAN_OPTIONS=detect_leaks=0
          $<TARGET_FILE:omnicap> completion bash > "${gen}/completions/omnicap"
  COMMAND "${CMAKE_COMMAND}" -E env ASAN_OPTIONS=detect_leaks=0
          $<TARGET_FILE:omnicap> completion zsh > "${gen}/completions/_omnicap"
  COMMENT "omnicap: man pages and shell completions into ${gen}")
install(DIRECTORY "${gen}/man/" DESTINATION "${CMAKE_INSTALL_MANDIR}/man1")
install(FILES "${gen}/completions/omnicap"
        DESTINATION "${CMAKE_INSTALL_DATADIR}/bash-completion/completions")
install(FILES "${gen}/completions/_omnicap" DESTINATION "${CMAKE_INSTALL_DATADIR}/zsh/vendor-completions")
