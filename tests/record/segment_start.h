#pragma once
// The start of a test segment as the recorder writes one: our schemas, the sets and events
// channels, and one camera channel per id ("c0", "c1", ...), with a rig metadata record.

#include <string>

#include "omnicap/record/mcap_writer.h"
#include "omnicap/record/take_format.h"

namespace omnicap::test {

inline record::SegmentStart test_segment_start(int cameras) {
  using namespace omnicap::record;
  SegmentStart start;
  start.header = {"", "omnicap test"};
  start.schemas = {raw_image_schema(), set_schema(), event_schema()};
  start.channels = {{kSetsChannelId, kSetSchemaId, std::string(kSetsTopic), "json", {}},
                    {kEventsChannelId, kEventSchemaId, std::string(kEventsTopic), "json", {}}};
  for (int c = 0; c < cameras; ++c) {
    const std::string id = "c" + std::to_string(c);
    start.channels.push_back({camera_channel_id(static_cast<std::size_t>(c)),
                              kRawImageSchemaId,
                              camera_topic(id),
                              "cdr",
                              {{"camera", id}}});
  }
  start.metadata = {{"omnicap.rig", {{"yaml", "rig: {}"}}}};
  return start;
}

}  // namespace omnicap::test
