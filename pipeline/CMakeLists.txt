# The pipeline: two libraries and what joins them (README.md).
#   capture/  omnicap::pipeline_capture: frame ring, pools, queues, capture session, worker pool
#             capture/rig_cameras/: omnicap::rig_cameras, opening a rig's cameras from every driver
#   stereo/   omnicap::pipeline_stereo: rectify, flow, stereo correspondence, ring trajectories,
#             lanes, the renderer, equirectangular projection, virtual view, Mat pool
#   src/      omnicap::pipeline: the live preview and the preview channel, which join the two
find_package(Threads REQUIRED)
omnicap_layer(pipeline_capture
              SOURCES "${CMAKE_CURRENT_SOURCE_DIR}/capture/src/buffer_pool.cpp"
                      "${CMAKE_CURRENT_SOURCE_DIR}/capture/src/capture_session.cpp"
                      "${CMAKE_CURRENT_SOURCE_DIR}/capture/src/frame_image.cpp"
                      "${CMAKE_CURRENT_SOURCE_DIR}/capture/src/frame_ring.cpp"
                      "${CMAKE_CURRENT_SOURCE_DIR}/capture/src/worker_pool.cpp"
              INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/capture/include"
              DEPS omnicap::drivers_interface omnicap::core Threads::Threads opencv_core
              PRIVATE_DEPS spdlog::spdlog fmt::fmt opencv_imgproc)
# Opening a rig's cameras from every driver a rig file names: a library of its own, so that only
# what opens cameras (tools/, daemon/) links the device libraries (Aravis and GLib, libjpeg) and
# the rest of the pipeline links the Camera interface alone.
omnicap_layer(rig_cameras SOURCES "${CMAKE_CURRENT_SOURCE_DIR}/capture/rig_cameras/rig_cameras.cpp"
              INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/capture/rig_cameras/include"
              DEPS omnicap::drivers omnicap::config omnicap::core PRIVATE_DEPS fmt::fmt)
file(GLOB stereo_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/stereo/src/*.cpp")
omnicap_layer(pipeline_stereo SOURCES ${stereo_sources}
              INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/stereo/include"
              DEPS omnicap::pipeline_capture omnicap::config omnicap::core opencv_core
              PRIVATE_DEPS spdlog::spdlog fmt::fmt opencv_imgproc opencv_video opencv_calib3d)
# The per-pixel loops of rectification, the flow and the renderer (every file of its stages):
# GCC 12's -O2 vectorizes only the cheapest loops; -O3 made the block shrink of rectify 4x faster
# (see rectify.cpp).
set(stereo_per_pixel rectify.cpp flow.cpp omnistereo_renderer.cpp renderer_plan.cpp
    slice_correspondence.cpp slice_rasterizer.cpp disocclusion_fill.cpp slice_coverage.cpp)
list(TRANSFORM stereo_per_pixel PREPEND "${CMAKE_CURRENT_SOURCE_DIR}/stereo/src/")
set_source_files_properties(${stereo_per_pixel} PROPERTIES COMPILE_OPTIONS "$<$<NOT:$<CONFIG:Debug>>:-O3>")
omnicap_layer(pipeline DEPS omnicap::pipeline_capture omnicap::pipeline_stereo omnicap::config
              PRIVATE_DEPS spdlog::spdlog fmt::fmt opencv_imgproc)
