# The farm layer: a take rendered on a cluster (Slurm job arrays of `omnicap render --shard`, and
# a merge job after them). It plans, writes, submits and watches; it never renders itself.
# Above render (the parts' ranges, their progress), below tools.
omnicap_layer(farm DEPS omnicap::render omnicap::core
              PRIVATE_DEPS fmt::fmt nlohmann_json::nlohmann_json)
