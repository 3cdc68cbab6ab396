#pragma once
// Opening one camera of an Aravis driver in a test: found by id, created and opened, each step's
// failure a test failure that says why.

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "omnicap/drivers/aravis/aravis_driver.h"

namespace omnicap::test {

/// The camera `id` of `driver`, open; null when a step failed (the test has failed then).
inline std::unique_ptr<drivers::aravis::AravisCamera> open_camera(
    drivers::aravis::AravisDriver& driver, const std::string& id) {
  auto info = driver.find(id);
  EXPECT_TRUE(info) << info.error().message();
  if (!info) return nullptr;
  auto camera = driver.create_camera(*info);
  EXPECT_TRUE(camera) << camera.error().message();
  if (!camera) return nullptr;
  auto opened = (*camera)->open();
  EXPECT_TRUE(opened) << opened.error().message();
  return std::move(*camera);
}

}  // namespace omnicap::test
