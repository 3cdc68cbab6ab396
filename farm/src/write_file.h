#pragma once
// farm/'s files (farm.json, the batch scripts) written whole or not at all.

#include <filesystem>
#include <string>

#include "omnicap/core/error.h"

namespace omnicap::farm {

/// Writes `text` to a temporary file beside `path` with `perms`, then renames it over `path`:
/// a reader sees the old file or the new one, never a part.
[[nodiscard]] Result<void> write_file_atomically(
    const std::filesystem::path& path, const std::string& text,
    std::filesystem::perms perms = std::filesystem::perms::owner_read |
                                   std::filesystem::perms::owner_write |
                                   std::filesystem::perms::group_read |
                                   std::filesystem::perms::others_read);

}  // namespace omnicap::farm
