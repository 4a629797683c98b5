// Studio benchmarks (prints figures, asserts nothing):
//  1. pointer-to-pixel latency of one 64-pixel dab (radius 32), split into server paint
//     (octex::paint), server pack (finding the changed slots, rewriting and diffing the GPU
//     pool, encoding), transfer (round trip minus server work), GPU upload (texSubImage2D)
//     and update-to-finished-frame (the next animation frame, drawn and read back);
//  2. frame rate while orbiting, on the fresh octex and on one grown past a million nodes.
// In headless Chromium here WebGL runs in software (SwiftShader): frame rates are those of a
// CPU rasterizer on this machine, not of a GPU.
// Usage: node e2e/bench.mjs [MODEL] [--nodes N] (default bunny.off, 1000000 nodes).
import path from "node:path";
import { launchBrowser, modelsDir, openPage, startStudio, stopStudio, tmpDir } from "./lib.mjs";

const args = process.argv.slice(2);
const model = args.find((a) => !a.startsWith("--") && !/^\d+$/.test(a)) ?? path.join(modelsDir, "bunny.off");
const ni = args.indexOf("--nodes");
const target = ni >= 0 ? Number(args[ni + 1]) : 1_000_000;
const dir = tmpDir("bench");
const st = await startStudio(model, path.join(dir, "bench.otx"));
process.on("exit", () => st.proc.kill("SIGKILL"));
const browser = await launchBrowser();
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
report("64-pixel dab (radius 32) on a fresh octex", await dabs(20, 32));
console.log(`orbit frame rate, ${(await page.evaluate(() => window.octexStudio.status.nodes)).toLocaleString()} nodes: ${(await orbitFps(5)).toFixed(1)} fps`);

// Grow the tree: a zig-zag of a 1-pixel brush over the whole view refines every line down to
// pixel-sized cells; each pass turns the model a little and paints another colour.
let nodes = await page.evaluate(() => window.octexStudio.status.nodes);
let pass = 0;
const tg = Date.now();
while (nodes < target && pass < 60) {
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
report(`64-pixel dab on the ${s.nodes.toLocaleString()}-node octex`, await dabs(10, 32));
await browser.close();
await stopStudio(st);
