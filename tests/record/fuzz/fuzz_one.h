#pragma once
// One fuzz input through everything that reads untrusted take bytes: the scanning MCAP reader
// (every record parser, the chunk CRC, the resync search, the summary) and the decoders of our
// messages (RawImage CDR, the sets JSON), of the omnicap.summary and omnicap.segment records, and
// of take.json. Shared by the libFuzzer
// target (mcap_fuzz.cpp) and the corpus replay in tests/record/format_test.cpp.

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "omnicap/record/mcap_reader.h"
#include "omnicap/record/take.h"
#include "omnicap/record/take_format.h"

namespace omnicap::test {

/// Returns the number of messages read from chunks whose CRC held (so the call is not optimised
/// away, and a test can compare).
inline std::size_t fuzz_one(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::byte> bytes(reinterpret_cast<const std::byte*>(data), size);
  record::MemorySource source(bytes);
  std::size_t messages = 0;
  const record::FileScan s =
      record::scan(source, [&](const record::ScannedChunk&, const record::mcap::MessageView& m) {
        ++messages;
        record::RawImageView image;
        if (record::parse_raw_image(m.data, image)) {
          // The decoder promises step * height bytes of pixels: touch the last one.
          if (image.step > 0 && image.height > 0) {
            volatile std::byte last = image.data[std::size_t{image.step} * image.height - 1];
            (void)last;
          }
        }
        const auto* p = reinterpret_cast<const char*>(m.data.data());
        const auto j = nlohmann::json::parse(p, p + m.data.size(), nullptr, false);
        (void)j.is_discarded();
      });
  (void)s.complete();
  (void)s.crc_errors();
  for (const auto& m : s.metadata) {
    (void)record::parse_segment_record(m);
    if (m.name != record::kSummaryMetadata) continue;
    std::map<std::string, std::string> keys(m.metadata.begin(), m.metadata.end());
    (void)record::parse_summary(keys);
  }
  // The same bytes as a take.json (a hand-edited or damaged manifest).
  std::vector<std::string> warnings;
  (void)record::parse_manifest(std::string_view(reinterpret_cast<const char*>(data), size), "take",
                               &warnings);
  return messages;
}

}  // namespace omnicap::test
