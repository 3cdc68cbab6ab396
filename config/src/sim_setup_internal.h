#pragma once
// Shared by the sim setup sources; not part of the public interface.

#include "omnicap/config/sim_setup.h"

namespace omnicap::config::detail {

/// The value checks of check_sim_setup that need no rig; `where` is the field path alone
/// ("cameras.cam03.faults[1].duration_ms").
[[nodiscard]] Result<void> check_sim_values(const SimSetup& setup);

}  // namespace omnicap::config::detail
