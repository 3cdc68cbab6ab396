#pragma once
// Errors as values at layer boundaries (DESIGN.md): every fallible public function returns
// Result<T>; exceptions are caught only at the top of a tool.

#include <string>
#include <utility>

#include <tl/expected.hpp>

namespace omnicap {

/// Why a user-facing operation failed. `where` names the file, field or device (for a rig file:
/// "rig.yaml:12:5: cameras[3].pose.R"); `reason` says what is wrong with it.
struct Error {
  std::string where;
  std::string reason;

  /// "where: reason", or just the reason when there is no location.
  [[nodiscard]] std::string message() const {
    return where.empty() ? reason : where + ": " + reason;
  }
};

template <typename T>
using Result = tl::expected<T, Error>;

/// Shorthand for returning an error: `return fail("cameras[2].id", "duplicate id 'cam01'");`
[[nodiscard]] inline tl::unexpected<Error> fail(std::string where, std::string reason) {
  return tl::unexpected<Error>(Error{std::move(where), std::move(reason)});
}

}  // namespace omnicap
