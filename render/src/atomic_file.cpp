// write_text_atomically (atomic_file.h).

#include "omnicap/render/atomic_file.h"

#include <fstream>
#include <system_error>

namespace omnicap::render {

namespace fs = std::filesystem;

Result<void> write_text_atomically(const fs::path& path, const std::string& text,
                                   std::optional<fs::perms> perms) {
  const fs::path temp = path.string() + ".tmp";
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out) return fail(temp.string(), "cannot write");
  }
  std::error_code ec;
  if (perms) fs::permissions(temp, *perms, ec);
  fs::rename(temp, path, ec);
  if (ec) return fail(path.string(), "cannot write: " + ec.message());
  return {};
}

}  // namespace omnicap::render
