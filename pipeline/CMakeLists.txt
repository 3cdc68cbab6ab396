# The pipeline layer: buffer pools, the synchronized frame ring, the worker pool (issue 5), and
# later rectify, flow, interpolate, slices, record. std::thread based (see README.md).
find_package(Threads REQUIRED)
omnicap_layer(pipeline DEPS omnicap::drivers Threads::Threads PRIVATE_DEPS spdlog::spdlog)
