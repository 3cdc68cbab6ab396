# The pipeline layer: buffer pools, the synchronized frame ring, the worker pool (issue 5),
# rectification (issue 6), and later flow, interpolate, slices, record. std::thread based (see
# README.md); OpenCV for images.
find_package(Threads REQUIRED)
omnicap_layer(pipeline DEPS omnicap::drivers_interface omnicap::config Threads::Threads opencv_core
              PRIVATE_DEPS spdlog::spdlog fmt::fmt opencv_imgproc opencv_video opencv_calib3d)
# Opening a rig's cameras from every driver a rig file names (rig_cameras/): a library of its own,
# so that only what opens cameras (tools/, daemon/) links the device libraries (Aravis and GLib,
# libjpeg) and the rest of the pipeline links the Camera interface alone.
omnicap_layer(rig_cameras SOURCES "${CMAKE_CURRENT_SOURCE_DIR}/rig_cameras/rig_cameras.cpp"
              INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/rig_cameras/include"
              DEPS omnicap::drivers omnicap::config omnicap::core PRIVATE_DEPS fmt::fmt)
# The per-pixel loops of rectification, the flow and the renderer (every file of its stages):
# GCC 12's -O2 vectorizes only the cheapest loops; -O3 made the block shrink of rectify 4x faster
# (see rectify.cpp).
set_source_files_properties(
  src/rectify.cpp src/flow.cpp src/omnistereo_renderer.cpp src/renderer_plan.cpp
  src/slice_correspondence.cpp src/slice_rasterizer.cpp src/disocclusion_fill.cpp
  src/slice_coverage.cpp
  PROPERTIES COMPILE_OPTIONS "$<$<NOT:$<CONFIG:Debug>>:-O3>")
