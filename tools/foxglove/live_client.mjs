// A Foxglove WebSocket client that no one here wrote (@foxglove/ws-protocol's FoxgloveClient,
// over the `ws` package): connects, subscribes to every channel the server advertises, and
// prints, when the server closes (or after --for-ms), every message it received as JSON lines
// {topic, log_time_ns, sha} in order of arrival.
//   node live_client.mjs ws://127.0.0.1:PORT [--for-ms N] [--seek-ns T --speed S] [--stall]
// --seek-ns: against `kokone serve`: once subscribed, asks for playback from T at speed S
// (a playback control request, opcode 3 of the protocol; the package has no call for it yet).
import { createHash } from "node:crypto";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const args = process.argv.slice(2);
const url = args[0];
const opt = (name) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : undefined;
};
const forMs = opt("--for-ms") ? Number(opt("--for-ms")) : undefined;
const seekNs = opt("--seek-ns") ? BigInt(opt("--seek-ns")) : undefined;
const speed = opt("--speed") ? Number(opt("--speed")) : 1;
// --stall: subscribe, then stop reading the socket (a viewer that hangs).
const stall = args.includes("--stall");

// The Foxglove SDK's server names the protocol foxglove.sdk.v1 (the ws-protocol spec's v1,
// which this package implements, as foxglove.websocket.v1).
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const topics = new Map();
const subscriptions = new Map();
const received = [];
let advertised = 0;
let seekSent = false;

function playbackRequest(command, speedFactor, seek, id) {
  const idBytes = Buffer.from(id, "utf8");
  const b = Buffer.alloc(1 + 1 + 4 + 1 + 8 + 4 + idBytes.length);
  let o = 0;
  b.writeUInt8(3, o); o += 1; // client binary opcode: playback control request
  b.writeUInt8(command, o); o += 1; // 0 play, 1 pause
  b.writeFloatLE(speedFactor, o); o += 4;
  b.writeUInt8(seek === undefined ? 0 : 1, o); o += 1;
  b.writeBigUInt64LE(seek ?? 0n, o); o += 8;
  b.writeUInt32LE(idBytes.length, o); o += 4;
  idBytes.copy(b, o);
  return b;
}

client.on("advertise", (channels) => {
  for (const ch of channels) {
    topics.set(ch.id, ch.topic);
    subscriptions.set(client.subscribe(ch.id), ch.topic);
    advertised += 1;
  }
  if (stall) setTimeout(() => ws._socket.pause(), 100);
  if (seekNs !== undefined && !seekSent) {
    seekSent = true;
    setTimeout(() => ws.send(playbackRequest(0, speed, seekNs, "kokone-check-seek")), 300);
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const sha = createHash("sha256").update(Buffer.from(data.buffer, data.byteOffset, data.byteLength)).digest("hex");
  received.push({ topic: subscriptions.get(subscriptionId), log_time_ns: timestamp.toString(), sha });
});
const done = () => {
  for (const r of received) process.stdout.write(JSON.stringify(r) + "\n");
  process.stderr.write(`live_client: ${advertised} channels advertised, ${received.length} messages received\n`);
  process.exit(0);
};
client.on("close", done);
client.on("error", (e) => {
  process.stderr.write(`live_client: ${e}\n`);
});
if (forMs !== undefined) setTimeout(() => { client.close(); done(); }, forMs);
