# The render layer: a take rendered (take reader -> stereo renderer -> encoder) to a stereo 360
# video (libavformat/libavcodec/libswscale) or an image sequence. Above record (it reads takes)
# and pipeline (the renderer, the equirectangular projection), below tools.
find_package(PkgConfig REQUIRED)
pkg_check_modules(RENDER_LIBAV REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswscale)
omnicap_layer(render DEPS omnicap::record omnicap::pipeline_stereo omnicap::config
              PRIVATE_DEPS PkgConfig::RENDER_LIBAV fmt::fmt nlohmann_json::nlohmann_json
                           opencv_imgcodecs opencv_imgproc)
