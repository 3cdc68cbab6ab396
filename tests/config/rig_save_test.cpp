// save_rig_file: complete files or none, never a leftover temporary, errors naming the file.

#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "omnicap/config/rig.h"

namespace omnicap::config {
namespace {

namespace fs = std::filesystem;

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_file(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
}

std::set<std::string> entries(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

class SaveRig : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() /
           ("omnicap_config_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    auto rig = default_rig();
    ASSERT_TRUE(rig);
    rig_ = *rig;
  }
  void TearDown() override {
    std::error_code ec;
    fs::permissions(dir_, fs::perms::owner_all, fs::perm_options::add, ec);
    fs::remove_all(dir_, ec);
  }

  fs::path dir_;
  Rig rig_;
};

TEST_F(SaveRig, WritesALoadableFileAndNothingElse) {
  const fs::path path = dir_ / "rig.yaml";
  const auto saved = save_rig_file(rig_, path);
  ASSERT_TRUE(saved) << saved.error().message();
  EXPECT_EQ(entries(dir_), (std::set<std::string>{"rig.yaml"}));
  EXPECT_EQ(read_file(path), rig_to_yaml(rig_));
  const auto loaded = load_rig_file(path);
  ASSERT_TRUE(loaded) << loaded.error().message();
  EXPECT_EQ(*loaded, rig_);
}

TEST_F(SaveRig, ReplacesAnExistingFileWhole) {
  const fs::path path = dir_ / "rig.yaml";
  write_file(path, std::string(100000, '#'));  // longer than the new text
  ASSERT_TRUE(save_rig_file(rig_, path));
  EXPECT_EQ(read_file(path), rig_to_yaml(rig_));
  EXPECT_EQ(entries(dir_), (std::set<std::string>{"rig.yaml"}));
}

TEST_F(SaveRig, RoundTripOfEditedRigThroughTheFile) {
  Rig rig = rig_;
  rig.name = "edited";
  rig.cameras[3].distortion = Distortion{-0.25, 0.125, 1e-4, -2e-4, 0.01};
  rig.cameras[5].distortion = Distortion::fisheye_lens({-0.03125, 0.004, -1.5e-4, 2e-5});
  rig.cameras[5].distortion_given = true;
  CamFromWorld pose = rig.cam_from_world(3);
  pose.translation.x() += 0.003;
  rig.cameras[3].pose = pose;
  rig.cameras[3].source = Source{Driver::aravis, "Fake-0003", {}};
  const fs::path path = dir_ / "edited.yaml";
  ASSERT_TRUE(save_rig_file(rig, path));
  const auto loaded = load_rig_file(path);
  ASSERT_TRUE(loaded) << loaded.error().message();
  EXPECT_EQ(*loaded, rig);
}

TEST_F(SaveRig, FailedRenameLeavesNoTemporaryFile) {
  // The target is a directory: the temporary file is written, the rename fails, and the
  // temporary file must be gone again.
  const fs::path path = dir_ / "rig.yaml";
  fs::create_directory(path);
  const auto saved = save_rig_file(rig_, path);
  ASSERT_FALSE(saved);
  EXPECT_EQ(saved.error().where, path.string());
  EXPECT_NE(saved.error().reason.find("cannot rename"), std::string::npos) << saved.error().reason;
  EXPECT_EQ(entries(dir_), (std::set<std::string>{"rig.yaml"}));
  EXPECT_TRUE(fs::is_directory(path));
}

TEST_F(SaveRig, FailedWriteLeavesTheOldFileAndNoTemporaryFile) {
  // Limit the size of files this process may write, so that writing the temporary file fails
  // half way (EFBIG) -- as a full disk would.
  const fs::path path = dir_ / "rig.yaml";
  const std::string old_text = "# the old rig file\n";
  write_file(path, old_text);
  rlimit old_limit{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old_limit), 0);
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);
  rlimit small = old_limit;
  small.rlim_cur = 512;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  const auto saved = save_rig_file(rig_, path);
  ::setrlimit(RLIMIT_FSIZE, &old_limit);
  std::signal(SIGXFSZ, old_handler);

  ASSERT_FALSE(saved);
  EXPECT_EQ(saved.error().where, path.string());
  EXPECT_NE(saved.error().reason.find("cannot write"), std::string::npos) << saved.error().reason;
  EXPECT_EQ(read_file(path), old_text);
  EXPECT_EQ(entries(dir_), (std::set<std::string>{"rig.yaml"}));
}

TEST_F(SaveRig, UnwritableDirectoryLeavesTheOldFile) {
  if (::geteuid() == 0) GTEST_SKIP() << "root writes into read-only directories";
  const fs::path path = dir_ / "rig.yaml";
  const std::string old_text = "# the old rig file\n";
  write_file(path, old_text);
  fs::permissions(dir_, fs::perms::owner_read | fs::perms::owner_exec);
  const auto saved = save_rig_file(rig_, path);
  fs::permissions(dir_, fs::perms::owner_all);
  ASSERT_FALSE(saved);
  EXPECT_EQ(saved.error().where, path.string());
  EXPECT_NE(saved.error().reason.find("cannot create a temporary file"), std::string::npos);
  EXPECT_EQ(read_file(path), old_text);
  EXPECT_EQ(entries(dir_), (std::set<std::string>{"rig.yaml"}));
}

TEST_F(SaveRig, MissingDirectoryNamesTheFile) {
  const fs::path path = dir_ / "no" / "such" / "rig.yaml";
  const auto saved = save_rig_file(rig_, path);
  ASSERT_FALSE(saved);
  EXPECT_EQ(saved.error().where, path.string());
  EXPECT_NE(saved.error().reason.find("No such file or directory"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir_ / "no"));
}

TEST_F(SaveRig, InvalidRigIsNotWritten) {
  const fs::path path = dir_ / "rig.yaml";
  const std::string old_text = "# the old rig file\n";
  write_file(path, old_text);
  Rig bad = rig_;
  bad.radius_m = -1;
  const auto saved = save_rig_file(bad, path);
  ASSERT_FALSE(saved);
  EXPECT_EQ(saved.error().where, path.string() + ": rig.radius_m");
  EXPECT_EQ(saved.error().reason, "must be positive, got -1");
  EXPECT_EQ(read_file(path), old_text);
  EXPECT_EQ(entries(dir_), (std::set<std::string>{"rig.yaml"}));
}

TEST_F(SaveRig, BrokenFileOnDiskReportsItsPath) {
  const fs::path path = dir_ / "broken.yaml";
  write_file(path, "rig:\n  name: x\n  radius_m: []\ncameras: []\n");
  const auto loaded = load_rig_file(path);
  ASSERT_FALSE(loaded);
  EXPECT_EQ(loaded.error().where, path.string() + ":3:13: rig.radius_m");
  EXPECT_EQ(loaded.error().reason, "expected a number, got a sequence");
}

}  // namespace
}  // namespace omnicap::config
