// The server's share of pointer-to-pixel, without a browser (prints figures, asserts nothing).
// A Node WebSocket client sends 64-pixel dabs (radius 32) to `octex studio` and times each one
// until the pool update that carries it arrives, split into server paint (octex::paint), server
// pack (finding the changed slots, rewriting and diffing the GPU pool, encoding) and transfer
// (the rest of the round trip: JSON, the socket, tokio, the client's event loop). What a page
// adds on top is the GPU upload and one frame, which need a real GPU to mean anything
// (`e2e/bench.mjs` measures them in whatever WebGL the browser has).
// First on the fresh octex, then after growing it past N nodes with broad soft strokes from
// many directions; dabs are 100 ms apart, as a painter's clicks are at least.
// Usage: node --experimental-websocket e2e/latency.mjs [MODEL] [--nodes N] [--octex GROWN.otx]
//        (Node 22 and later need no flag; default bunny.off, 1000000 nodes)
import fs from "node:fs";
import path from "node:path";
import { modelsDir, startStudio, tmpDir } from "./lib.mjs";

const args = process.argv.slice(2);
const value = (flag) => (args.indexOf(flag) >= 0 ? args[args.indexOf(flag) + 1] : undefined);
const model =
  args.find((a, i) => !a.startsWith("--") && !/^\d+$/.test(a) && !args[i - 1]?.startsWith("--")) ??
  path.join(modelsDir, "bunny.off");
const target = Number(value("--nodes") ?? 1_000_000);
if (typeof WebSocket === "undefined") {
  console.error("error: this Node has no WebSocket; run with --experimental-websocket (Node 20/21)");
  process.exit(2);
}
const otx = path.join(tmpDir("latency"), "latency.otx");
// A grown octex to start from (copied: the run paints into it).
if (value("--octex")) fs.copyFileSync(value("--octex"), otx);
const st = await startStudio(model, otx);
process.on("exit", () => st.proc.kill("SIGKILL"));
const origin = st.url.replace(/\/$/, "");
const ws = new WebSocket(`${origin.replace("http", "ws")}/ws`, { headers: { Origin: origin } });
ws.binaryType = "arraybuffer";

let seq = 0;
let nodes = 0;
let bounds = null;
const acks = new Map();
const updates = new Map();
const waiters = [];
const wake = () => waiters.splice(0).forEach((f) => f());
const until = (cond) => new Promise((resolve) => {
  const check = () => (cond() ? resolve() : waiters.push(check));
  check();
});

ws.onmessage = (ev) => {
  const at = performance.now();
  if (typeof ev.data === "string") {
    const m = JSON.parse(ev.data);
    if (m.type === "ack") acks.set(m.seq, { ...m, at });
    if (m.type === "status") nodes = m.nodes;
  } else {
    const dv = new DataView(ev.data);
    const len = dv.getUint32(4, true);
    const h = JSON.parse(new TextDecoder().decode(new Uint8Array(ev.data, 8, len)));
    if (h.kind === "mesh" && !bounds) {
      const p = new Float32Array(ev.data, 8 + len, h.vertices * 3);
      const lo = [Infinity, Infinity, Infinity];
      const hi = [-Infinity, -Infinity, -Infinity];
      for (let i = 0; i < p.length; i++) {
        lo[i % 3] = Math.min(lo[i % 3], p[i]);
        hi[i % 3] = Math.max(hi[i % 3], p[i]);
      }
      bounds = { lo, hi };
    }
    if (h.kind === "pool" && h.seq !== undefined) updates.set(h.seq, { at, bytes: ev.data.byteLength });
  }
  wake();
};
await new Promise((resolve, reject) => {
  ws.onopen = resolve;
  ws.onerror = () => reject(new Error(`cannot connect to ${origin}/ws`));
});
await until(() => bounds !== null && nodes > 0);

// Camera::framing: the model's bounding sphere filling the view from `dir`.
function camera(dir, width, height) {
  const c = bounds.lo.map((l, i) => 0.5 * (l + bounds.hi[i]));
  const r = 0.5 * Math.hypot(...bounds.hi.map((h, i) => h - bounds.lo[i]));
  const n = Math.hypot(...dir);
  const dist = r / Math.sin((0.5 * 40 * Math.PI) / 180);
  const up = Math.abs(dir[1] / n) > 0.99 ? [0, 0, 1] : [0, 1, 0];
  return { eye: c.map((v, i) => v + (dir[i] / n) * dist), target: c, up, fov_y: 40, width, height };
}

async function stroke(cam, brush) {
  const s = ++seq;
  const t0 = performance.now();
  ws.send(JSON.stringify({ type: "stroke", seq: s, camera: cam, stroke: brush, settings: {} }));
  await until(() => acks.has(s) && (updates.has(s) || !acks.get(s).ok));
  const a = acks.get(s);
  if (!a.ok) throw new Error(`stroke refused: ${a.error}`);
  const u = updates.get(s);
  const serverPaint = a.paint_ms;
  const serverPack = a.pack_ms + a.encode_ms;
  const total = u.at - t0;
  if (process.env.LATENCY_DEBUG) console.log(`ack at ${(a.at - t0).toFixed(1)} update at ${(u.at - t0).toFixed(1)}`);
  return { serverPaint, serverPack, transfer: total - serverPaint - serverPack, total, bytes: u.bytes };
}

const med = (xs) => [...xs].sort((a, b) => a - b)[Math.floor(xs.length / 2)];
async function dabs(n) {
  const cam = camera([0, 0, 1], 1050, 774);
  const ts = [];
  for (let i = 0; i < n; i++) {
    const x = 525 + ((i % 5) - 2) * 40;
    const y = 387 + ((Math.floor(i / 5) % 4) - 1.5) * 40;
    ts.push(await stroke(cam, { color: [1, 0, 0], radius: 32, hardness: 0.8, points: [[x, y]] }));
    // A painter's dabs are further apart than a round trip: the server spends the gap on
    // the copy the next undo step needs (about 10 ms at a million nodes).
    await new Promise((r) => setTimeout(r, 100));
  }
  const cols = ["serverPaint", "serverPack", "transfer", "total"];
  console.log(`${n} dabs at ${nodes.toLocaleString("en")} nodes, medians in ms (bytes: median ${med(ts.map((t) => t.bytes))})`);
  console.log(cols.map((c) => c.padStart(12)).join(""));
  console.log(cols.map((c) => med(ts.map((t) => t[c])).toFixed(1).padStart(12)).join(""));
}

console.log(`model ${model}`);
await dabs(20);
for (let k = 0; nodes < target && k < 400; k++) {
  const a = k * 2.4;
  const cam = camera([Math.cos(a), Math.sin(k * 0.37), Math.sin(a)], 2100, 1548);
  for (const [radius, color] of [[1000, [0.1, 0.8, 0.3]], [500, [0.8, 0.1, 0.5]]]) {
    await stroke(cam, { color, radius, hardness: 0, points: [[1050 - (k % 7) * 40, 774 + (k % 5) * 30]] });
  }
}
await dabs(20);
ws.close();
process.exit(0);
