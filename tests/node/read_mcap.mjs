// Independent MCAP reader (npm @mcap/core) for Shoal's tests: prints one JSON object with every
// channel (topic, message encoding, schema name and encoding), its message count from reading
// every message (CRCs validated by the reader), the first json message of each json channel, the
// metadata records (name -> {key: value}) and the attachments (name, media type, text).
// Usage: node read_mcap.mjs FILE.mcap
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";

const file = process.argv[2];
const handle = await open(file, "r");
try {
  const reader = await McapIndexedReader.Initialize({
    readable: new FileHandleReadable(handle),
    decompressHandlers: await loadDecompressHandlers(),
  });
  const channels = {};
  for (const ch of reader.channelsById.values()) {
    const schema = reader.schemasById.get(ch.schemaId);
    channels[ch.id] = {
      topic: ch.topic,
      message_encoding: ch.messageEncoding,
      schema_name: schema ? schema.name : "",
      schema_encoding: schema ? schema.encoding : "",
      schema_title: schema && schema.encoding === "jsonschema"
        ? JSON.parse(new TextDecoder().decode(schema.data)).title ?? "" : "",
      count: 0,
      first: null,
    };
  }
  let lastLogTime = -1n;
  let ordered = true;
  for await (const msg of reader.readMessages()) {
    const ch = channels[msg.channelId];
    ch.count += 1;
    if (msg.logTime < lastLogTime) ordered = false;
    lastLogTime = msg.logTime;
    if (ch.first === null && ch.message_encoding === "json") {
      ch.first = JSON.parse(new TextDecoder().decode(msg.data));
    }
  }
  const metadata = {};
  for await (const record of reader.readMetadata()) {
    metadata[record.name] = Object.fromEntries(record.metadata);
  }
  const attachments = [];
  for await (const a of reader.readAttachments()) {
    attachments.push({ name: a.name, media_type: a.mediaType,
                       text: new TextDecoder().decode(a.data) });
  }
  const stats = reader.statistics;
  console.log(JSON.stringify({
    channels: Object.values(channels),
    message_count: stats ? Number(stats.messageCount) : null,
    ordered,
    metadata,
    attachments,
  }));
} finally {
  await handle.close();
}
