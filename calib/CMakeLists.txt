# The calib layer (issue 26): a real rig's lens intrinsics from board views and its ring poses
# from scene features (one bundle adjustment with Ceres), and the drift check that compares
# neighbours under the rig in use. Above pipeline (rectification for the vertical residual),
# below record/render/preview/daemon and tools.
find_package(Ceres 2.1 REQUIRED)
find_package(ZLIB REQUIRED)  # the CRC of the PNG chunks of a printed board
omnicap_layer(calib DEPS omnicap::pipeline_capture omnicap::config omnicap::core opencv_core
              PRIVATE_DEPS Ceres::ceres fmt::fmt opencv_calib3d opencv_video opencv_imgproc
                           opencv_imgcodecs opencv_aruco ZLIB::ZLIB)
