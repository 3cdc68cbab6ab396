#pragma once
// A pool for cv::Mat's memory (issue 6, item 7: no per-set allocation in steady state). OpenCV
// makes and drops temporary images inside every call that takes them (DIS flow builds its
// pyramids and buffers per call, remap and resize their scratch): about a thousand Mat
// allocations per set for the renderer, each a malloc of the pixels (an mmap and fresh pages for
// the large ones) and an operator new of the bookkeeping. The pool keeps what a Mat gave back,
// by exact size, and hands it to the next Mat of that size: a renderer that runs the same sizes
// set after set takes everything from the pool once warm.
//
// It is OpenCV's default allocator for the whole process once installed (cv::Mat::
// setDefaultAllocator), so the programs install it at start, before they make images: omnicap
// and omnicapd do; a library does not install it behind its caller's back. Mats made before keep
// their own allocator. What OpenCV allocates outside cv::Mat (its AutoBuffer scratch, std
// containers) is not pooled.
//
// Threading: any thread (one mutex around the free lists).

#include <cstddef>
#include <cstdint>

namespace omnicap::pipeline {

struct MatPoolStats {
  std::uint64_t allocations = 0;   ///< Mat buffers handed out
  std::uint64_t from_pool = 0;     ///< of them, reused without a heap allocation
  std::uint64_t cached_bytes = 0;  ///< held for reuse now
  std::uint64_t cached_blocks = 0;
};

/// Installs the pool as OpenCV's default Mat allocator (once; later calls do nothing). The pool
/// keeps at most `max_cached_bytes` of freed buffers: one that would take it past that goes back
/// to the heap.
void install_mat_pool(std::size_t max_cached_bytes = std::size_t{512} << 20);

/// Whether install_mat_pool ran, and what the pool did so far (all zero if not).
[[nodiscard]] bool mat_pool_installed();
[[nodiscard]] MatPoolStats mat_pool_stats();

}  // namespace omnicap::pipeline
