// The independent reader of tests/record: @mcap/core (Foxglove's own TypeScript MCAP library)
// reads each file given, with chunk CRCs validated, both as a stream and through its index, and
// checks the data section and summary CRCs with @foxglove/crc. Prints one JSON object per file.
// Usage: NODE_PATH=DIR/node_modules node mcap_check.cjs FILE...
"use strict";
const fs = require("fs");
const { McapStreamReader, McapIndexedReader } = require("@mcap/core");
const { crc32 } = require("@foxglove/crc");

async function check(file) {
  const bytes = new Uint8Array(fs.readFileSync(file));
  const out = { file, stream_messages: 0, indexed_messages: 0, by_topic: {}, chunks: 0 };
  const channels = new Map();
  const stream = new McapStreamReader({ validateCrcs: true });
  stream.append(bytes);
  let dataEnd;
  let footer;
  for (let r; (r = stream.nextRecord()); ) {
    if (r.type === "Channel") channels.set(r.id, r.topic);
    if (r.type === "Message") {
      out.stream_messages++;
      const topic = channels.get(r.channelId);
      out.by_topic[topic] = (out.by_topic[topic] || 0) + 1;
    }
    if (r.type === "DataEnd") dataEnd = r;
    if (r.type === "Footer") footer = r;
  }
  out.done = stream.done();
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const indexed = await McapIndexedReader.Initialize({ readable });
  out.chunks = indexed.chunkIndexes.length;
  for await (const _ of indexed.readMessages({ validateCrcs: true })) out.indexed_messages++;
  out.statistics_messages = indexed.statistics ? Number(indexed.statistics.messageCount) : -1;
  out.schemas = [...indexed.schemasById.values()].map((s) => `${s.name} (${s.encoding})`);
  // Data End holds the CRC of every byte before it; the Footer that of the summary.
  const dataEndOffset = Number(indexed.dataEndOffset);
  out.data_crc_ok = dataEnd !== undefined && crc32(bytes.subarray(0, dataEndOffset)) === dataEnd.dataSectionCrc;
  const footerAt = bytes.length - 8 - 9 - 20;
  out.summary_crc_ok =
    footer !== undefined &&
    crc32(bytes.subarray(Number(footer.summaryStart), footerAt + 9 + 16)) === footer.summaryCrc;
  return out;
}

(async () => {
  for (const f of process.argv.slice(2)) console.log(JSON.stringify(await check(f)));
})().catch((e) => {
  console.error(`mcap_check: ${e.stack || e}`);
  process.exit(1);
});
