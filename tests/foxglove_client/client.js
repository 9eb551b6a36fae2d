// An independent Foxglove WebSocket client: the protocol's own library (@foxglove/ws-protocol) over `ws`,
// messages decoded with protobufjs from the schemas the server advertises (nothing of heave-hil's code).
//
//   node client.js URL TOPIC[,TOPIC...] TIMEOUT_S [ASSET_URI] [churn]
//
// Connects (retrying until the server listens), subscribes to the topics as soon as they are advertised,
// prints `subscribed TOPIC` per topic on stderr, and on the server's close (or the timeout) prints one JSON
// document on stdout: {topics: {topic: {schemaName, schemaEncoding, encoding, schema (base64), messages: [decoded]}},
// serverInfo, asset: the fetched ASSET_URI's bytes (base64) or its error, churnCycles}.
// With "churn", once subscribed it also keeps opening a second connection that subscribes to every channel
// and hangs up at its first message, again and again until the server goes: clients coming and going.
// Exit 0 when every topic was advertised, 1 otherwise (with why on stderr).
"use strict";

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const SDK_SUBPROTOCOL = "foxglove.sdk.v1";
const [url, topicList, timeoutArg, assetUri, churnArg] = process.argv.slice(2);
const wanted = new Set(topicList.split(",")); // insertion-ordered: subscribed in this order
const deadline = Date.now() + 1000 * Number(timeoutArg);
const seen = {}; // topic -> {schemaName, ..., type, messages}
const bySubscription = new Map();
let finished = false;
let serverInfo = null;
let asset = null;
let churnCycles = 0;
let churning = false;

function decoderFor(channel) {
  if (channel.encoding !== "protobuf") throw new Error(`${channel.topic}: encoding ${channel.encoding}, not protobuf`);
  const bytes = Buffer.from(channel.schema, "base64"); // binary schemas travel base64 in the advertisement
  const set = descriptor.FileDescriptorSet.decode(bytes);
  return protobuf.Root.fromDescriptor(set).lookupType(channel.schemaName);
}

function finish(code, why) {
  if (finished) return;
  finished = true;
  const out = {};
  for (const [topic, entry] of Object.entries(seen)) {
    const { type, ...rest } = entry;
    out[topic] = rest;
  }
  const missing = [...wanted].filter((t) => !(t in seen));
  if (missing.length) {
    code = 1;
    why = `not advertised: ${missing.join(", ")}` + (why ? `; ${why}` : "");
  }
  if (why) process.stderr.write(`client: ${why}\n`);
  process.stdout.write(JSON.stringify({ topics: out, serverInfo, asset, churnCycles }) + "\n", () => process.exit(code));
}

function churn() {
  if (finished) return;
  const ws = new WebSocket(url, [SDK_SUBPROTOCOL, FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  ws.on("error", () => {});
  ws.on("close", () => { if (!finished) setImmediate(churn); });
  const client = new FoxgloveClient({ ws });
  client.on("advertise", (channels) => { for (const channel of channels) client.subscribe(channel.id); });
  client.on("message", () => {
    churnCycles += 1;
    client.close(); // gone at its first message, with every subscription open
  });
}

function connect() {
  // foxglove-sdk's server speaks "foxglove.sdk.v1", the successor of the library's "foxglove.websocket.v1"
  // with the same messages: offer both, the server picks.
  const ws = new WebSocket(url, [SDK_SUBPROTOCOL, FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  let opened = false;
  ws.on("open", () => { opened = true; });
  ws.on("error", () => {}); // a refused connection before the server listens: retried below
  ws.on("close", () => {
    if (opened) return finish(0, ""); // the server closed: the session is over
    if (Date.now() > deadline) return finish(1, `could not connect to ${url}`);
    setTimeout(connect, 100); // the server is not listening yet
  });
  const client = new FoxgloveClient({ ws });
  client.on("serverInfo", (info) => {
    serverInfo = info;
    if (assetUri) client.fetchAsset(assetUri, 1);
  });
  client.on("fetchAssetResponse", (response) => {
    asset = response.status === 0
      ? { data: Buffer.from(response.data.buffer, response.data.byteOffset, response.data.byteLength).toString("base64") }
      : { error: response.error };
  });
  client.on("advertise", (advertised) => {
    // in the order given: a server that starts on the first subscription sees the first topic's at least
    const order = [...wanted];
    const channels = [...advertised].sort((a, b) => order.indexOf(a.topic) - order.indexOf(b.topic));
    for (const channel of channels) {
      if (!wanted.has(channel.topic) || channel.topic in seen) continue;
      let type;
      try {
        type = decoderFor(channel);
      } catch (err) {
        return finish(1, `${channel.topic}: cannot build a decoder from its schema: ${err.message}`);
      }
      seen[channel.topic] = { schemaName: channel.schemaName, schemaEncoding: channel.schemaEncoding,
                              encoding: channel.encoding, schema: channel.schema, type, messages: [] };
      bySubscription.set(client.subscribe(channel.id), channel.topic);
      process.stderr.write(`subscribed ${channel.topic}\n`);
    }
    if (churnArg === "churn" && !churning && Object.keys(seen).length === wanted.size) {
      churning = true; // after the main subscriptions went out: the session starts on those
      churn();
    }
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const topic = bySubscription.get(subscriptionId);
    if (topic === undefined) return;
    const entry = seen[topic];
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    const decoded = entry.type.toObject(entry.type.decode(bytes),
                                        { longs: String, enums: String, bytes: String, defaults: true, arrays: true });
    entry.messages.push({ log_time_ns: String(timestamp), message: decoded });
  });
}

setTimeout(() => finish(1, `timed out after ${timeoutArg} s`), Math.max(0, deadline - Date.now())).unref();
connect();
