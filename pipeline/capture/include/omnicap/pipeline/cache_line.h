#pragma once
// The cache-line size the lock-free structures pad to, so that data written by different threads
// does not share a line. (Not std::hardware_destructive_interference_size: g++ warns that its
// value may differ between builds.)

#include <cstddef>

namespace omnicap::pipeline {

inline constexpr std::size_t kCacheLine = 64;

}  // namespace omnicap::pipeline
