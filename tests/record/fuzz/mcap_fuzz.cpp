// libFuzzer target for the take reader (fuzz_one.h). Built with clang and -DOMNICAP_FUZZ=ON
// (tests/record/fuzz/README.md); its corpus is replayed by record/TakeFormat.FuzzCorpusReplays.
#include "fuzz/fuzz_one.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  (void)omnicap::test::fuzz_one(data, size);
  return 0;
}
