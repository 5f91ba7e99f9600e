// An independent Foxglove WebSocket client (the protocol's published library) for the view's
// tests: connects to URL, prints the advertised channels as one JSON line, subscribes to
// TOPICS (comma-separated) and prints COUNT messages of each as JSON lines (topic, log time,
// the payload in base64), then exits 0; exits 1 after TIMEOUT_MS without them.
//   node client.js URL TOPICS COUNT TIMEOUT_MS
// It offers the subprotocol under both its names: foxglove.websocket.v1 (the library's) and
// foxglove.sdk.v1, the same protocol renamed, which the Foxglove SDK's server (and the ROS
// foxglove_bridge 3.x) accept; the library has no check of its own (ws-protocol 0.7.5).
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { WebSocket } = require("ws");

const [url, topicList, countText, timeoutText] = process.argv.slice(2);
const wanted = new Set(topicList.split(","));
const count = Number(countText);
const received = new Map();
const byId = new Map(); // subscription id -> topic
const subscribed = new Set(); // channel ids
const client = new FoxgloveClient({
  ws: new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"]),
});

const timer = setTimeout(() => {
  console.error(`timeout: got ${JSON.stringify([...received])}`);
  process.exit(1);
}, Number(timeoutText));

client.on("error", (error) => {
  console.error(`error: ${error}`);
  process.exit(1);
});
client.on("advertise", (channels) => {
  console.log(
    JSON.stringify({
      advertised: channels.map((c) => ({
        topic: c.topic,
        encoding: c.encoding,
        schemaName: c.schemaName,
        schemaEncoding: c.schemaEncoding,
      })),
    }),
  );
  for (const channel of channels) {
    if (wanted.has(channel.topic) && !subscribed.has(channel.id)) {
      subscribed.add(channel.id);
      byId.set(client.subscribe(channel.id), channel.topic);
      received.set(channel.topic, 0);
    }
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const topic = byId.get(subscriptionId);
  const seen = received.get(topic);
  if (seen >= count) return;
  received.set(topic, seen + 1);
  const bytes = Buffer.from(data.buffer, data.byteOffset, data.byteLength);
  console.log(JSON.stringify({ topic, logTime: timestamp.toString(), data: bytes.toString("base64") }));
  if ([...wanted].every((t) => (received.get(t) ?? 0) >= count)) {
    clearTimeout(timer);
    client.close();
    process.exit(0);
  }
});
