#pragma once
// A small tmpfs mounted for one test (root only): a disk that fills up, for the full-disk tests
// of the recorder and the daemon.

#include <sys/mount.h>

#include <filesystem>
#include <string>

namespace omnicap::test {

class SmallDisk {
 public:
  SmallDisk(const std::filesystem::path& at, const std::string& size) : at_(at) {
    std::filesystem::create_directories(at);
    ok_ = ::mount("tmpfs", at.c_str(), "tmpfs", 0, ("size=" + size).c_str()) == 0;
  }
  ~SmallDisk() {
    if (ok_) ::umount2(at_.c_str(), MNT_DETACH);
  }
  SmallDisk(const SmallDisk&) = delete;
  SmallDisk& operator=(const SmallDisk&) = delete;
  [[nodiscard]] bool ok() const { return ok_; }

 private:
  std::filesystem::path at_;
  bool ok_ = false;
};

}  // namespace omnicap::test
