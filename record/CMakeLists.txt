# The record layer: our MCAP writer and reader, the lossless recorder, and what reads takes back
# (info, verify, recover, export). Above pipeline (it consumes the frame ring), below daemon.
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil)
# Chunk compression (mcap_compression.h): zstd, and lz4's frame format.
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
# The CRC-32 of every record and chunk (mcap.cpp).
pkg_check_modules(DEFLATE REQUIRED IMPORTED_TARGET libdeflate)
omnicap_layer(record DEPS omnicap::pipeline_capture omnicap::config
              PRIVATE_DEPS ZLIB::ZLIB PkgConfig::DEFLATE PkgConfig::LIBAV PkgConfig::ZSTD PkgConfig::LZ4
                           spdlog::spdlog fmt::fmt opencv_imgproc nlohmann_json::nlohmann_json
                           opencv_imgcodecs yaml-cpp)
# The MCAP Header's `library` ("omnicap <version>": take_format.h, writer_library()).
target_compile_definitions(omnicap_record PRIVATE OMNICAP_VERSION="${PROJECT_VERSION}")
