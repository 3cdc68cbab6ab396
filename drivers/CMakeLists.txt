omnicap_layer(drivers DEPS omnicap::config)
