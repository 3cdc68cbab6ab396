#pragma once
// Text from files we do not trust (a damaged take, a hand-edited manifest), made safe to print
// and to put into JSON, which must be valid UTF-8; and the edit distance behind "did you mean".
//
// Threading: pure functions.

#include <cstddef>
#include <string>
#include <string_view>

namespace omnicap {

/// `bytes` with every well-formed UTF-8 sequence kept as it is and every other byte written as
/// the four characters \xNN (hex, upper case), so that no byte goes unreported and the result is
/// valid UTF-8. Well-formed follows RFC 3629 section 4: no overlong forms, no surrogates, nothing
/// above U+10FFFF.
[[nodiscard]] std::string printable_utf8(std::string_view bytes);

/// The Levenshtein distance between `a` and `b` (single-byte edits), for "did you mean".
[[nodiscard]] std::size_t edit_distance(std::string_view a, std::string_view b);

}  // namespace omnicap
