# The preview layer: the operator's window (PreviewWindow): GLFW, OpenGL 2.1 and Dear ImGui. The
# live panorama it shows (LivePreview) is pipeline/'s, which omnicapd uses too.
find_package(PkgConfig REQUIRED)
pkg_check_modules(GLFW REQUIRED IMPORTED_TARGET glfw3)
find_package(OpenGL REQUIRED)
# Debian's libimgui-dev ships the library, and its platform backends as sources among the
# examples: they are built here, as the package intends, without our warning flags.
find_library(IMGUI_LIBRARY imgui REQUIRED)
find_library(STB_LIBRARY stb REQUIRED)  # imgui's font packing and rasterizing (imgui.pc: Requires stb)
find_path(IMGUI_INCLUDE_DIR imgui.h PATH_SUFFIXES imgui REQUIRED)
set(IMGUI_BACKENDS /usr/share/doc/libimgui-dev/examples/backends)
add_library(omnicap_imgui_backends STATIC ${IMGUI_BACKENDS}/imgui_impl_glfw.cpp
                                          ${IMGUI_BACKENDS}/imgui_impl_opengl2.cpp)
target_include_directories(omnicap_imgui_backends PUBLIC ${IMGUI_INCLUDE_DIR} ${IMGUI_INCLUDE_DIR}/backends)
target_link_libraries(omnicap_imgui_backends PUBLIC ${IMGUI_LIBRARY} ${STB_LIBRARY} PkgConfig::GLFW OpenGL::GL)
set_target_properties(omnicap_imgui_backends PROPERTIES POSITION_INDEPENDENT_CODE ON)

omnicap_layer(preview DEPS omnicap::pipeline omnicap::config
              PRIVATE_DEPS omnicap_imgui_backends PkgConfig::GLFW OpenGL::GL fmt::fmt
                           nlohmann_json::nlohmann_json opencv_imgproc opencv_imgcodecs)
