#!/usr/bin/env node
// Read a rosbag2 MCAP bag with Foxglove's own libraries, the ones its app is built on:
// @mcap/core reads the file (zstd and lz4 chunks through @foxglove/wasm-zstd / wasm-lz4),
// @foxglove/rosmsg parses each channel's ros2msg schema and @foxglove/rosmsg2-serialization
// decodes every message. Reports, per topic, the schema, how many messages there are and how
// many decoded, and the first failure.
//
//   node check_bag.mjs BAG [--json] [--sample N]
//     BAG         a bag directory (its *.mcap files) or an .mcap file
//     --sample N  the report holds the first N decoded messages of each topic (as JSON)
//
// A message fails if it does not decode, or if it leaves more than 3 bytes unread (CDR ignores
// trailing bytes, so a schema that does not fit the bytes can still "decode"; up to 3 are the
// padding that Fast DDS adds to a multiple of 4). A file with a summary is read through its
// index (McapIndexedReader, as the app reads a local file); one without (a recorder that was
// killed) is read record by record (McapStreamReader) up to where it ends, and says so.
// Exits 0 if every message decoded, 1 if any failed, 2 if the bag cannot be read.
import fs from 'node:fs';
import path from 'node:path';
import { McapIndexedReader, McapStreamReader } from '@mcap/core';
import { parse } from '@foxglove/rosmsg';
import { MessageReader } from '@foxglove/rosmsg2-serialization';
import zstd from '@foxglove/wasm-zstd';
import lz4 from '@foxglove/wasm-lz4';

import { plain } from './plain.mjs';

const PADDING = 3; // bytes a DDS implementation may append to a message

const decompressHandlers = {
  zstd: (buffer, size) => zstd.decompress(buffer, Number(size)),
  lz4: (buffer, size) => lz4(buffer, Number(size)),
};

function mcapFiles(target) {
  const st = fs.statSync(target);
  if (!st.isDirectory()) return [target];
  const files = fs.readdirSync(target).filter((f) => f.endsWith('.mcap')).sort();
  if (!files.length) throw new Error(`${target}: no .mcap file in the directory`);
  return files.map((f) => path.join(target, f));
}

class Checker {
  constructor(sample) {
    this.sample = sample;
    this.topics = {}; // topic -> report
    this.readers = new Map(); // `${file}:${channel id}` -> { topic, reader | error }
    this.notes = [];
  }

  channel(file, ch, schema) {
    const key = `${file}:${ch.id}`;
    if (this.readers.has(key)) return;
    const t = (this.topics[ch.topic] = this.topics[ch.topic] || {
      schema: schema ? schema.name : '', schemaEncoding: schema ? schema.encoding : '',
      messageEncoding: ch.messageEncoding, messages: 0, decoded: 0, failed: 0,
      trailing: 0, firstError: null, samples: [],
    });
    let reader = null;
    let error = null;
    if (!schema) error = 'the channel has no schema';
    else if (schema.encoding !== 'ros2msg') error = `schema encoding ${schema.encoding}, not ros2msg`;
    else if (ch.messageEncoding !== 'cdr') error = `message encoding ${ch.messageEncoding}, not cdr`;
    else {
      try {
        reader = new MessageReader(parse(new TextDecoder().decode(schema.data), { ros2: true }));
      } catch (err) {
        error = `the ${schema.name} schema does not parse: ${err.message || err}`;
      }
    }
    if (error && !t.firstError) t.firstError = error;
    this.readers.set(key, { topic: ch.topic, reader, error });
  }

  message(file, msg) {
    const entry = this.readers.get(`${file}:${msg.channelId}`);
    if (!entry) throw new Error(`${file}: a message on channel ${msg.channelId}, never declared`);
    const t = this.topics[entry.topic];
    t.messages += 1;
    if (!entry.reader) {
      t.failed += 1;
      return;
    }
    try {
      const decoded = entry.reader.readMessage(msg.data);
      const rest = msg.data.byteLength - entry.reader.lastReadByteLength();
      if (rest > PADDING) {
        throw new Error(`${rest} of its ${msg.data.byteLength} bytes are left unread: the `
          + 'schema does not fit the message');
      }
      if (rest > 0) t.trailing += 1;
      t.decoded += 1;
      if (t.samples.length < this.sample) {
        t.samples.push({ log_time: msg.logTime.toString(), message: plain(decoded) });
      }
    } catch (err) {
      t.failed += 1;
      if (!t.firstError) {
        t.firstError = `message at log time ${msg.logTime} ns: ${err.message || err}`;
      }
    }
  }
}

async function readIndexed(file, checker) {
  const fh = await fs.promises.open(file, 'r');
  try {
    const size = (await fh.stat()).size;
    const readable = {
      size: async () => BigInt(size),
      read: async (offset, length) => {
        const buf = Buffer.alloc(Number(length));
        await fh.read(buf, 0, Number(length), Number(offset));
        return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
      },
    };
    const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
    for (const ch of reader.channelsById.values()) {
      checker.channel(file, ch, reader.schemasById.get(ch.schemaId));
    }
    for await (const msg of reader.readMessages()) checker.message(file, msg);
    return 'indexed';
  } finally {
    await fh.close();
  }
}

function readStreamed(file, checker) {
  const reader = new McapStreamReader({ decompressHandlers });
  reader.append(new Uint8Array(fs.readFileSync(file)));
  const schemas = new Map();
  try {
    for (let rec; (rec = reader.nextRecord());) {
      if (rec.type === 'Schema') schemas.set(rec.id, rec);
      else if (rec.type === 'Channel') checker.channel(file, rec, schemas.get(rec.schemaId));
      else if (rec.type === 'Message') checker.message(file, rec);
    }
  } catch (err) {
    checker.notes.push(`${file}: reading stopped at a damaged record: ${err.message || err}`);
  }
  if (!reader.done()) {
    checker.notes.push(`${file}: the file ends without a footer (its writer was killed); `
      + `${reader.bytesRemaining()} bytes of an incomplete record at its end were not read`);
  }
  return 'streamed';
}

async function main() {
  const args = process.argv.slice(2);
  const json = args.includes('--json');
  let sample = 0;
  const targets = [];
  for (let i = 0; i < args.length; i++) {
    if (args[i] === '--sample') sample = Number(args[++i]);
    else if (args[i] !== '--json') targets.push(args[i]);
  }
  if (targets.length !== 1 || !(sample >= 0)) {
    console.error('usage: node check_bag.mjs BAG [--json] [--sample N]');
    process.exit(2);
  }
  await zstd.isLoaded;
  await lz4.isLoaded;
  const checker = new Checker(sample);
  const files = {};
  try {
    for (const file of mcapFiles(targets[0])) {
      try {
        files[file] = await readIndexed(file, checker);
      } catch (err) {
        checker.notes.push(`${file}: no usable index (${err.message || err}); read record by `
          + 'record instead');
        files[file] = readStreamed(file, checker);
      }
    }
  } catch (err) {
    console.error(`check_bag: ${err.message || err}`);
    process.exit(2);
  }
  const topics = Object.fromEntries(Object.entries(checker.topics).sort());
  const total = Object.values(topics).reduce((n, t) => n + t.messages, 0);
  const failed = Object.values(topics).reduce((n, t) => n + t.failed, 0);
  const report = { bag: targets[0], files, messages: total, failed, topics, notes: checker.notes };
  if (json) {
    console.log(JSON.stringify(report, null, 1));
  } else {
    const w = Math.max(5, ...Object.keys(topics).map((t) => t.length));
    const sw = Math.max(6, ...Object.values(topics).map((t) => t.schema.length));
    console.log(`${'topic'.padEnd(w)}  ${'schema'.padEnd(sw)}  ${'messages'.padStart(8)}  `
      + `${'decoded'.padStart(8)}  ${'failed'.padStart(6)}`);
    for (const [name, t] of Object.entries(topics)) {
      console.log(`${name.padEnd(w)}  ${t.schema.padEnd(sw)}  ${String(t.messages).padStart(8)}  `
        + `${String(t.decoded).padStart(8)}  ${String(t.failed).padStart(6)}`
        + (t.firstError ? `  first failure: ${t.firstError}` : ''));
    }
    for (const note of checker.notes) console.log(`note: ${note}`);
    console.log(`${total} messages, ${total - failed} decoded, ${failed} failed `
      + `(${Object.values(files).join(', ')})`);
  }
  process.exit(failed ? 1 : 0);
}

main();
