omnicap_layer(preview DEPS omnicap::pipeline)
