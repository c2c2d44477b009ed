// Checks an MCAP recording the way Foxglove reads one, with Foxglove's own libraries:
//   - @mcap/core's McapIndexedReader opens it through the summary (Footer, summary CRC, Schema,
//     Channel, Statistics and ChunkIndex records) and reads every message by the chunk indexes;
//   - @mcap/core's McapStreamReader reads it front to back (chunk CRCs, DataEnd's CRC of the data
//     section checked here) and must find the same messages;
//   - every message of every channel is decoded by @foxglove/rosmsg2-serialization's MessageReader
//     with the channel's ros2msg schema from the file (parsed by @foxglove/rosmsg, {ros2: true}),
//     and must use the whole payload (at most 3 bytes of CDR padding left);
//   - sensor_msgs/Image and CameraInfo messages must be self-consistent (step, data length).
// Prints one line per channel: "channel <topic> <type> <count>", "first_image <topic> ..." for each
// image channel's first image, "annotation <topic> <text>" for each std_msgs/String message on a
// /behact/ topic, then "ok <messages>". Exits 1 on the first failure, naming it.
//
// With --tf FROM TO it also prints "tf FROM TO x y z qx qy qz qw": the pose of frame TO in frame FROM
// composed from the last transform of each frame on every tf2_msgs/TFMessage channel (/tf and
// /tf_static), as a 3D panel shows the scene at the end of the recording.
//
// Usage: node mcap_check.mjs FILE [--require TOPIC]... [--tf FROM TO]
import { crc32 } from "@foxglove/crc";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { readFile } from "node:fs/promises";

function fail(message) {
  console.error(`mcap_check: ${message}`);
  process.exit(1);
}

const args = process.argv.slice(2);
const file = args[0];
if (!file) fail("usage: node mcap_check.mjs FILE [--require TOPIC]...");
const required = [];
let tfQuery;
for (let i = 1; i < args.length; i += 2) {
  if (args[i] === "--tf" && args[i + 2] !== undefined) {
    tfQuery = [args[i + 1], args[i + 2]];
    i++;
    continue;
  }
  if (args[i] !== "--require" || args[i + 1] === undefined) fail(`unexpected argument '${args[i]}'`);
  required.push(args[i + 1]);
}

const bytes = new Uint8Array(await readFile(file));
const readable = {
  size: async () => BigInt(bytes.byteLength),
  read: async (offset, length) => {
    const start = Number(offset);
    const end = start + Number(length);
    if (end > bytes.byteLength) throw new Error(`read past the end: ${start}+${length}`);
    return bytes.subarray(start, end);
  },
};

// The indexed reader: what Foxglove does with a seekable file.
let indexed;
try {
  indexed = await McapIndexedReader.Initialize({ readable });
} catch (e) {
  fail(`McapIndexedReader: ${e.message}`);
}
if (indexed.header.profile !== "ros2") fail(`profile is '${indexed.header.profile}', expected 'ros2'`);
const stats = indexed.statistics;
if (!stats) fail("the summary has no Statistics record");
if (indexed.chunkIndexes.length !== stats.chunkCount) {
  fail(`${indexed.chunkIndexes.length} chunk indexes but Statistics says ${stats.chunkCount} chunks`);
}
if (stats.channelCount !== indexed.channelsById.size) fail("Statistics.channelCount disagrees with the channels");
if (stats.schemaCount !== indexed.schemasById.size) fail("Statistics.schemaCount disagrees with the schemas");

// DataEnd's CRC covers the file from the first byte to the DataEnd record.
if (indexed.dataSectionCrc !== undefined) {
  const actual = crc32(bytes.subarray(0, Number(indexed.dataEndOffset)));
  if (actual !== indexed.dataSectionCrc) fail(`data section CRC ${actual} != DataEnd's ${indexed.dataSectionCrc}`);
} else {
  fail("DataEnd carries no data section CRC");
}

// A decoder per channel, from the schema stored in the file.
const decoders = new Map();
for (const [id, channel] of indexed.channelsById) {
  if (channel.messageEncoding !== "cdr") fail(`${channel.topic}: message encoding '${channel.messageEncoding}'`);
  const schema = indexed.schemasById.get(channel.schemaId);
  if (!schema) fail(`${channel.topic}: schema ${channel.schemaId} is not in the summary`);
  if (schema.encoding !== "ros2msg") fail(`${channel.topic}: schema encoding '${schema.encoding}'`);
  let reader;
  try {
    reader = new MessageReader(parse(new TextDecoder().decode(schema.data), { ros2: true }));
  } catch (e) {
    fail(`${channel.topic}: schema ${schema.name} does not parse: ${e.message}`);
  }
  decoders.set(id, { topic: channel.topic, type: schema.name, reader, count: 0 });
}

function checkImage(topic, m) {
  const bpp = { rgb8: 3, bgr8: 3, rgba8: 4, bgra8: 4, mono8: 1, "16UC1": 2, "32FC1": 4 }[m.encoding];
  if (bpp === undefined) fail(`${topic}: unexpected encoding '${m.encoding}'`);
  if (m.width === 0 || m.height === 0) fail(`${topic}: empty image`);
  if (m.step < m.width * bpp) fail(`${topic}: step ${m.step} < width ${m.width} x ${bpp}`);
  if (m.data.length !== m.step * m.height) fail(`${topic}: ${m.data.length} data bytes != step x height`);
}

function decode(dec, message, where) {
  let m;
  try {
    m = dec.reader.readMessage(message.data);
  } catch (e) {
    fail(`${where} ${dec.topic} (${dec.type}) message ${message.sequence}: ${e.message}`);
  }
  const left = message.data.byteLength - dec.reader.lastReadByteLength();
  if (left > 3) fail(`${where} ${dec.topic} message ${message.sequence}: ${left} bytes left after decoding`);
  if (dec.type === "sensor_msgs/msg/Image") checkImage(dec.topic, m);
  if (dec.type === "sensor_msgs/msg/CameraInfo" && (m.k.length !== 9 || m.p.length !== 12 || m.width === 0)) {
    fail(`${dec.topic}: malformed CameraInfo`);
  }
  return m;
}

const firstImages = new Map();  // topic -> the first decoded image
const annotations = [];  // [topic, text] of std_msgs/String messages on /behact/ topics
const tfTree = new Map();  // child frame -> its last {parent, translation, rotation}
let total = 0n;
let lastLogTime = -1n;
const seen = [];  // [channelId, sequence, logTime] in the indexed reader's order
for await (const message of indexed.readMessages()) {
  const dec = decoders.get(message.channelId);
  if (!dec) fail(`message on unknown channel ${message.channelId}`);
  const m = decode(dec, message, "indexed");
  if (message.logTime < lastLogTime) fail("the indexed reader's messages are not in log time order");
  lastLogTime = message.logTime;
  dec.count++;
  total++;
  seen.push(`${message.channelId}/${message.sequence}/${message.logTime}`);
  if (dec.type === "sensor_msgs/msg/Image" && !firstImages.has(dec.topic)) firstImages.set(dec.topic, m);
  if (dec.type === "std_msgs/msg/String" && dec.topic.startsWith("/behact/")) annotations.push([dec.topic, m.data]);
  if (dec.type === "tf2_msgs/msg/TFMessage") {
    for (const t of m.transforms) {
      tfTree.set(t.child_frame_id, {
        parent: t.header.frame_id,
        translation: t.transform.translation,
        rotation: t.transform.rotation,
      });
    }
  }
}
if (total !== stats.messageCount) fail(`read ${total} messages, Statistics says ${stats.messageCount}`);
for (const [id, dec] of decoders) {
  const counted = stats.channelMessageCounts.get(id) ?? 0n;
  if (BigInt(dec.count) !== counted) fail(`${dec.topic}: read ${dec.count}, Statistics says ${counted}`);
}

// The stream reader: the same messages front to back, every chunk CRC checked.
const stream = new McapStreamReader({ validateCrcs: true });
stream.append(bytes);
const streamed = [];
let footer = false;
for (let record; (record = stream.nextRecord()); ) {
  if (record.type === "Message") {
    const dec = decoders.get(record.channelId);
    if (!dec) fail(`stream: message on unknown channel ${record.channelId}`);
    decode(dec, record, "stream");
    streamed.push(`${record.channelId}/${record.sequence}/${record.logTime}`);
  } else if (record.type === "Footer") {
    footer = true;
  }
}
if (!stream.done()) fail("McapStreamReader did not reach the closing magic");
if (!footer) fail("McapStreamReader found no Footer");
const sortKey = (a, b) => (a < b ? -1 : a > b ? 1 : 0);
if (JSON.stringify([...streamed].sort(sortKey)) !== JSON.stringify([...seen].sort(sortKey))) {
  fail("McapStreamReader and McapIndexedReader found different messages");
}

const byTopic = new Map();
for (const dec of [...decoders.values()].sort((a, b) => sortKey(a.topic, b.topic))) {
  console.log(`channel ${dec.topic} ${dec.type} ${dec.count}`);
  byTopic.set(dec.topic, dec.count);
}
for (const [topic, m] of [...firstImages].sort((a, b) => sortKey(a[0], b[0]))) {
  console.log(
    `first_image ${topic} ${m.width}x${m.height} ${m.encoding} step=${m.step} data=${m.data.length} ` +
      `frame=${m.header.frame_id}`,
  );
}
for (const [topic, text] of annotations) console.log(`annotation ${topic} ${text}`);

// Quaternion product and rotation of a vector (x, y, z, w order).
function qmul(a, b) {
  return {
    x: a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
    y: a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
    z: a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
    w: a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
  };
}
function qrot(q, v) {
  const r = qmul(qmul(q, { x: v.x, y: v.y, z: v.z, w: 0 }), { x: -q.x, y: -q.y, z: -q.z, w: q.w });
  return { x: r.x, y: r.y, z: r.z };
}
if (tfQuery) {
  const [from, to] = tfQuery;
  // Walk from `to` up to `from`, composing parent <- child transforms.
  let p = { x: 0, y: 0, z: 0 };
  let q = { x: 0, y: 0, z: 0, w: 1 };
  let frame = to;
  for (let hops = 0; frame !== from; hops++) {
    const t = tfTree.get(frame);
    if (!t || hops > 64) fail(`no transform chain from ${from} to ${to} (stuck at ${frame})`);
    const r = qrot(t.rotation, p);
    p = { x: r.x + t.translation.x, y: r.y + t.translation.y, z: r.z + t.translation.z };
    q = qmul(t.rotation, q);
    frame = t.parent;
  }
  console.log(`tf ${from} ${to} ${p.x} ${p.y} ${p.z} ${q.x} ${q.y} ${q.z} ${q.w}`);
}
for (const topic of required) {
  if (!byTopic.get(topic)) fail(`required topic ${topic} has no messages`);
}
console.log(`ok ${total}`);
