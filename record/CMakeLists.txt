# The record layer: our MCAP writer and reader, the lossless recorder, and what reads takes back
# (info, verify, recover, export). Above pipeline (it consumes the frame ring), below daemon.
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil)
omnicap_layer(record DEPS omnicap::pipeline omnicap::config
              PRIVATE_DEPS ZLIB::ZLIB PkgConfig::LIBAV spdlog::spdlog fmt::fmt opencv_imgproc
                           nlohmann_json::nlohmann_json opencv_imgcodecs yaml-cpp)
