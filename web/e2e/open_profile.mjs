// Where the time to the first frame goes when a page opens a large octex (prints figures,
// asserts nothing): the arrival of each WebSocket message (size, time since navigation), the
// page's main-thread time by function (a CDP CPU profile, self time), and the first frame.
// Usage: node e2e/open_profile.mjs OCTEX.otx [MODEL] (default bunny.off; the octex is copied)
import fs from "node:fs";
import path from "node:path";
import { launchBrowser, modelsDir, startStudio, stopStudio, tmpDir } from "./lib.mjs";

const args = process.argv.slice(2);
const src = args[0];
const model = args[1] ?? path.join(modelsDir, "bunny.off");
const dir = tmpDir("openprof");
const otx = path.join(dir, "open.otx");
fs.copyFileSync(src, otx);
const t0 = Date.now();
const st = await startStudio(model, otx);
process.on("exit", () => st.proc.kill("SIGKILL"));
console.log(`server ready in ${((Date.now() - t0) / 1000).toFixed(2)} s`);
const browser = await launchBrowser();
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
await page.addInitScript(() => {
  const W = window.WebSocket;
  window.__msgs = [];
  window.WebSocket = class extends W {
    constructor(...a) {
      super(...a);
      this.addEventListener("message", (ev) => {
        const n = typeof ev.data === "string" ? ev.data.length : ev.data.byteLength;
        window.__msgs.push({ t: performance.now(), n, text: typeof ev.data === "string" ? ev.data.slice(0, 60) : null });
      });
    }
  };
});
const cdp = await page.context().newCDPSession(page);
await cdp.send("Profiler.enable");
await cdp.send("Profiler.setSamplingInterval", { interval: 1000 });
await cdp.send("Profiler.start");
const tNav = Date.now();
await page.goto(st.url);
await page.waitForFunction(() => window.octexStudio?.meshLoaded && window.octexStudio.status, null, { timeout: 300000 });
const frame = await page.evaluate(() => new Promise((r) => window.octexStudio.viewer.afterNextFrame(() => r(performance.now()))));
const origin = await page.evaluate(() => performance.timeOrigin);
const { profile } = await cdp.send("Profiler.stop");
console.log(`first frame ${((origin + frame - tNav) / 1000).toFixed(2)} s after navigation (page clock: ${(frame / 1000).toFixed(2)} s)`);
const msgs = await page.evaluate(() => window.__msgs);
let total = 0;
for (const m of msgs) {
  total += m.n;
  console.log(`  ${(m.t / 1000).toFixed(2)} s  ${(m.n / 1024).toFixed(0).padStart(7)} KiB ${m.text ?? "binary"}`);
}
console.log(`  ${(total / 2 ** 20).toFixed(1)} MiB received; frames drawn by then: ${await page.evaluate(() => window.octexStudio.viewer.frames)}`);
// Self time per function.
const byId = new Map(profile.nodes.map((n) => [n.id, n]));
const self = new Map();
const dts = profile.timeDeltas;
profile.samples.forEach((id, i) => {
  const n = byId.get(id);
  const k = `${n.callFrame.functionName || "(anon)"} ${n.callFrame.url.split("/").pop()}:${n.callFrame.lineNumber}`;
  self.set(k, (self.get(k) ?? 0) + (dts[i] ?? 0) / 1000);
});
console.log("main thread, self time (ms):");
[...self.entries()].sort((a, b) => b[1] - a[1]).slice(0, 25).forEach(([k, v]) => console.log(`  ${v.toFixed(0).padStart(7)}  ${k}`));
await browser.close();
await stopStudio(st);
