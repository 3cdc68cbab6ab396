// The independent reader of tests/record: @mcap/core (Foxglove's own TypeScript MCAP library)
// reads each file given, with chunk CRCs validated, both as a stream and through its index, and
// checks the data section and summary CRCs with @foxglove/crc. Compressed chunks are decompressed
// by Foxglove's own decoders (@foxglove/wasm-zstd, @foxglove/wasm-lz4: lz4's frame format), the
// ones its app uses. It also reports the frame ids the image (RawImage CDR), calibration and
// transform messages name, so the test can check that Foxglove would pair them. Prints one JSON
// object per file.
// Usage: NODE_PATH=DIR/node_modules node mcap_check.cjs FILE...
"use strict";
const fs = require("fs");
const { McapStreamReader, McapIndexedReader } = require("@mcap/core");
const { crc32 } = require("@foxglove/crc");
const zstd = require("@foxglove/wasm-zstd");
const lz4 = require("@foxglove/wasm-lz4");

const decompressHandlers = {
  zstd: (buffer, size) => zstd.decompress(buffer, Number(size)),
  lz4: (buffer, size) => lz4(buffer, Number(size)),
};

// foxglove_msgs/msg/RawImage in CDR: 4-byte encapsulation header, Time (8 bytes), then frame_id
// as a u32 length (counting its NUL) and the bytes.
function rawImageFrameId(data) {
  const view = new DataView(data.buffer, data.byteOffset, data.byteLength);
  const n = view.getUint32(12, true);
  return Buffer.from(data.subarray(16, 16 + n - 1)).toString("utf8");
}

async function check(file) {
  const bytes = new Uint8Array(fs.readFileSync(file));
  const out = { file, stream_messages: 0, indexed_messages: 0, by_topic: {}, chunks: 0 };
  const frames = { image: new Set(), calibration: new Set(), transform_child: new Set() };
  const parents = new Set();
  const channels = new Map();
  const stream = new McapStreamReader({ validateCrcs: true, decompressHandlers });
  stream.append(bytes);
  let dataEnd;
  let footer;
  let first = true;  // the first chunk: where each segment's calibration and transforms are
  out.first_chunk_topics = {};
  for (let r; (r = stream.nextRecord()); ) {
    if (r.type === "Channel") channels.set(r.id, { topic: r.topic, schemaId: r.schemaId });
    if (r.type === "MessageIndex") first = false;
    if (r.type === "Message") {
      out.stream_messages++;
      const topic = channels.get(r.channelId).topic;
      out.by_topic[topic] = (out.by_topic[topic] || 0) + 1;
      if (first) out.first_chunk_topics[topic] = (out.first_chunk_topics[topic] || 0) + 1;
      if (topic.endsWith("/image")) frames.image.add(rawImageFrameId(r.data));
      const text = () => JSON.parse(Buffer.from(r.data).toString("utf8"));
      if (topic.endsWith("/calibration")) {
        const c = text();
        frames.calibration.add(c.frame_id);
        if (c.K.length !== 9 || c.P.length !== 12 || c.distortion_model !== "plumb_bob") {
          throw new Error(`${file}: a calibration message out of shape: ${JSON.stringify(c)}`);
        }
      }
      if (topic === "/tf") {
        const t = text();
        frames.transform_child.add(t.child_frame_id);
        parents.add(t.parent_frame_id);
      }
    }
    if (r.type === "DataEnd") dataEnd = r;
    if (r.type === "Footer") footer = r;
  }
  out.done = stream.done();
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const indexed = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  out.chunks = indexed.chunkIndexes.length;
  out.compression = [...new Set(indexed.chunkIndexes.map((c) => c.compression))];
  out.header = { profile: indexed.header.profile, library: indexed.header.library };
  for (const k of Object.keys(frames)) out[`${k}_frames`] = [...frames[k]].sort();
  out.transform_parents = [...parents];
  out.channel_schemas = {};
  out.missing_schemas = [];
  for (const c of indexed.channelsById.values()) {
    // Schema id 0 is a channel without a schema (MCAP spec, "Channel"); any other id must be a
    // schema the file holds: said, not dereferenced (a soak run once died on it here).
    const s = c.schemaId === 0 ? undefined : indexed.schemasById.get(c.schemaId);
    if (c.schemaId !== 0 && s === undefined) {
      out.missing_schemas.push(
        `channel ${c.id} ('${c.topic}') names schema ${c.schemaId}, which the file does not hold`);
    }
    out.channel_schemas[c.topic] = s
      ? `${s.name} (${s.encoding}) ${c.messageEncoding}`
      : `no schema (id ${c.schemaId}) ${c.messageEncoding}`;
  }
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
  await zstd.isLoaded;
  await lz4.isLoaded;
  // One line per file, in order: a file the reader throws on is reported, not the end of all.
  for (const f of process.argv.slice(2)) {
    let report;
    try {
      report = await check(f);
    } catch (e) {
      report = { file: f, error: `${e.stack || e}` };
    }
    console.log(JSON.stringify(report));
  }
})().catch((e) => {
  console.error(`mcap_check: ${e.stack || e}`);
  process.exit(1);
});
