#pragma once
// Shared by the board file and the scene file (whose `type: board` objects hold a board); not
// part of the public interface.

#include <string_view>

#include "omnicap/config/board.h"
#include "yaml_reader.h"

namespace omnicap::config::detail {

/// The fields of a board map (interfaces.md): type, cols, rows, square_m, marker_m, dictionary.
extern const Names kBoardFields;

/// Reads the board map in `f` (fields kBoardFields, paths under f.path); values unchecked.
[[nodiscard]] Result<Board> read_board(Reader& reader, const Field& f);

/// The value checks of validate_board; `prefix` ("objects[2].board.") goes before each field
/// name, whose location comes from `locations`.
[[nodiscard]] Result<void> check_board(const Board& board, const Locations& locations,
                                       std::string_view source, std::string_view prefix);

}  // namespace omnicap::config::detail
