// OpenCV runs its parallel loops on oneTBB, which is not built with ThreadSanitizer: TSan cannot
// see TBB's synchronisation and reports its hand-offs as data races. In a TSan build the pipeline
// tests therefore run OpenCV on the calling thread alone; our own threads stay instrumented.

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

namespace {

#if defined(__SANITIZE_THREAD__)
class SerialOpenCv : public ::testing::Environment {
 public:
  void SetUp() override { cv::setNumThreads(0); }
};
const auto* const kSerialOpenCv = ::testing::AddGlobalTestEnvironment(new SerialOpenCv);
#endif

}  // namespace
