omnicap_layer(core DEPS Eigen3::Eigen tl::expected fmt::fmt)
