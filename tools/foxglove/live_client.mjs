#!/usr/bin/env node
// A Foxglove WebSocket client built on Foxglove's own libraries: @foxglove/ws-protocol speaks
// the protocol, @foxglove/rosmsg parses the channels' ros2msg schemas and
// @foxglove/rosmsg2-serialization decodes the CDR messages, as the Foxglove app does.
//
//   node live_client.mjs --url ws://127.0.0.1:8765 --topic /joint_states --topic /clock
//                        [--optional /tf] [--topic /robot_description:1] [--count 20]
//                        [--timeout 60] [--max-array 64]
//   node live_client.mjs --url ... --latency /probe/small --latency /probe/image
//                        [--seconds 10] [--timeout 60]
//
// Dump mode (default): subscribes to each --topic (and each --optional one that is advertised)
// and prints one JSON document when every such topic has --count decoded messages: the server
// info, the channels, and per topic the messages with their log time [ns]. TOPIC:N asks for
// N messages of that topic instead of --count. Arrays longer than
// --max-array are shortened to their length and first elements.
// Latency mode: decodes each message of the --latency topics and compares its header stamp
// (or, for a std_msgs/Header, its stamp),
// which the publisher set to its wall clock, with this process's wall clock on arrival; after
// --seconds it prints counts and latency percentiles [ms] per topic. Every other channel
// advertised is subscribed to as well (--all-topics), to load the bridge as a viewer would.
// Exits 1 with what it got if --timeout [s] passes first, 2 on a protocol or decoding error.
import wsProtocol from '@foxglove/ws-protocol'; // CommonJS: no named exports
import { parse } from '@foxglove/rosmsg';
import { MessageReader } from '@foxglove/rosmsg2-serialization';
import WebSocket from 'ws';

import { plain } from './plain.mjs';

const { FoxgloveClient } = wsProtocol;
// The Foxglove SDK's server (foxglove-sdk, the bridge) speaks the same protocol under the name
// foxglove.sdk.v1 and refuses the old name; ws-protocol 0.7.5+ leaves the choice to the socket.
const SUBPROTOCOLS = ['foxglove.sdk.v1', FoxgloveClient.SUPPORTED_SUBPROTOCOL];

function parseArgs(argv) {
  const out = {
    url: 'ws://127.0.0.1:8765', topics: [], optional: [], latency: [], count: 20, counts: {},
    timeout: 60, maxArray: 64, seconds: 10, allTopics: false,
  };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    const next = () => {
      if (i + 1 >= argv.length) throw new Error(`${a} needs a value`);
      return argv[++i];
    };
    if (a === '--url') out.url = next();
    else if (a === '--topic' || a === '--optional') {
      const [topic, n] = next().split(':');
      (a === '--topic' ? out.topics : out.optional).push(topic);
      if (n !== undefined) out.counts[topic] = Number(n);
    }
    else if (a === '--latency') out.latency.push(next());
    else if (a === '--count') out.count = Number(next());
    else if (a === '--timeout') out.timeout = Number(next());
    else if (a === '--max-array') out.maxArray = Number(next());
    else if (a === '--seconds') out.seconds = Number(next());
    else if (a === '--all-topics') out.allTopics = true;
    else throw new Error(`unknown argument ${a}`);
  }
  if (!out.topics.length && !out.latency.length) throw new Error('give --topic or --latency');
  return out;
}

function percentile(sorted, q) {
  if (!sorted.length) return null;
  return sorted[Math.min(sorted.length - 1, Math.floor(q * sorted.length))];
}

function wallNs() {
  return BigInt(Math.round((performance.timeOrigin + performance.now()) * 1e6));
}

function main() {
  let opts;
  try {
    opts = parseArgs(process.argv.slice(2));
  } catch (err) {
    console.error(`live_client: ${err.message}`);
    process.exit(2);
  }
  const latencyMode = opts.latency.length > 0;
  const wanted = new Set(latencyMode ? opts.latency : [...opts.topics, ...opts.optional]);
  const required = latencyMode ? opts.latency : opts.topics;
  const result = { url: opts.url, server: null, channels: {}, messages: {}, errors: [] };
  const readers = new Map(); // subscription id -> { topic, reader }
  const lat = {}; // topic -> latencies [ms]
  const counts = {}; // topic -> messages, bytes
  let started = null;
  let finished = false;

  const ws = new WebSocket(opts.url, SUBPROTOCOLS);
  const client = new FoxgloveClient({ ws });

  const finish = (code) => {
    if (finished) return;
    finished = true;
    if (latencyMode) {
      const span = started === null ? 0 : Number(wallNs() - started) * 1e-9;
      result.latency = {};
      for (const topic of Object.keys(counts).sort()) {
        const v = (lat[topic] || []).slice().sort((a, b) => a - b);
        result.latency[topic] = {
          messages: counts[topic].messages, bytes: counts[topic].bytes,
          rate_hz: span > 0 ? counts[topic].messages / span : 0, samples: v.length,
          p50_ms: percentile(v, 0.5), p90_ms: percentile(v, 0.9), p99_ms: percentile(v, 0.99),
          max_ms: v.length ? v[v.length - 1] : null,
        };
      }
      result.seconds = span;
    }
    process.stdout.write(`${JSON.stringify(result)}\n`, () => {
      try { client.close(); } catch { /* already closed */ }
      process.exit(code);
    });
  };

  const timer = setTimeout(() => {
    result.errors.push(`timed out after ${opts.timeout} s`);
    finish(1);
  }, opts.timeout * 1000);

  const countOf = (t) => (t in opts.counts ? opts.counts[t] : opts.count);
  const enough = (t) => (result.messages[t] || []).length >= countOf(t);
  const complete = () => required.every(enough)
    && opts.optional.every((t) => !(t in result.channels) || enough(t));

  client.on('error', (err) => {
    result.errors.push(`websocket: ${err && err.message ? err.message : err}`);
    clearTimeout(timer);
    finish(2);
  });
  client.on('serverInfo', (info) => { result.server = info; });
  client.on('advertise', (channels) => {
    for (const ch of channels) {
      const watch = wanted.has(ch.topic) || (latencyMode && opts.allTopics);
      result.channels[ch.topic] = {
        id: ch.id, encoding: ch.encoding, schemaName: ch.schemaName,
        schemaEncoding: ch.schemaEncoding,
      };
      if (!watch) continue;
      if (wanted.has(ch.topic) && !latencyMode) result.channels[ch.topic].schema = ch.schema;
      if (ch.encoding !== 'cdr' || ch.schemaEncoding !== 'ros2msg') {
        result.errors.push(`${ch.topic}: encoding ${ch.encoding} with a ${ch.schemaEncoding} `
          + 'schema, not cdr with ros2msg');
        clearTimeout(timer);
        finish(2);
        return;
      }
      let reader;
      try {
        reader = new MessageReader(parse(ch.schema, { ros2: true }));
      } catch (err) {
        result.errors.push(`${ch.topic}: the ${ch.schemaName} schema does not parse: ${err}`);
        clearTimeout(timer);
        finish(2);
        return;
      }
      const sub = client.subscribe(ch.id);
      readers.set(sub, { topic: ch.topic, reader, decode: wanted.has(ch.topic) });
      counts[ch.topic] = { messages: 0, bytes: 0 };
    }
  });
  client.on('message', ({ subscriptionId, timestamp, data }) => {
    const arrived = wallNs();
    const entry = readers.get(subscriptionId);
    if (!entry || finished) return;
    counts[entry.topic].messages += 1;
    counts[entry.topic].bytes += data.byteLength;
    if (!entry.decode) return;
    let msg;
    try {
      msg = entry.reader.readMessage(data);
    } catch (err) {
      result.errors.push(`${entry.topic}: a message of ${data.byteLength} bytes does not `
        + `decode: ${err}`);
      clearTimeout(timer);
      finish(2);
      return;
    }
    if (latencyMode) {
      if (started === null) {
        started = arrived;
        setTimeout(() => { clearTimeout(timer); finish(0); }, opts.seconds * 1000);
      }
      const stamp = msg.header ? msg.header.stamp : msg.stamp; // a Header itself has .stamp
      if (stamp) {
        const sent = BigInt(stamp.sec) * 1000000000n + BigInt(stamp.nanosec);
        (lat[entry.topic] = lat[entry.topic] || []).push(Number(arrived - sent) * 1e-6);
      }
      return;
    }
    const box = (result.messages[entry.topic] = result.messages[entry.topic] || []);
    if (box.length < countOf(entry.topic)) {
      box.push({
        log_time: timestamp.toString(), bytes: data.byteLength,
        trailing_bytes: entry.reader.lastReadHadTrailingBytes()
          ? data.byteLength - entry.reader.lastReadByteLength() : 0,
        message: plain(msg, opts.maxArray),
      });
    }
    if (complete()) {
      clearTimeout(timer);
      finish(0);
    }
  });
}

main();
