// The board file: parse (through the generic Reader), value checks, and the text form.

#include "omnicap/config/board.h"

#include <string>

#include <fmt/format.h>

#include "board_internal.h"
#include "config_file.h"

namespace omnicap::config {

namespace detail {

const Names kBoardFields = {"type", "cols", "rows", "square_m", "marker_m", "dictionary"};

namespace {

const Names kBoardTypeNames = {"chessboard", "charuco"};

Names dictionary_names() {
  Names names;
  for (const ArucoDictionary& d : kArucoDictionaries) names.push_back(d.name);
  return names;
}

}  // namespace

Result<Board> read_board(Reader& reader, const Field& f) {
  Fields fields;
  OMNICAP_TRY(fields, reader.map(f, kBoardFields, "a board"));
  Board b;
  const Field* type = nullptr;
  OMNICAP_TRY(type, reader.required(fields, "type"));
  std::size_t kind = 0;
  OMNICAP_TRY(kind, reader.choice(*type, kBoardTypeNames, "board type"));
  b.type = kind == 0 ? BoardType::chessboard : BoardType::charuco;
  // Integers are read wide and range-checked with the other values, so that the message
  // gives the board's own limits.
  for (const auto& [name, out] : {std::pair{"cols", &b.cols}, std::pair{"rows", &b.rows}}) {
    const Field* n = nullptr;
    OMNICAP_TRY(n, reader.required(fields, name));
    OMNICAP_TRY(*out, reader.any_int(*n));
  }
  const Field* square = nullptr;
  OMNICAP_TRY(square, reader.required(fields, "square_m"));
  OMNICAP_TRY(b.square_m, reader.number(*square));
  const bool charuco = b.type == BoardType::charuco;
  if (const Field* m = charuco ? nullptr : fields.find("marker_m")) {
    OMNICAP_TRY(b.marker_m, reader.number(*m));
  }
  if (charuco) {
    const Field* m = nullptr;
    OMNICAP_TRY(m, reader.required(fields, "marker_m"));
    OMNICAP_TRY(b.marker_m, reader.number(*m));
  }
  const Field* d = charuco ? nullptr : fields.find("dictionary");
  if (charuco) OMNICAP_TRY(d, reader.required(fields, "dictionary"));
  if (d) {
    std::size_t index = 0;
    OMNICAP_TRY(index, reader.choice(*d, dictionary_names(), "dictionary"));
    b.dictionary = std::string(kArucoDictionaries[index].name);
  }
  return b;
}

Result<void> check_board(const Board& b, const Locations& locations, std::string_view source,
                         std::string_view prefix) {
  const LocatedChecker check(locations, source);
  const auto path = [&](std::string_view field) { return fmt::format("{}{}", prefix, field); };
  if (to_string(b.type) == "?") {
    return check.error(path("type"),
                       fmt::format("unknown board type (value {})", static_cast<int>(b.type)));
  }
  const bool charuco = b.type == BoardType::charuco;
  // A chessboard needs 2 x 2 inner corners for OpenCV's detector; a ChArUco board finds its
  // corners through the markers, and 2 x 2 squares hold one inner corner and two markers.
  const int least = charuco ? 2 : 3;
  for (const auto& [name, value] : {std::pair{"cols", b.cols}, std::pair{"rows", b.rows}}) {
    if (value < least || value > kMaxBoardSquares) {
      return check.error(path(name), fmt::format("{} squares; a {} needs {} to {}", value,
                                                 to_string(b.type), least, kMaxBoardSquares));
    }
  }
  if (auto r = check.finite(path("square_m"), b.square_m); !r) return r;
  if (!(b.square_m >= kMinSquareM && b.square_m <= kMaxSquareM)) {
    return check.error(path("square_m"), fmt::format("{} m; a square is {:g} to {:g} m", b.square_m,
                                                     kMinSquareM, kMaxSquareM));
  }
  if (!charuco) return {};
  if (auto r = check.finite(path("marker_m"), b.marker_m); !r) return r;
  if (!(b.marker_m > 0)) {
    return check.error(path("marker_m"), fmt::format("must be positive, got {}", b.marker_m));
  }
  if (!(b.marker_m < b.square_m)) {
    return check.error(path("marker_m"),
                       fmt::format("{} must be smaller than square_m {}", b.marker_m, b.square_m));
  }
  const auto dictionary = find_aruco_dictionary(b.dictionary);
  if (!dictionary) {
    return check.error(path("dictionary"), fmt::format("unknown dictionary '{}'", b.dictionary));
  }
  if (b.marker_count() > dictionary->size) {
    return check.error(
        path("dictionary"),
        fmt::format("{} holds {} markers; a {} x {} ChArUco board needs {}", dictionary->name,
                    dictionary->size, b.cols, b.rows, b.marker_count()));
  }
  return {};
}

}  // namespace detail

std::string_view to_string(BoardType type) {
  switch (type) {
    case BoardType::chessboard:
      return "chessboard";
    case BoardType::charuco:
      return "charuco";
  }
  return "?";
}

std::optional<ArucoDictionary> find_aruco_dictionary(std::string_view name) {
  for (const ArucoDictionary& d : kArucoDictionaries) {
    if (d.name == name) return d;
  }
  return std::nullopt;
}

Result<Board> parse_board(std::string_view yaml_text, std::string_view source_name) {
  detail::Reader reader(source_name);
  detail::Field root;
  OMNICAP_TRY(root, reader.document(yaml_text, "board", detail::kBoardFields));
  Board board;
  OMNICAP_TRY(board, detail::read_board(reader, root));
  if (auto valid = detail::check_board(board, reader.locations, source_name, ""); !valid) {
    return tl::unexpected(valid.error());
  }
  return board;
}

Result<Board> load_board_file(const std::filesystem::path& path) {
  auto text = detail::read_config_file(path, "board file");
  if (!text) return tl::unexpected(text.error());
  return parse_board(*text, path.string());
}

Result<void> validate_board(const Board& board, std::string_view source_name,
                            std::string_view prefix) {
  return detail::check_board(board, detail::Locations{}, source_name, prefix);
}

std::string board_to_yaml(const Board& b) {
  std::string text = fmt::format("{{ type: {}, cols: {}, rows: {}, square_m: {}", to_string(b.type),
                                 b.cols, b.rows, b.square_m);
  if (b.type == BoardType::charuco) {
    text += fmt::format(", marker_m: {}, dictionary: {}", b.marker_m, b.dictionary);
  }
  return text + " }\n";
}

}  // namespace omnicap::config
