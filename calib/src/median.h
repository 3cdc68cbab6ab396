#pragma once
// The median the calibration's checks and starts take of their figures (private to calib/).

#include <algorithm>
#include <cstddef>
#include <vector>

namespace omnicap::calib::detail {

/// The middle value of `values` (the upper of the two middle ones for an even count), or
/// `otherwise` when there is none. Pure.
inline double median_or(std::vector<double> values, double otherwise) {
  if (values.empty()) return otherwise;
  const auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), mid, values.end());
  return *mid;
}

}  // namespace omnicap::calib::detail
