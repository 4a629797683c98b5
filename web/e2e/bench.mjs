// Studio benchmarks (prints figures, asserts nothing):
//  1. live strokes (#14 item 2): a pointer moving at 2000 px/s, streamed as the page does it;
//     the lag from each pointer event to its texels uploaded (distribution and backlog), with
//     frames not drawn (the paint path alone) and drawn (what a user of this machine sees),
//     the server's paint and pack time per piece, and the frame time apart;
//  2. pointer-to-pixel latency of one 64-pixel dab (radius 32), split into server paint
//     (octex::paint), server pack (finding the changed slots, rewriting and diffing the GPU
//     pool, encoding), transfer (round trip minus server work), GPU upload (texSubImage2D)
//     and update-to-finished-frame (the next animation frame, drawn and read back);
//  3. frame rate while orbiting, on the fresh octex and on one grown past a million nodes,
//     and live strokes again on the grown octex.
// In headless Chromium here WebGL runs in software (SwiftShader): frame rates are those of a
// CPU rasterizer on this machine, not of a GPU.
//  4. opening: a second page on the running server, then the saved octex in a fresh server
//     (time to the first frame with the whole pool, bytes received), after growing.
// Usage: node e2e/bench.mjs [MODEL] [--nodes N] [--seconds S] [--speed PX_PER_S] [--octex FILE] [--live-only]
//        (default bunny.off, 1000000 nodes (0: do not grow), 4 s strokes at 2000 px/s; the
//        growth stops after 60 passes, about 0.75 M nodes on the bunny: for a 1 M-node tree
//        start from the one `e2e/latency.mjs` grows, with --octex and --nodes 0; --live-only: the
//        live strokes alone, on the given or fresh octex).
import fs from "node:fs";
import path from "node:path";
import { launchBrowser, modelsDir, openPage, startStudio, stopStudio, tmpDir } from "./lib.mjs";

const args = process.argv.slice(2);
const model = args.find((a, i) => !a.startsWith("--") && !args[i - 1]?.startsWith("--")) ?? path.join(modelsDir, "bunny.off");
const ni = args.indexOf("--nodes");
const target = ni >= 0 ? Number(args[ni + 1]) : 1_000_000;
const opt = (flag, d) => (args.indexOf(flag) >= 0 ? Number(args[args.indexOf(flag) + 1]) : d);
const seconds = opt("--seconds", 4);
const speed = opt("--speed", 2000);
const dir = tmpDir("bench");
// --octex GROWN.otx: start from a copy of it (e.g. the 1 M-node tree latency.mjs leaves).
if (args.indexOf("--octex") >= 0) fs.copyFileSync(args[args.indexOf("--octex") + 1], path.join(dir, "bench.otx"));
const st = await startStudio(model, path.join(dir, "bench.otx"));
process.on("exit", () => st.proc.kill("SIGKILL"));
let browser = await launchBrowser();
const page = await openPage(browser, st.url, { width: 1280, height: 800 });
const { width, height } = await page.evaluate(() => window.octexStudio.viewer.size());
console.log(`model ${model}, canvas ${width}x${height} CSS px, ${await page.evaluate(() => navigator.userAgent)}`);
console.log(`WebGL renderer: ${await page.evaluate(() => {
  const gl = window.octexStudio.viewer.renderer.getContext();
  const d = gl.getExtension("WEBGL_debug_renderer_info");
  return d ? gl.getParameter(d.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
})}`);

const med = (xs) => {
  const s = [...xs].sort((a, b) => a - b);
  return s[Math.floor(s.length / 2)];
};
const fmt = (x) => x.toFixed(1).padStart(7);

async function dabs(n, radius) {
  const box = await page.locator("#gl").boundingBox();
  await page.evaluate((r) => {
    document.getElementById("radius").value = String(r);
  }, radius);
  const t0 = await page.evaluate(() => window.octexStudio.timings.length);
  for (let i = 0; i < n; i++) {
    const x = width / 2 + ((i % 5) - 2) * 40;
    const y = height / 2 + (Math.floor(i / 5) % 4 - 1.5) * 40;
    const k = await page.evaluate(() => window.octexStudio.timings.length);
    await page.mouse.move(box.x + x, box.y + y);
    await page.mouse.down();
    await page.mouse.up();
    await page.waitForFunction((k) => window.octexStudio.timings.length > k, k, { timeout: 60000 });
  }
  return page.evaluate((t0) => window.octexStudio.timings.slice(t0), t0);
}

function report(title, ts) {
  const cols = ["serverPaint", "serverPack", "transfer", "gpuUpload", "toPixels", "total"];
  console.log(`\n${title}: ${ts.length} dabs, medians in ms (bytes sent: median ${med(ts.map((t) => t.bytes))})`);
  console.log(cols.map((c) => c.padStart(11)).join(""));
  console.log(cols.map((c) => fmt(med(ts.map((t) => t[c]))).padStart(11)).join(""));
}

// ---- live strokes (#14 item 2) ----
// A live stroke driven like a real pointer: mouse events go through the browser's input
// pipeline (CDP Input.dispatchMouseEvent, not awaited one by one) every 8 ms (a 125 Hz
// mouse), each at the position a pointer moving at `speed` px/s has reached by then, along
// an ellipse over the middle of the model. The page streams them (`begin`, `points`, `end`)
// and records, per message, the time from its oldest pointer event (the event's timeStamp)
// to the pool texels it changed uploaded (texSubImage2D done: ready for the next frame).
// `drawing: false` makes three.js draw nothing during the stroke, so the figure is the
// paint path alone; with drawing on, pointer events also wait for the frames (software GL
// here: about 150 ms each). The frame time is reported apart.
const pct = (xs, q) => {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? s[Math.min(s.length - 1, Math.floor(q * s.length))] : NaN;
};

async function onModel(points) {
  return page.evaluate((pts) => pts.every(([x, y]) => window.octexStudio.viewer.pick(x, y) !== null), points);
}

async function livePath() {
  // The largest ellipse around the canvas centre (down to 30x20 px) whose points all hit.
  for (let k = 0; k < 8; k++) {
    const ax = width * 0.14 * 0.8 ** k;
    const ay = height * 0.1 * 0.8 ** k;
    const ring = Array.from({ length: 64 }, (_, i) => {
      const a = (i / 64) * 2 * Math.PI;
      return [width / 2 + ax * Math.cos(a), height / 2 + ay * Math.sin(a)];
    });
    if (await onModel(ring)) return ring;
  }
  throw new Error("no ellipse around the canvas centre lies on the model");
}

async function liveStroke({ seconds, speed, radius, drawing }) {
  const box = await page.locator("#gl").boundingBox();
  const ring = await livePath();
  // Arc length along the closed polyline.
  const seg = ring.map((p, i) => Math.hypot(ring[(i + 1) % ring.length][0] - p[0], ring[(i + 1) % ring.length][1] - p[1]));
  const perimeter = seg.reduce((a, b) => a + b, 0);
  const at = (s) => {
    s %= perimeter;
    let i = 0;
    while (s > seg[i]) s -= seg[i++];
    const p = ring[i];
    const q = ring[(i + 1) % ring.length];
    const t = s / seg[i];
    return [box.x + p[0] + (q[0] - p[0]) * t, box.y + p[1] + (q[1] - p[1]) * t];
  };
  await page.evaluate(({ radius, drawing }) => {
    document.getElementById("radius").value = String(radius);
    document.getElementById("radius").dispatchEvent(new Event("input"));
    const app = window.octexStudio;
    // Frames off: three.js draws nothing (the page's frame loop and callbacks still run).
    const r = app.viewer.renderer;
    r.benchRender ??= r.render;
    r.render = drawing ? r.benchRender : () => {};
    // The server's paint and pack time of each piece, from its ack, by seq: joined with the
    // pieces once the stroke is over. (The ack is sent after the piece's update, but a
    // compressed update, or one queued behind it, is inflated asynchronously, so its piece is
    // recorded after the ack arrived: matching at the ack missed every piece once frames held
    // the page and the pieces grew past 16 KiB.)
    if (!app.benchOnText) {
      app.benchOnText = app.onText;
      app.benchAcks = new Map();
      app.onText = (m) => {
        app.benchOnText(m);
        if (m.type === "ack" && m.ok && m.paint_ms !== undefined) {
          app.benchAcks.set(m.seq, { serverPaint: m.paint_ms, serverPack: (m.pack_ms ?? 0) + (m.encode_ms ?? 0), serverFind: m.find_ms, slots: m.slots });
        }
      };
    }
    app.benchAcks.clear();
    // Frame intervals while the stroke runs (requestAnimationFrame to the next one that drew).
    app.benchFrames = [];
    let last = performance.now();
    let f0 = app.viewer.frames;
    const tick = () => {
      if (!app.benchFrames) return;
      const now = performance.now();
      if (app.viewer.frames !== f0) {
        app.benchFrames.push(now - last);
        f0 = app.viewer.frames;
        last = now;
      }
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }, { radius, drawing });
  const p0 = await page.evaluate(() => window.octexStudio.pieces.length);
  const cdp = await page.context().newCDPSession(page);
  const mouse = (type, [x, y]) =>
    cdp.send("Input.dispatchMouseEvent", { type, x, y, button: "left", buttons: type === "mouseReleased" ? 0 : 1, clickCount: 1 });
  const sent = [];
  let [x, y] = at(0);
  await mouse("mousePressed", [x, y]);
  const t0 = performance.now();
  let events = 0;
  await new Promise((resolve) => {
    const timer = setInterval(() => {
      const t = (performance.now() - t0) / 1000;
      [x, y] = at(t * speed);
      sent.push(mouse("mouseMoved", [x, y]));
      events++;
      if (t >= seconds) {
        clearInterval(timer);
        resolve();
      }
    }, 8);
  });
  const dispatched = (performance.now() - t0) / 1000;
  await Promise.all(sent);
  await mouse("mouseReleased", [x, y]);
  await page.waitForFunction(() => window.octexStudio.inflight.size === 0, null, { timeout: 120000 });
  const r = await page.evaluate((p0) => {
    const app = window.octexStudio;
    const frames = app.benchFrames;
    app.benchFrames = null;
    app.viewer.renderer.render = app.viewer.renderer.benchRender;
    app.viewer.invalidate();
    const pieces = app.pieces.slice(p0).map((p) => ({ ...p, ...app.benchAcks.get(p.seq) }));
    const seqs = new Set(pieces.map((p) => p.seq));
    const unmatched = [...app.benchAcks.keys()].filter((s) => !seqs.has(s)).length;
    return { pieces, frames, acks: app.benchAcks.size, unmatched };
  }, p0);
  await cdp.detach();
  return { ...r, events, dispatched, path: perimeter };
}

function reportLive(title, { pieces, frames, events, dispatched, acks, unmatched }, speed, drawing) {
  const lag = pieces.map((p) => p.toUpload);
  const third = Math.max(1, Math.floor(pieces.length / 3));
  const server = pieces.filter((p) => p.serverPaint !== undefined);
  console.log(`\n${title}`);
  console.log(
    `  ${events} pointer moves in ${dispatched.toFixed(2)} s at ${speed} px/s (${(events / dispatched).toFixed(0)}/s); ` +
      `${pieces.length} messages sent, ${server.length} pieces painted (the rest merged into the next: the painter's backlog)`,
  );
  console.log(
    `  pointer event -> texels uploaded, ms: p50 ${pct(lag, 0.5).toFixed(1)}, p90 ${pct(lag, 0.9).toFixed(1)}, ` +
      `p99 ${pct(lag, 0.99).toFixed(1)}, max ${Math.max(...lag).toFixed(1)}; within 30 ms: ${((lag.filter((l) => l <= 30).length / lag.length) * 100).toFixed(0)}%`,
  );
  console.log(
    `  backlog: median lag of the first third ${pct(lag.slice(0, third), 0.5).toFixed(1)} ms, of the last third ${pct(lag.slice(-third), 0.5).toFixed(1)} ms`,
  );
  // "n/a" where no piece has the figure (a percentile of nothing).
  const ms = (xs) => (xs.length ? `${pct(xs, 0.5).toFixed(1)} ms` : "n/a");
  console.log(
    `  per piece, medians: server paint ${ms(server.map((p) => p.serverPaint))}, server pack ${ms(server.map((p) => p.serverPack))}, ` +
      `event -> sent ${ms(pieces.map((p) => p.toSend))}, bytes ${server.length ? pct(server.map((p) => p.bytes), 0.5) : "n/a"} ` +
      `(${acks} acks with timings, ${unmatched} of them matching no piece)`,
  );
  if (frames?.length) {
    console.log(
      `  frame period during the stroke (${drawing ? "frames drawn, software GL" : "frames not drawn: the page's frame loop alone"}): ` +
        `median ${pct(frames, 0.5).toFixed(1)} ms, p90 ${pct(frames, 0.9).toFixed(1)} ms, ${frames.length} frames`,
    );
  }
  const f = (x) => (x === undefined ? "-" : x.toFixed(1));
  console.log(
    "  first pieces (lag / server paint / find slots / pack, ms; slots rewritten): " +
      pieces
        .slice(0, 8)
        .map((p) => `${f(p.toUpload)}/${f(p.serverPaint)}/${f(p.serverFind)}/${f(p.serverPack)}; ${p.slots ?? "-"}`)
        .join(", "),
  );
  const hist = [8, 16, 30, 60, 120, 250, 500, 1000, Infinity];
  let lo = 0;
  console.log(
    "  lag histogram: " +
      hist
        .map((hi) => {
          const n = lag.filter((l) => l > lo && l <= hi).length;
          const s = `${lo}-${hi === Infinity ? "" : hi} ms: ${n}`;
          lo = hi;
          return s;
        })
        .join(", "),
  );
}

async function lives(title) {
  // Interleaved: frames off, on, off, on (the machine is shared: compare within one run).
  for (const drawing of [false, true, false, true]) {
    const r = await liveStroke({ seconds, speed, radius: 16, drawing });
    reportLive(`${title}, frames ${drawing ? "drawn" : "not drawn"} (radius 16, ${seconds} s)`, r, speed, drawing);
  }
}

async function orbitFps(seconds) {
  return page.evaluate(async (seconds) => {
    const v = window.octexStudio.viewer;
    v.continuous = true;
    const f0 = v.frames;
    const t0 = performance.now();
    await new Promise((resolve) => {
      const step = () => {
        v.orbit.rotate(4, 0);
        if (performance.now() - t0 < seconds * 1000) requestAnimationFrame(step);
        else resolve();
      };
      requestAnimationFrame(step);
    });
    v.continuous = false;
    const dt = (performance.now() - t0) / 1000;
    return (v.frames - f0) / dt;
  }, seconds);
}

// Warm up (first stroke compiles, allocates the pool).
await dabs(2, 32);
const first = args.includes("--octex") ? "the given octex" : "the fresh octex";
await lives(`live stroke at ${speed} px/s on ${first}`);
if (args.includes("--live-only")) {
  await browser.close();
  await stopStudio(st);
  process.exit(0);
}
report(`64-pixel dab (radius 32) on ${first}`, await dabs(20, 32));
console.log(`orbit frame rate, ${(await page.evaluate(() => window.octexStudio.status.nodes)).toLocaleString()} nodes: ${(await orbitFps(5)).toFixed(1)} fps`);

// Grow the tree: a zig-zag of a 1-pixel brush over the whole view refines every line down to
// pixel-sized cells; each pass turns the model a little and paints another colour.
let nodes = await page.evaluate(() => window.octexStudio.status.nodes);
let pass = 0;
const tg = Date.now();
while (target > 0 && nodes < target && pass < 60) {
  const off = (pass * 1.37) % 5;
  nodes = await page.evaluate(
    async ({ width, height, off }) => {
      const app = window.octexStudio;
      const pts = [];
      for (let y = off, k = 0; y < height; y += 5, k++) {
        pts.push(k % 2 ? [width, y] : [0, y], k % 2 ? [0, y] : [width, y]);
      }
      await app.sendStroke(pts, app.viewer.cameraJson(), {
        radius: 1.2,
        hardness: 0.5,
        color: [Math.random(), Math.random(), Math.random()],
      });
      return app.status.nodes;
    },
    { width, height, off },
  );
  pass++;
  console.log(`  grow pass ${pass}: ${nodes.toLocaleString()} nodes (${((Date.now() - tg) / 1000).toFixed(0)} s)`);
  await page.evaluate((pass) => {
    window.octexStudio.viewer.orbit.rotate(45, pass % 2 ? 10 : -10);
    window.octexStudio.viewer.invalidate();
  }, pass);
}

const s = await page.evaluate(() => window.octexStudio.status);
console.log(`\ntree: ${s.nodes.toLocaleString()} nodes, ${(s.memory_bytes / 2 ** 20).toFixed(0)} MiB in the server, GPU pool ${(s.gpu_bytes / 2 ** 20).toFixed(0)} MiB`);
console.log(`orbit frame rate, ${s.nodes.toLocaleString()} nodes: ${(await orbitFps(8)).toFixed(1)} fps (software GL)`);
if (target > 0) await lives(`live stroke at ${speed} px/s on the ${s.nodes.toLocaleString()}-node octex`);
report(`64-pixel dab on the ${s.nodes.toLocaleString()}-node octex`, await dabs(10, 32));

// Opening: another page on the running server, then the saved file in a fresh server (what
// a user waits for): time to the model and the whole octex on screen (the first frame drawn
// after the pool, finished), and the bytes the page received.
async function openTimed(url) {
  const p = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  let bytes = 0;
  p.on("websocket", (ws) => ws.on("framereceived", (f) => (bytes += typeof f.payload === "string" ? Buffer.byteLength(f.payload) : f.payload.length)));
  const t0 = Date.now();
  await p.goto(url);
  await p.waitForFunction(() => window.octexStudio?.meshLoaded && window.octexStudio.status, null, { timeout: 300000 });
  const frame = await p.evaluate(() => new Promise((r) => window.octexStudio.viewer.afterNextFrame(() => r(performance.now()))));
  const nav = await p.evaluate(() => performance.timeOrigin);
  const ms = nav + frame - t0;
  await p.close();
  return { ms, bytes };
}
if (target > 0 || args.includes("--octex")) {
  const again = await openTimed(st.url);
  console.log(`\nopen a page on the running server (${s.nodes.toLocaleString()} nodes): ${(again.ms / 1000).toFixed(2)} s to the first frame, ${(again.bytes / 2 ** 20).toFixed(1)} MiB received`);
  await page.evaluate(() => window.octexStudio.save());
  await browser.close();
  await stopStudio(st);
  const b2 = await launchBrowser();
  const t0 = Date.now();
  const st2 = await startStudio(model, path.join(dir, "bench.otx"));
  const serverMs = Date.now() - t0;
  browser = b2;
  const fresh = await openTimed(st2.url);
  console.log(
    `open the saved ${s.nodes.toLocaleString()}-node octex: server ready in ${(serverMs / 1000).toFixed(2)} s, ` +
      `then the page's first frame in ${(fresh.ms / 1000).toFixed(2)} s (${(fresh.bytes / 2 ** 20).toFixed(1)} MiB received)`,
  );
  await b2.close();
  await stopStudio(st2);
} else {
  await browser.close();
  await stopStudio(st);
}
