// Decodes captured ROS 2 CDR payloads with @foxglove/rosmsg2-serialization (the decoder Foxglove
// uses, an implementation independent of Cyclone DDS) and compares every field with the values
// the sender put in.
//
// DIR holds, per message type, NAME.json: {"type": "sensor_msgs/msg/JointState", "payload":
// "NAME.cdr", "schema": "NAME.msg", "expected": {...every field...}}; NAME.cdr: the payload with
// its 4-byte encapsulation header; NAME.msg: our ros2msg schema text of the type.
// Each payload is decoded twice where it can be: with our schema text (parsed by @foxglove/rosmsg,
// {ros2: true}), and, for standard types, with the ROS 2 Humble definitions shipped by
// @foxglove/rosmsg-msgs-common (a second, independent source for the field layout). Both must
// give exactly the expected values and use the whole payload (at most 3 bytes of padding left).
// Prints "ok TYPE (N fields, decoders: ...)" per type; exits 1 on any difference.
//
// Usage: node ros2_payloads_check.mjs DIR
import { parse } from "@foxglove/rosmsg";
import { ros2humble } from "@foxglove/rosmsg-msgs-common";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { readdir, readFile } from "node:fs/promises";
import path from "node:path";

function fail(message) {
  console.error(`ros2_payloads_check: ${message}`);
  process.exit(1);
}

const dir = process.argv[2];
if (!dir) fail("usage: node ros2_payloads_check.mjs DIR");

// Typed arrays and bigints as plain JSON values, for comparison with the expected JSON.
function plain(v) {
  if (ArrayBuffer.isView(v)) return Array.from(v, plain);
  if (Array.isArray(v)) return v.map(plain);
  if (typeof v === "bigint") return Number(v);
  if (v && typeof v === "object") {
    const o = {};
    for (const [k, x] of Object.entries(v)) o[k] = plain(x);
    return o;
  }
  return v;
}

// Every field of `expected` equals the decoded one, and the decoded message has no other field.
// Returns the number of leaf values compared.
function compare(expected, actual, where) {
  if (Array.isArray(expected)) {
    if (!Array.isArray(actual) || actual.length !== expected.length) {
      fail(`${where}: expected ${expected.length} elements, got ${JSON.stringify(actual)}`);
    }
    return expected.reduce((n, e, i) => n + compare(e, actual[i], `${where}[${i}]`), 0);
  }
  if (expected && typeof expected === "object") {
    if (!actual || typeof actual !== "object") fail(`${where}: expected an object, got ${JSON.stringify(actual)}`);
    const ek = Object.keys(expected).sort();
    const ak = Object.keys(actual).sort();
    if (JSON.stringify(ek) !== JSON.stringify(ak)) fail(`${where}: fields ${ak} differ from the expected ${ek}`);
    return ek.reduce((n, k) => n + compare(expected[k], actual[k], `${where}.${k}`), 0);
  }
  if (!Object.is(expected, actual)) fail(`${where}: expected ${JSON.stringify(expected)}, got ${JSON.stringify(actual)}`);
  return 1;
}

// "sensor_msgs/msg/Image" -> the Humble definitions with that root, or undefined.
function humbleDefinitions(type) {
  const short = type.replace("/msg/", "/");
  const root = ros2humble[short];
  if (!root) return undefined;
  return [root, ...Object.values(ros2humble).filter((d) => d !== root)];
}

const files = (await readdir(dir)).filter((f) => f.endsWith(".json")).sort();
if (files.length === 0) fail(`no payload descriptions (*.json) in ${dir}`);
for (const f of files) {
  const spec = JSON.parse(await readFile(path.join(dir, f), "utf8"));
  const payload = new Uint8Array(await readFile(path.join(dir, spec.payload)));
  if (payload[0] !== 0x00 || payload[1] !== 0x01) {
    fail(`${spec.type}: encapsulation ${payload[0]} ${payload[1]}, expected CDR_LE (00 01)`);
  }
  const decoders = [["ours", parse(await readFile(path.join(dir, spec.schema), "utf8"), { ros2: true })]];
  const humble = humbleDefinitions(spec.type);
  if (humble) decoders.push(["rosmsg-msgs-common ros2humble", humble]);
  let fields = 0;
  for (const [name, definitions] of decoders) {
    const reader = new MessageReader(definitions);
    let decoded;
    try {
      decoded = reader.readMessage(payload);
    } catch (e) {
      fail(`${spec.type} with the ${name} definition: ${e.message}`);
    }
    const left = payload.byteLength - reader.lastReadByteLength();
    if (left > 3) fail(`${spec.type} with the ${name} definition: ${left} bytes left after decoding`);
    fields = compare(spec.expected, plain(decoded), `${spec.type} (${name})`);
  }
  console.log(`ok ${spec.type} (${fields} values, decoders: ${decoders.map((d) => d[0]).join(", ")})`);
}
console.log(`checked ${files.length} types`);
