#pragma once
// A small file written whole or not at all: a render's state and report, and the farm's
// farm.json and batch scripts (farm/ is above render/), which another process may read at any
// moment. No fsync: config/'s rig files are written durably by rig_io instead.
//
// Threading: any thread; two writers of one path at once are not supported (they share the
// temporary file).

#include <filesystem>
#include <optional>
#include <string>

#include "omnicap/core/error.h"

namespace omnicap::render {

/// Writes `text` to PATH.tmp beside `path`, gives it `perms` when given (otherwise what the
/// umask gives a new file), then renames it over `path`: a reader sees the old file or the new
/// one, never a part. An error names the file.
[[nodiscard]] Result<void> write_text_atomically(
    const std::filesystem::path& path, const std::string& text,
    std::optional<std::filesystem::perms> perms = std::nullopt);

}  // namespace omnicap::render
