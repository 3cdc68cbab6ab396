#pragma once
// The report of `omnicap calibrate extrinsics --json` as shared/spec/interfaces.md
// ("Calibration") gives it, checked the same way wherever a test calibrates through the CLI.

#include <cstddef>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace omnicap::test {

/// Every field of the spec's report is there for `cameras` cameras and at least as many pairs,
/// and the fit is sub-pixel (each camera's and the whole RMS under 0.5 px).
inline void expect_extrinsics_report(const nlohmann::json& report, std::size_t cameras) {
  ASSERT_EQ(report["cameras"].size(), cameras);
  for (const auto& c : report["cameras"]) {
    for (const char* field :
         {"id", "reprojection_rms_px", "rotation_change_deg", "translation_change_mm", "matches"}) {
      EXPECT_TRUE(c.contains(field)) << field;
    }
    EXPECT_LT(c["reprojection_rms_px"].get<double>(), 0.5) << c["id"];
  }
  ASSERT_GE(report["pairs"].size(), cameras);
  for (const auto& p : report["pairs"]) {
    for (const char* field : {"a", "b", "matches", "vertical_residual_px"}) {
      EXPECT_TRUE(p.contains(field)) << field;
    }
  }
  EXPECT_LT(report["rms_px"].get<double>(), 0.5);
  EXPECT_GT(report["seconds"].get<double>(), 0);
}

}  // namespace omnicap::test
