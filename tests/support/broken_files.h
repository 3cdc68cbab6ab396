#pragma once
// Table-driven tests of a parser's errors (rig files, scene files): a valid file as numbered
// lines, copies of it with some lines edited, and the check that each broken copy is refused at
// the exact place with the expected reason.

#include <algorithm>
#include <initializer_list>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "omnicap/core/error.h"

namespace omnicap::test {

/// The lines, each ended by a newline.
inline std::string join_lines(const std::vector<std::string>& lines) {
  std::string out;
  for (const std::string& l : lines) out += l + "\n";
  return out;
}

/// A valid file as lines numbered from 1, and edited copies of it.
class BaseLines {
 public:
  BaseLines(std::initializer_list<std::string> lines) : lines_(lines) {}

  /// The file itself.
  [[nodiscard]] std::string text() const { return join_lines(lines_); }

  /// Line i + 1 (0-based index).
  [[nodiscard]] const std::string& operator[](std::size_t i) const { return lines_.at(i); }

  /// The file with lines first..last (1-based, inclusive) replaced by `text` (any number of
  /// lines; empty deletes them).
  [[nodiscard]] std::string replaced(int first, int last, const std::string& text) const {
    std::vector<std::string> lines(lines_.begin(), lines_.begin() + (first - 1));
    std::istringstream in(text);
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    lines.insert(lines.end(), lines_.begin() + last, lines_.end());
    return join_lines(lines);
  }
  [[nodiscard]] std::string replaced(int line, const std::string& text) const {
    return replaced(line, line, text);
  }

  /// The file with `text` inserted after line `line`.
  [[nodiscard]] std::string inserted_after(int line, const std::string& text) const {
    return replaced(line + 1, line, text);
  }

 private:
  std::vector<std::string> lines_;
};

/// A file the parser must refuse.
struct BrokenFile {
  std::string name;  // the test's name
  std::string yaml;
  std::string where;   // exact
  std::string reason;  // substring
};

inline std::ostream& operator<<(std::ostream& os, const BrokenFile& c) {
  return os << c.name;
}

/// For INSTANTIATE_TEST_SUITE_P: each case's test is named after it.
inline std::string case_name(const ::testing::TestParamInfo<BrokenFile>& param_info) {
  return param_info.param.name;
}

/// Expects `result` (the parse of c.yaml) to fail with exactly c.where and a reason holding
/// c.reason.
template <typename T>
void expect_refused(const Result<T>& result, const BrokenFile& c) {
  ASSERT_FALSE(result) << "accepted:\n" << c.yaml;
  EXPECT_EQ(result.error().where, c.where) << result.error().message() << "\nin:\n" << c.yaml;
  EXPECT_NE(result.error().reason.find(c.reason), std::string::npos)
      << "reason: " << result.error().reason << "\nexpected to contain: " << c.reason;
}

/// Expects no two cases to share a name.
inline void expect_unique_names(const std::vector<BrokenFile>& cases) {
  std::vector<std::string> names;
  for (const BrokenFile& c : cases) names.push_back(c.name);
  std::sort(names.begin(), names.end());
  const auto twice = std::adjacent_find(names.begin(), names.end());
  EXPECT_EQ(twice, names.end()) << "two cases named " << *twice;
}

}  // namespace omnicap::test
