// End-to-end tests of the studio in a real browser (Debian's Chromium, headless, WebGL2 in
// software through SwiftShader), driven by playwright-core. Run with `npm test` from web/
// after building the `octex` binary (web/e2e/run.sh does both). Prints one line per test and
// exits non-zero when any failed.
import fs from "node:fs";
import http from "node:http";
import path from "node:path";
import {
  Reporter,
  assert,
  drag,
  isRed,
  launchBrowser,
  modelsDir,
  cliHas,
  octex,
  openPage,
  paintDrag,
  pick,
  sampleOtx,
  screenshot,
  startStudio,
  status,
  stopStudio,
  tmpDir,
  waitReady,
  waitSaved,
} from "./lib.mjs";

const MODEL = path.join(modelsDir, process.env.OCTEX_E2E_MODEL ?? "fandisk.off");
const rep = new Reporter();
const browser = await launchBrowser();
const artifacts = process.env.OCTEX_E2E_ARTIFACTS ?? tmpDir("artifacts");
const studios = [];
process.on("exit", () => studios.forEach((s) => s.proc.kill("SIGKILL")));

async function studio(otx, port = 0) {
  const st = await startStudio(MODEL, otx, port);
  studios.push(st);
  st.proc.on("exit", () => studios.splice(studios.indexOf(st), 1));
  return st;
}

/** Where the stroke goes: a horizontal line through the canvas centre. */
async function strokeLine(page) {
  const { width, height } = await page.evaluate(() => window.octexStudio.viewer.size());
  const y = Math.round(height / 2);
  return { a: [Math.round(width / 2 - 60), y], b: [Math.round(width / 2 + 60), y], width, height };
}

/** Model points on the stroke's centre line and well away from it. */
async function probePoints(page, line) {
  const on = [];
  for (const t of [0.25, 0.5, 0.75]) {
    const x = line.a[0] + (line.b[0] - line.a[0]) * t;
    const p = await pick(page, x, line.a[1]);
    if (p) on.push([...p.point, ...p.normal]);
  }
  const off = [];
  for (const [dx, dy] of [[0, -110], [0, 110], [-200, 0], [200, 0], [0, -200], [0, 200]]) {
    const p = await pick(page, line.width / 2 + dx, line.a[1] + dy);
    if (p) off.push([...p.point, ...p.normal]);
  }
  return { on, off };
}

const red = (v) => v[0] > 0.6 && v[1] < 0.4 && v[2] < 0.4;
const white = (v) => v[0] > 0.9 && v[1] > 0.9 && v[2] > 0.9;
const haveSample = cliHas("sample");
const havePaint = cliHas("paint");
const haveInfo = cliHas("info");
function sampleOrSkip(otx, pts) {
  return haveSample ? sampleOtx(otx, MODEL, pts) : null;
}

// ---------------------------------------------------------------------------------------
const dirA = tmpDir("main");
const otxA = path.join(dirA, "fandisk.otx");
const stA = await studio(otxA);
const page = await openPage(browser, stA.url);
const line = await strokeLine(page);
const probes = await probePoints(page, line);

await rep.run("paint a stroke, save, octex sample finds it only where it went", async () => {
  assert(probes.on.length >= 2 && probes.off.length >= 2, `probe points on the model: ${JSON.stringify(probes)}`);
  const n0 = (await status(page)).nodes;
  await paintDrag(page, line.a, line.b);
  const s = await status(page);
  assert(s.nodes > n0, `nodes grew (${n0} -> ${s.nodes})`);
  await page.keyboard.press("Control+s");
  await waitSaved(page);
  const on = sampleOrSkip(otxA, probes.on);
  if (on) {
    assert(on.every(red), `red on the stroke: ${JSON.stringify(on)}`);
    const off = sampleOrSkip(otxA, probes.off);
    assert(off.every(white), `white elsewhere: ${JSON.stringify(off)}`);
  }
});

await rep.run("a screenshot shows the painted colour on the model", async () => {
  const img = await screenshot(page, path.join(artifacts, "painted.png"));
  const mid = [(line.a[0] + line.b[0]) / 2, line.a[1]];
  const onPx = [0.3, 0.5, 0.7].map((t) => img.at(line.a[0] + (line.b[0] - line.a[0]) * t, line.a[1]));
  assert(onPx.every(isRed), `red pixels on the stroke: ${JSON.stringify(onPx)}`);
  const offPx = img.at(mid[0], mid[1] - 110);
  assert(!isRed(offPx), `not red away from the stroke: ${offPx}`);
});

await rep.run("the page shows per pixel what the file holds (GPU walk = octex sample)", async () => {
  if (!haveSample) return console.log("      (skipped: no `octex sample`)");
  await page.selectOption("#view", "channel:0"); // unlit: pixel = channel value
  await page.waitForTimeout(300);
  const img = await screenshot(page);
  await page.selectOption("#view", "shaded");
  const near = (a, b, tol) => a.every((v, k) => Math.abs(v - b[k]) <= tol);
  const probes = [];
  for (let y = line.a[1] - 24; y <= line.a[1] + 24; y += 6) {
    for (let x = line.a[0] - 24; x <= line.b[0] + 24; x += 12) {
      const c = img.at(x, y);
      // Only pixels inside a flat patch: edges of cells and of the brush fall between pixels.
      const flat = [[-2, 0], [2, 0], [0, -2], [0, 2]].every(([dx, dy]) => near(img.at(x + dx, y + dy), c, 3));
      const q = flat && (await pick(page, x + 0.5, y + 0.5));
      if (q) probes.push({ x, y, c, q });
    }
  }
  // All points in one `octex sample` call (its answers do not depend on the points' order).
  const values = sampleOtx(otxA, MODEL, probes.map(({ q }) => [...q.point, ...q.normal]));
  const compared = probes.length;
  const bad = [];
  probes.forEach(({ x, y, c }, i) => {
    if (!near(values[i].map((k) => k * 255), c, 12)) bad.push([x, y, values[i], c]);
  });
  console.log(`      ${compared} pixels compared, ${bad.length} differ`);
  assert(compared >= 20, `compared ${compared} pixels`);
  assert(bad.length <= compared * 0.02, `${bad.length} of ${compared} pixels differ from the file: ${JSON.stringify(bad.slice(0, 4))}`);
});

await rep.run("orbiting (right drag, Alt+drag, orbit mode) never paints", async () => {
  const s0 = await status(page);
  await drag(page, [300, 300], [420, 330], { button: "right" });
  await drag(page, [300, 300], [360, 280], { modifiers: ["Alt"] });
  await page.click("#mode-orbit");
  await drag(page, [300, 300], [240, 340]);
  await page.click("#mode-paint");
  await page.waitForTimeout(300);
  const s1 = await status(page);
  assert(s1.revision === s0.revision && s1.nodes === s0.nodes, `no change: ${s0.revision}/${s0.nodes} -> ${s1.revision}/${s1.nodes}`);
  const cam = await page.evaluate(() => window.octexStudio.viewer.cameraJson());
  assert(cam.eye.some((v) => Number.isFinite(v)), "camera moved and is finite");
});

await rep.run("undo removes the stroke, redo restores it (buttons and keys)", async () => {
  // Back to the view of the stroke: reload the page (the camera is framed afresh).
  await page.reload();
  await waitReady(page);
  const s0 = await status(page);
  await page.keyboard.press("Control+z");
  await page.waitForFunction((r) => window.octexStudio.status.revision > r, s0.revision);
  await page.waitForTimeout(200);
  let img = await screenshot(page, path.join(artifacts, "undone.png"));
  const x = (line.a[0] + line.b[0]) / 2;
  assert(!isRed(img.at(x, line.a[1])), `undone: ${img.at(x, line.a[1])}`);
  await page.click("#save");
  await waitSaved(page);
  const u = sampleOrSkip(otxA, probes.on);
  if (u) assert(u.every(white), `white after undo: ${JSON.stringify(u)}`);
  const s1 = await status(page);
  await page.keyboard.press("Control+Shift+z");
  await page.waitForFunction((r) => window.octexStudio.status.revision > r, s1.revision);
  await page.waitForTimeout(200);
  img = await screenshot(page, path.join(artifacts, "redone.png"));
  assert(isRed(img.at(x, line.a[1])), `redone: ${img.at(x, line.a[1])}`);
  await page.click("#save");
  await waitSaved(page);
  const r = sampleOrSkip(otxA, probes.on);
  if (r) assert(r.every(red), `red after redo: ${JSON.stringify(r)}`);
});

await rep.run("two pages on the same file see each other's strokes", async () => {
  const other = await openPage(browser, stA.url);
  const r0 = await other.evaluate(() => window.octexStudio.revision);
  const l2 = { a: [line.a[0], line.a[1] + 40], b: [line.b[0], line.b[1] + 40] };
  await paintDrag(page, l2.a, l2.b);
  await other.waitForFunction((r) => window.octexStudio.revision > r, r0, { timeout: 10000 });
  await other.waitForTimeout(200);
  const img = await screenshot(other);
  assert(isRed(img.at((l2.a[0] + l2.b[0]) / 2, l2.a[1])), "the other page shows the stroke");
  await other.close();
});

await rep.run("a stroke replayed with `octex paint` gives the same octex", async () => {
  const script = await page.evaluate(async () => (await fetch("/api/script")).json());
  assert(script.views.length > 0, "the studio logged its strokes");
  await page.click("#save");
  await waitSaved(page);
  const file = path.join(dirA, "script.json");
  fs.writeFileSync(file, JSON.stringify(script));
  const replay = path.join(dirA, "replay.otx");
  if (!havePaint) {
    console.log("      (skipped: `octex paint` is not in this build yet)");
    return;
  }
  octex(["paint", MODEL, replay, "--script", file]);
  const a = fs.readFileSync(otxA);
  const b = fs.readFileSync(replay);
  if (!a.equals(b)) {
    // Byte-equal is the goal; fall back to equal lookups to say how they differ.
    const pts = [...probes.on, ...probes.off];
    assert(JSON.stringify(sampleOtx(otxA, MODEL, pts)) === JSON.stringify(sampleOtx(replay, MODEL, pts)), "same lookups");
    throw new Error("files differ in bytes but agree at the probes");
  }
});

// ---------------------------------------------------------------------------------------
await rep.run("a page on a foreign origin cannot connect; raw foreign Origin gets 403", async () => {
  const evil = await browser.newPage();
  await evil.route("http://evil.example/**", (r) =>
    r.fulfill({ contentType: "text/html", body: "<!doctype html><title>evil</title>" }),
  );
  await evil.goto("http://evil.example/");
  const res = await evil.evaluate(
    (url) =>
      new Promise((resolve) => {
        const ws = new WebSocket(url);
        ws.onopen = () => resolve("open");
        ws.onerror = () => resolve("error");
        setTimeout(() => resolve("timeout"), 5000);
      }),
    `ws://127.0.0.1:${stA.port}/ws`,
  );
  await evil.close();
  assert(res === "error", `foreign page's WebSocket: ${res}`);
  const code = await new Promise((resolve, reject) => {
    const req = http.request({
      host: "127.0.0.1",
      port: stA.port,
      path: "/ws",
      headers: {
        Origin: "http://evil.example",
        Connection: "Upgrade",
        Upgrade: "websocket",
        "Sec-WebSocket-Version": "13",
        "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
      },
    });
    req.on("response", (r) => resolve(r.statusCode));
    req.on("upgrade", () => resolve(101));
    req.on("error", reject);
    req.end();
  });
  assert(code === 403, `foreign Origin status ${code}`);
});

await rep.run("a message over the limit is refused (connection closed, no change)", async () => {
  const s0 = await status(page);
  const code = await page.evaluate(
    (url) =>
      new Promise((resolve) => {
        const ws = new WebSocket(url);
        ws.onopen = () => ws.send(JSON.stringify({ type: "stroke", seq: 1, pad: "x".repeat(2 << 20) }));
        ws.onclose = (e) => resolve(e.code);
        setTimeout(() => resolve("timeout"), 10000);
      }),
    `ws://127.0.0.1:${stA.port}/ws`,
  );
  assert(code === 1009, `close code ${code} (1009: message too big)`);
  const s1 = await status(page);
  assert(s1.revision === s0.revision, "no change");
  const tooBig = await page.evaluate(async () => {
    const r = await fetch("/api/open?name=huge.off", { method: "POST", body: new Uint8Array(65 << 20) });
    return r.status;
  });
  assert(tooBig === 413, `over-limit upload status ${tooBig}`);
});

await rep.run("pen pressure reaches the stroke; dropping a file opens it", async () => {
  const before = (await page.evaluate(async () => (await fetch("/api/script")).json())).views.length;
  const n0 = await page.evaluate(() => window.octexStudio.timings.length);
  await page.evaluate(([a, b]) => {
    const c = document.getElementById("gl");
    const r = c.getBoundingClientRect();
    const ev = (type, x, y, pressure) =>
      c.dispatchEvent(new PointerEvent(type, { bubbles: true, pointerId: 7, pointerType: "pen", button: 0,
        buttons: type === "pointerup" ? 0 : 1, pressure, clientX: r.left + x, clientY: r.top + y }));
    ev("pointerdown", a[0], a[1], 0.2);
    for (let i = 1; i <= 8; i++) ev("pointermove", a[0] + ((b[0] - a[0]) * i) / 8, a[1] + 30, 0.2 + 0.1 * i);
    ev("pointerup", b[0], a[1] + 30, 0);
  }, [line.a, line.b]);
  await page.waitForFunction((n) => window.octexStudio.timings.length > n, n0, { timeout: 20000 });
  const script = await page.evaluate(async () => (await fetch("/api/script")).json());
  const last = script.views.at(-1).strokes.at(-1);
  assert(script.views.length >= before, "stroke logged");
  // A pressure of 1 is written as [x, y].
  const p = last.points.map((q) => q[2] ?? 1);
  assert(p[0] > 0.15 && p[0] < 0.25 && p.at(-1) > 0.9, `pressures ${JSON.stringify(p)}`);
  // Drop a model file on the view.
  const text = fs.readFileSync(path.join(modelsDir, "camel.off"), "latin1");
  await page.evaluate((text) => {
    const dt = new DataTransfer();
    dt.items.add(new File([text], "camel.off"));
    const area = document.getElementById("view-area");
    area.dispatchEvent(new DragEvent("drop", { bubbles: true, cancelable: true, dataTransfer: dt }));
  }, text);
  await page.waitForFunction(() => /camel\.off$/.test(window.octexStudio.status?.model ?? "") && window.octexStudio.meshLoaded, null, {
    timeout: 20000,
  });
  assert(fs.existsSync(path.join(dirA, "camel.otx")), "camel.otx beside the first octex");
});

await rep.run("open another model from the page", async () => {
  const text = fs.readFileSync(path.join(modelsDir, "bull.off"));
  const s0 = await status(page);
  await page.setInputFiles("#open", { name: "bull.off", mimeType: "application/octet-stream", buffer: text });
  await page.waitForFunction((m) => window.octexStudio.status?.model !== m && window.octexStudio.meshLoaded, s0.model, {
    timeout: 20000,
  });
  const s1 = await status(page);
  assert(/bull\.off$/.test(s1.model) && /bull\.otx$/.test(s1.octex), `opened ${s1.model} -> ${s1.octex}`);
  assert(fs.existsSync(path.join(dirA, "bull.otx")), "bull.otx beside the first octex");
});
await page.close();

// ---------------------------------------------------------------------------------------
await rep.run("SIGKILL while painting: restart loads the autosaved strokes, the page reconnects", async () => {
  const dir = tmpDir("kill");
  const otx = path.join(dir, "fandisk.otx");
  let st = await studio(otx);
  const port = st.port;
  const p = await openPage(browser, st.url);
  const l = await strokeLine(p);
  const pr = await probePoints(p, l);
  await paintDrag(p, l.a, l.b);
  await waitSaved(p, 15000); // autosave
  // A second stroke, killed mid-flight (before its autosave).
  const l2 = { a: [l.a[0], l.a[1] + 50], b: [l.b[0], l.b[1] + 50] };
  await drag(p, l2.a, l2.b);
  await stopStudio(st, "SIGKILL");
  if (haveInfo) assert(octex(["info", otx]).length > 0, "octex info reads the file");
  st = await studio(otx, port);
  await p.waitForFunction(() => window.octexStudio.connected && window.octexStudio.meshLoaded, null, { timeout: 20000 });
  await p.waitForTimeout(300);
  const img = await screenshot(p, path.join(artifacts, "restarted.png"));
  assert(isRed(img.at((l.a[0] + l.b[0]) / 2, l.a[1])), "the autosaved stroke is back on screen");
  const v = sampleOrSkip(otx, pr.on);
  if (v) assert(v.every(red), `autosaved stroke in the file: ${JSON.stringify(v)}`);
  await p.close();
});

// ---------------------------------------------------------------------------------------
for (const st of studios) await stopStudio(st);
await browser.close();
for (const [c, have] of [["sample", haveSample], ["paint", havePaint], ["info", haveInfo]]) {
  if (!have) console.log(`note: \`octex ${c}\` is not in this build yet: its checks were skipped`);
}
console.log(`${rep.passed} passed, ${rep.failed} failed (screenshots in ${artifacts})`);
process.exit(rep.failed ? 1 : 0);
