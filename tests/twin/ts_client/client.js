#!/usr/bin/env node
// The reference TypeScript client of the Foxglove WebSocket protocol (@foxglove/ws-protocol, over the `ws`
// package's WebSocket under node 20) against a live twin run (`twin run --live`): what a third-party tool built
// on Foxglove's own client library sees and can do. tests/twin/test_live_ts_client.py runs it.
//
//   node client.js --url ws://127.0.0.1:PORT [--subscribe /kpi,/tf] [--subprotocols P1,P2,...]
//                  [--name CLIENT] [--timeout SECONDS] [STEPS]
//
// It connects, waits for the server's serverInfo, services and channels, subscribes to the --subscribe topics
// (and /supervisor/pending, which the steps read), runs STEPS (a JSON array, run in order), and prints one JSON
// object a line on stdout for everything it got:
//
//   {"event": "open", "protocol": "foxglove.sdk.v1", "offered": [...]}      the subprotocol the server chose
//   {"event": "error", "message": "Unexpected server response: 400"}        no connection (exit status 2)
//   {"event": "serverInfo", ...}, {"event": "services", "names": [...]}, {"event": "channels", "topics": [...]}
//   {"event": "subscribed", "topic", "channelId", "encoding", "schemaName"}
//   {"event": "message", "topic", "logTimeNs", "bytes", "json"}             the first message of each topic
//   one line per step (below), then {"event": "summary", "messages": {topic: count}, "timeNs", "statuses"}
//
// Steps:
//
//   {"pending": true}                 wait for the next decision that waits for a verdict (a round not seen yet
//                                     with an undecided assignment): {"event": "pending", "round", "assignments"}
//   {"call": SERVICE, "request": {}}  call any advertised service with a JSON request: {"event": "call",
//                                     "service", "request", "ok": true, "response": {...}} or "ok": false and
//                                     "failure" (serviceCallFailure, or a service the server does not advertise)
//   {"getParameters": ["SR1"]}        {"event": "parameters", "op": "get", "values": {...}}
//   {"setParameters": {"SR2": 0.3}}   {"event": "parameters", "op": "set", "values": {...}} (the server's answer)
//   {"approveUntilEnd": true}         approve every pending decision (the rest of one a step vetoed in part too)
//                                     until the run ends and the server closes the connection:
//                                     {"event": "approvedUntilEnd", "rounds": N}
//
// In a request, the strings "$round", "$task" and "$worker" stand for the last pending decision's round and its
// first undecided assignment. A service the twin gains later is one more step, e.g. {"call":
// "/supervisor/whatif", "request": {"round": "$round", ...}}: callService() serves every service alike.
//
// The subprotocol: a foxglove-sdk server (the twin's) accepts only "foxglove.sdk.v1" and answers a client that
// offers only the classic "foxglove.websocket.v1" with HTTP 400. FoxgloveClient opens no WebSocket itself: its
// caller does, and the package's README constructs it with [FoxgloveClient.SUPPORTED_SUBPROTOCOL], which is
// "foxglove.websocket.v1". So this client offers both by default (openWebSocket); --subprotocols
// SUPPORTED_SUBPROTOCOL offers the package's constant alone, as that README does, and shows the refusal.
"use strict";

const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { WebSocket } = require("ws");

const SDK_SUBPROTOCOL = "foxglove.sdk.v1";
const PENDING_TOPIC = "/supervisor/pending";
const CALL_TIMEOUT_MS = 20000;

function parseArgs(argv) {
  // Both, once each (the `ws` package refuses a subprotocol offered twice).
  const both = [...new Set([SDK_SUBPROTOCOL, FoxgloveClient.SUPPORTED_SUBPROTOCOL])];
  const opts = { url: null, subscribe: [], subprotocols: both, name: "", timeoutS: 300, steps: [] };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    const value = () => {
      if (i + 1 >= argv.length) throw new Error(`${a} needs a value`);
      return argv[++i];
    };
    if (a === "--url") opts.url = value();
    else if (a === "--subscribe") opts.subscribe = value().split(",").filter(Boolean);
    else if (a === "--subprotocols") {
      // SUPPORTED_SUBPROTOCOL: the package's own constant, as its README's client template offers it
      opts.subprotocols = value().split(",").filter(Boolean)
        .map((p) => (p === "SUPPORTED_SUBPROTOCOL" ? FoxgloveClient.SUPPORTED_SUBPROTOCOL : p));
    }
    else if (a === "--name") opts.name = value();
    else if (a === "--timeout") opts.timeoutS = Number(value());
    else if (a.startsWith("--")) throw new Error(`unknown option ${a}`);
    else opts.steps = JSON.parse(a);
  }
  if (!opts.url) throw new Error("--url is required");
  if (!Array.isArray(opts.steps)) throw new Error("STEPS must be a JSON array");
  return opts;
}

function emit(obj) {
  process.stdout.write(JSON.stringify(obj, (_k, v) => (typeof v === "bigint" ? v.toString() : v)) + "\n");
}

/** The WebSocket a FoxgloveClient runs on: offers `subprotocols` (by default foxglove.sdk.v1 first). */
function openWebSocket(url, subprotocols) {
  return new WebSocket(url, subprotocols);
}

class LiveTwinClient {
  constructor(opts) {
    this.opts = opts;
    this.ws = openWebSocket(opts.url, opts.subprotocols);
    this.client = new FoxgloveClient({ ws: this.ws });
    this.serverInfo = null;
    this.services = new Map(); // name -> service
    this.channels = new Map(); // topic -> channel
    this.subs = new Map(); // subscription id -> topic
    this.counts = {};
    this.statuses = [];
    this.timeNs = null;
    this.pendingQueue = [];
    this.seenRounds = new Set();
    this.lastPending = null;
    this.replies = new Map(); // call id or parameter request id -> reply
    this.nextCall = 1;
    this.nextParams = 1;
    this.opened = false;
    this.closed = false;
    this.waiters = new Set();
    this.decoder = new TextDecoder();
    const c = this.client;
    c.on("open", () => {
      this.opened = true;
      emit({ event: "open", protocol: this.ws.protocol, offered: opts.subprotocols,
        supportedSubprotocol: FoxgloveClient.SUPPORTED_SUBPROTOCOL });
      this.poke();
    });
    c.on("error", (err) => {
      if (!this.opened) {
        emit({ event: "error", message: String(err && err.message ? err.message : err), offered: opts.subprotocols,
          supportedSubprotocol: FoxgloveClient.SUPPORTED_SUBPROTOCOL });
        process.exit(2);
      }
      emit({ event: "clientError", message: String(err && err.message ? err.message : err) });
    });
    c.on("close", (ev) => {
      this.closed = true;
      emit({ event: "closed", code: ev && ev.code, reason: ev && ev.reason ? String(ev.reason) : "" });
      this.poke();
    });
    c.on("serverInfo", (info) => {
      this.serverInfo = info;
      emit({ event: "serverInfo", name: info.name, capabilities: info.capabilities,
        supportedEncodings: info.supportedEncodings, sessionId: info.sessionId });
      this.poke();
    });
    c.on("advertise", (channels) => {
      for (const ch of channels) this.channels.set(ch.topic, ch);
      this.poke();
    });
    c.on("advertiseServices", (services) => {
      for (const s of services) this.services.set(s.name, s);
      this.poke();
    });
    c.on("status", (s) => this.statuses.push({ level: s.level, message: s.message }));
    c.on("time", ({ timestamp }) => {
      this.timeNs = timestamp;
    });
    c.on("message", ({ subscriptionId, timestamp, data }) => this.onMessage(subscriptionId, timestamp, data));
    c.on("serviceCallResponse", (r) => {
      this.replies.set(r.callId, { ok: true, encoding: r.encoding, data: r.data });
      this.poke();
    });
    c.on("serviceCallFailure", (f) => {
      this.replies.set(f.callId, { ok: false, failure: f.message });
      this.poke();
    });
    c.on("parameterValues", (p) => {
      if (p.id != null) this.replies.set(p.id, p.parameters);
      this.poke();
    });
  }

  onMessage(subscriptionId, timestamp, data) {
    const topic = this.subs.get(subscriptionId);
    if (topic === undefined) return;
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    const ch = this.channels.get(topic);
    const first = !(topic in this.counts);
    this.counts[topic] = (this.counts[topic] || 0) + 1;
    let json;
    if (ch && ch.encoding === "json" && (first || topic === PENDING_TOPIC)) json = JSON.parse(this.decoder.decode(bytes));
    if (first) emit({ event: "message", topic, logTimeNs: timestamp, bytes: bytes.byteLength, json });
    if (topic === PENDING_TOPIC) {
      this.pendingQueue.push(json);
      this.poke();
    }
  }

  // -- waiting -----------------------------------------------------------------------------------------
  /** Resolves with the first value `check()` returns other than undefined; rejects after `timeoutMs`, or when
   * the connection closes first. */
  waitFor(what, check, timeoutMs) {
    return new Promise((resolve, reject) => {
      const w = {
        check: () => {
          const v = check();
          if (v === undefined && !this.closed) return false;
          clearTimeout(w.timer);
          this.waiters.delete(w);
          if (v === undefined) reject(new Error(`the server closed the connection while waiting for ${what}`));
          else resolve(v);
          return true;
        },
      };
      w.timer = setTimeout(() => {
        this.waiters.delete(w);
        reject(new Error(`no ${what} within ${timeoutMs / 1000} s`));
      }, timeoutMs);
      this.waiters.add(w);
      w.check();
    });
  }

  poke() {
    for (const w of [...this.waiters]) w.check();
  }

  async ready(topics) {
    await this.waitFor("serverInfo", () => (this.serverInfo ? true : undefined), 20000);
    await this.waitFor("the services", () => (this.services.size ? true : undefined), 20000);
    await this.waitFor(`the channels ${topics.join(", ")}`,
      () => (topics.every((t) => this.channels.has(t)) ? true : undefined), 20000);
    emit({ event: "services", names: [...this.services.keys()].sort() });
    emit({ event: "channels", topics: [...this.channels.keys()].sort() });
    for (const topic of topics) {
      const ch = this.channels.get(topic);
      const id = this.client.subscribe(ch.id);
      this.subs.set(id, topic);
      emit({ event: "subscribed", topic, channelId: ch.id, encoding: ch.encoding, schemaName: ch.schemaName });
    }
  }

  /** The next decision of a round not in `seen` that waits for a verdict; `null` when the run ends first and
   * `orEnd`. */
  nextPending(timeoutMs, { orEnd = false, seen = this.seenRounds } = {}) {
    return this.waitFor(PENDING_TOPIC, () => {
      while (this.pendingQueue.length) {
        const p = this.pendingQueue.shift();
        if (!seen.has(p.round) && p.assignments.some((a) => !a.decided)) {
          seen.add(p.round);
          this.lastPending = p;
          return p;
        }
      }
      return orEnd && this.closed ? null : undefined;
    }, timeoutMs);
  }

  // -- services and parameters -----------------------------------------------------------------------
  /** Call `service` with the JSON `request`: {ok: true, response} or {ok: false, failure}. */
  async callService(service, request) {
    const s = this.services.get(service);
    if (s === undefined) {
      return { ok: false, failure: `the server advertises no service ${service}` };
    }
    const body = this.withName(request);
    const callId = this.nextCall++;
    this.client.sendServiceCallRequest({ serviceId: s.id, callId, encoding: "json",
      data: new TextEncoder().encode(JSON.stringify(body)) });
    const reply = await this.waitFor(`the answer of ${service}`, () => this.replies.get(callId), CALL_TIMEOUT_MS);
    this.replies.delete(callId);
    if (!reply.ok) return reply;
    return { ok: true, response: JSON.parse(this.decoder.decode(reply.data)) };
  }

  /** A JSON object request with the --name as its "client" (which the twin records), unless it names one. */
  withName(request) {
    const named = request !== null && typeof request === "object" && !Array.isArray(request) && this.opts.name
      && !("client" in request);
    return named ? { client: this.opts.name, ...request } : request;
  }

  async parameters(op, arg) {
    const id = `${op}-${this.nextParams++}`;
    if (op === "get") this.client.getParameters(arg, id);
    else this.client.setParameters(Object.entries(arg).map(([name, value]) => ({ name, value, type: "float64" })), id);
    const params = await this.waitFor("parameterValues", () => this.replies.get(id), CALL_TIMEOUT_MS);
    this.replies.delete(id);
    return Object.fromEntries(params.map((p) => [p.name, p.value]));
  }

  substitute(x) {
    if (typeof x === "string" && x.startsWith("$")) {
      const p = this.lastPending;
      if (p === null) throw new Error(`${x}: no decision has been pending yet`);
      const a = p.assignments.find((y) => !y.decided) || p.assignments[0];
      const known = { $round: p.round, $task: a.task, $worker: a.worker };
      if (!(x in known)) throw new Error(`unknown placeholder ${x} (one of ${Object.keys(known).join(", ")})`);
      return known[x];
    }
    if (Array.isArray(x)) return x.map((y) => this.substitute(y));
    if (x !== null && typeof x === "object") {
      return Object.fromEntries(Object.entries(x).map(([k, v]) => [k, this.substitute(v)]));
    }
    return x;
  }

  async step(s) {
    const timeoutMs = this.opts.timeoutS * 1000;
    if (s.pending) {
      const p = await this.nextPending(timeoutMs);
      emit({ event: "pending", round: p.round, t_s: p.t_s, assignments: p.assignments });
    } else if (s.call !== undefined) {
      const request = this.substitute(s.request === undefined ? {} : s.request);
      emit({ event: "call", service: s.call, request: this.withName(request),
        ...(await this.callService(s.call, request)) });
    } else if (s.getParameters !== undefined) {
      emit({ event: "parameters", op: "get", values: await this.parameters("get", s.getParameters) });
    } else if (s.setParameters !== undefined) {
      emit({ event: "parameters", op: "set", values: await this.parameters("set", s.setParameters) });
    } else if (s.approveUntilEnd) {
      // Its own rounds: a round a step vetoed in part waits for a verdict on the rest.
      const approved = new Set();
      let rounds = 0;
      for (;;) {
        const p = await this.nextPending(timeoutMs, { orEnd: true, seen: approved });
        if (p === null) break;
        const r = await this.callService("/supervisor/approve", { round: p.round });
        if (!r.ok || !r.response.ok) {
          if (this.closed) break; // the run ended between the prompt and the verdict
          emit({ event: "approveRefused", round: p.round, ...r });
        } else rounds++;
      }
      emit({ event: "approvedUntilEnd", rounds });
    } else {
      throw new Error(`unknown step ${JSON.stringify(s)}`);
    }
  }
}

async function main() {
  const opts = parseArgs(process.argv.slice(2));
  const deadline = setTimeout(() => {
    emit({ event: "fatal", message: `not done within --timeout ${opts.timeoutS} s` });
    process.exit(1);
  }, opts.timeoutS * 1000);
  const c = new LiveTwinClient(opts);
  await c.waitFor("the connection", () => (c.opened ? true : undefined), 20000);
  await c.ready([...new Set([...opts.subscribe, PENDING_TOPIC])]);
  for (const s of opts.steps) await c.step(s);
  emit({ event: "summary", messages: c.counts, timeNs: c.timeNs, statuses: c.statuses });
  clearTimeout(deadline);
  if (!c.closed) c.client.close();
  process.exit(0);
}

main().catch((err) => {
  emit({ event: "fatal", message: String(err && err.message ? err.message : err) });
  process.exit(1);
});
