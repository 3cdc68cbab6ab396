omnicap_layer(pipeline DEPS omnicap::drivers)
