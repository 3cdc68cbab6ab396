omnicap_layer(daemon DEPS omnicap::pipeline)
