# The pipeline layer: buffer pools, the synchronized frame ring, the worker pool (issue 5),
# rectification (issue 6), and later flow, interpolate, slices, record. std::thread based (see
# README.md); OpenCV for images.
find_package(Threads REQUIRED)
omnicap_layer(pipeline DEPS omnicap::drivers Threads::Threads opencv_core
              PRIVATE_DEPS spdlog::spdlog fmt::fmt opencv_imgproc opencv_video opencv_calib3d)
# The per-pixel loops of rectification and the renderer: GCC 12's -O2 vectorizes only the
# cheapest loops; -O3 made the block shrink of rectify 4x faster (see rectify.cpp).
set_source_files_properties(src/rectify.cpp src/omnistereo_renderer.cpp src/flow.cpp
                            PROPERTIES COMPILE_OPTIONS "$<$<NOT:$<CONFIG:Debug>>:-O3>")
