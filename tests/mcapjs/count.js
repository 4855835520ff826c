#!/usr/bin/env node
// Independent check of an MCAP file with Foxglove's TypeScript reader (@mcap/core).
// usage: node count.js FILE.mcap...   -> one JSON line per file on stdout:
//   mode: "indexed" (McapIndexedReader accepted the summary and indexes) or "stream"
//         (McapStreamReader, the fallback for files without a valid summary),
//   indexedError, channels: {topic: {messages, schema, messageEncoding, decodeErrors}},
//   messages, startTime/endTime (log time ns, as strings), metadata, attachments,
//   and for "stream" mode: done, bytesRemaining, streamError.
// Every protobuf payload is decoded with protobufjs from the schema stored in the file
// (what the Foxglove app does), every JSON payload is parsed.
"use strict";
const fs = require("node:fs");
const { McapIndexedReader, McapStreamReader } = require("@mcap/core");
const { FileHandleReadable } = require("@mcap/nodejs");
const { loadDecompressHandlers, protobufFromBinaryDescriptor } = require("@mcap/support");

function makeCounter() {
  const schemas = new Map(); // id -> record
  const channels = new Map(); // id -> record
  const decoders = new Map(); // channel id -> function(data) or null
  const out = { channels: {}, messages: 0, startTime: null, endTime: null, metadata: [], attachments: [] };
  function decoderFor(channel) {
    const schema = schemas.get(channel.schemaId);
    if (channel.messageEncoding === "json") return (d) => JSON.parse(Buffer.from(d).toString("utf8"));
    if (channel.messageEncoding === "protobuf" && schema) {
      const type = protobufFromBinaryDescriptor(schema.data).lookupType(schema.name);
      return (d) => type.toObject(type.decode(d), { longs: String });
    }
    return null;
  }
  return {
    out,
    schema(s) { schemas.set(s.id, s); },
    channel(c) { channels.set(c.id, c); },
    message(m) {
      const channel = channels.get(m.channelId);
      const topic = channel ? channel.topic : `<unknown channel ${m.channelId}>`;
      let entry = out.channels[topic];
      if (!entry) {
        const schema = channel && schemas.get(channel.schemaId);
        entry = out.channels[topic] = {
          messages: 0, schema: schema ? schema.name : null,
          messageEncoding: channel ? channel.messageEncoding : null, decodeErrors: 0,
        };
      }
      entry.messages += 1;
      out.messages += 1;
      const t = m.logTime;
      if (out.startTime === null || t < out.startTime) out.startTime = t;
      if (out.endTime === null || t > out.endTime) out.endTime = t;
      if (channel) {
        if (!decoders.has(channel.id)) decoders.set(channel.id, decoderFor(channel));
        const decode = decoders.get(channel.id);
        if (decode) {
          try { decode(m.data); } catch (e) { entry.decodeErrors += 1; }
        }
      }
    },
  };
}

async function readIndexed(path, decompressHandlers) {
  const fh = await fs.promises.open(path, "r");
  try {
    const reader = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(fh), decompressHandlers });
    const counter = makeCounter();
    for (const s of reader.schemasById.values()) counter.schema(s);
    for (const c of reader.channelsById.values()) counter.channel(c);
    for await (const m of reader.readMessages()) counter.message(m);
    for (const m of reader.metadataIndexes) counter.out.metadata.push(m.name);
    for (const a of reader.attachmentIndexes) counter.out.attachments.push(a.name);
    return { mode: "indexed", ...counter.out };
  } finally {
    await fh.close();
  }
}

async function readStream(path, decompressHandlers) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  const counter = makeCounter();
  let streamError = null;
  const handle = (record) => {
    switch (record.type) {
      case "Schema": counter.schema(record); break;
      case "Channel": counter.channel(record); break;
      case "Message": counter.message(record); break;
      case "Metadata": counter.out.metadata.push(record.name); break;
      case "Attachment": counter.out.attachments.push(record.name); break;
      default: break;
    }
  };
  try {
    for await (const data of fs.createReadStream(path)) {
      reader.append(data);
      for (let record; (record = reader.nextRecord()); ) handle(record);
    }
  } catch (e) {
    streamError = String(e && e.message ? e.message : e);
  }
  return { mode: "stream", ...counter.out, done: reader.done(), bytesRemaining: reader.bytesRemaining(), streamError };
}

async function main() {
  const paths = process.argv.slice(2);
  if (paths.length === 0) {
    process.stderr.write("usage: node count.js FILE.mcap...\n");
    process.exit(2);
  }
  const decompressHandlers = await loadDecompressHandlers();
  const replacer = (_k, v) => (typeof v === "bigint" ? v.toString() : v);
  for (const path of paths) {
    let result;
    try {
      result = await readIndexed(path, decompressHandlers);
      result.indexedError = null;
    } catch (e) {
      result = await readStream(path, decompressHandlers);
      result.indexedError = String(e && e.message ? e.message : e);
    }
    result.path = path;
    process.stdout.write(JSON.stringify(result, replacer) + "\n");
  }
}

main().catch((e) => {
  process.stderr.write(`${e && e.stack ? e.stack : e}\n`);
  process.exit(1);
});
