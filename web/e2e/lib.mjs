// Shared helpers of the studio's end-to-end tests and benchmarks: start `octex studio`,
// launch Debian's Chromium through playwright-core, drive strokes, read pixels.
import { spawn, spawnSync } from "node:child_process";
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";
import { decodePng } from "./png.mjs";

const here = path.dirname(fileURLToPath(import.meta.url));
export const repo = path.resolve(here, "../..");
export const octexBin = process.env.OCTEX_BIN ?? path.join(repo, "target/debug/octex");
export const modelsDir = process.env.OCTEX_MODELS ?? path.resolve(repo, "../shared/models");
export const chromiumPath = process.env.CHROMIUM ?? "/usr/bin/chromium";

export function tmpDir(tag) {
  return fs.mkdtempSync(path.join(os.tmpdir(), `octex-e2e-${tag}-`));
}

/** Starts `octex studio`; resolves once it printed its URL. */
export function startStudio(model, otx, port = 0, extra = []) {
  return new Promise((resolve, reject) => {
    const proc = spawn(octexBin, ["studio", model, "--octex", otx, "--port", String(port), "--no-open", ...extra], {
      stdio: ["ignore", "pipe", "pipe"],
    });
    let out = "";
    let err = "";
    const timer = setTimeout(() => reject(new Error(`studio did not start:\n${out}\n${err}`)), 30000);
    proc.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/http:\/\/127\.0\.0\.1:(\d+)\//);
      if (m) {
        clearTimeout(timer);
        resolve({ proc, url: m[0], port: Number(m[1]), stderr: () => err });
      }
    });
    proc.stderr.on("data", (d) => (err += d));
    proc.on("exit", (code) => {
      clearTimeout(timer);
      reject(new Error(`studio exited (${code}):\n${out}\n${err}`));
    });
  });
}

export function stopStudio(st, signal = "SIGTERM") {
  return new Promise((resolve) => {
    if (st.proc.exitCode !== null || st.proc.signalCode !== null) return resolve();
    st.proc.removeAllListeners("exit");
    st.proc.once("exit", () => resolve());
    st.proc.kill(signal);
  });
}

export async function launchBrowser() {
  return chromium.launch({
    executablePath: chromiumPath,
    headless: true,
    args: [
      "--no-sandbox",
      "--disable-gpu",
      "--disable-quic",
      "--no-first-run",
      "--disable-background-networking",
      "--disable-component-update",
      "--disable-sync",
      // WebGL2 in software (SwiftShader): there is no GPU on the test machine.
      "--use-gl=angle",
      "--use-angle=swiftshader",
      "--enable-unsafe-swiftshader",
      "--ignore-gpu-blocklist",
    ],
  });
}

/** Opens the studio page and waits until the model and the octex are on screen. */
export async function openPage(browser, url, viewport = { width: 1000, height: 700 }) {
  const page = await browser.newPage({ viewport });
  const errors = [];
  page.on("pageerror", (e) => errors.push(e.message));
  page.on("console", (m) => {
    if (m.type() === "error" && !/GPU stall/.test(m.text())) errors.push(m.text());
  });
  page.errors = errors;
  await page.goto(url);
  await waitReady(page);
  return page;
}

export async function waitReady(page, timeout = 30000) {
  await page.waitForFunction(() => window.octexStudio?.meshLoaded && window.octexStudio.status, null, {
    timeout,
  });
  await page.waitForTimeout(100);
}

/** The canvas's position on the page. */
export async function canvasBox(page) {
  return page.locator("#gl").boundingBox();
}

/** Drags from a to b (canvas pixels) in `steps` moves with the given mouse button. */
export async function drag(page, a, b, { button = "left", steps = 12, modifiers = [] } = {}) {
  const box = await canvasBox(page);
  for (const k of modifiers) await page.keyboard.down(k);
  await page.mouse.move(box.x + a[0], box.y + a[1]);
  await page.mouse.down({ button });
  for (let i = 1; i <= steps; i++) {
    const t = i / steps;
    await page.mouse.move(box.x + a[0] + (b[0] - a[0]) * t, box.y + a[1] + (b[1] - a[1]) * t);
  }
  await page.mouse.up({ button });
  for (const k of modifiers) await page.keyboard.up(k);
}

/** Drags a paint stroke and waits until its pixels are on screen. */
export async function paintDrag(page, a, b, opts) {
  const n0 = await page.evaluate(() => window.octexStudio.timings.length);
  await drag(page, a, b, opts);
  await page.waitForFunction((n) => window.octexStudio.timings.length > n, n0, { timeout: 30000 });
}

export async function status(page) {
  return page.evaluate(() => window.octexStudio.status);
}

export async function waitSaved(page, timeout = 15000) {
  await page.waitForFunction(() => window.octexStudio.status?.saved === true, null, { timeout });
}

/** Model-space point and normal under canvas pixel (x, y). */
export async function pick(page, x, y) {
  return page.evaluate(([x, y]) => window.octexStudio.viewer.pick(x, y), [x, y]);
}

/** The page as RGBA pixels, and a pixel getter in canvas coordinates. */
export async function screenshot(page, file) {
  const png = await page.screenshot(file ? { path: file } : {});
  const img = decodePng(png);
  const box = await canvasBox(page);
  img.at = (x, y) => {
    const i = (Math.round(box.y + y) * img.width + Math.round(box.x + x)) * 4;
    return [img.data[i], img.data[i + 1], img.data[i + 2]];
  };
  return img;
}

/** True for a clearly red pixel (the lit brush colour), false for white/grey shading. */
export function isRed([r, g, b]) {
  return r > 80 && r > 2 * g && r > 2 * b;
}

/** Runs the octex CLI; returns stdout (throws with stderr on failure). */
export function octex(args, opts = {}) {
  const r = spawnSync(octexBin, args, { encoding: "utf8", ...opts });
  if (r.status !== 0) throw new Error(`octex ${args.join(" ")}: ${r.stderr || r.stdout}`);
  return r.stdout;
}

/** Whether the CLI already has `cmd` (teammates' commands land during development). */
export function cliHas(cmd) {
  const r = spawnSync(octexBin, [cmd, "--help"], { encoding: "utf8" });
  return r.status === 0 && !new RegExp(`Usage: octex ${cmd}\\s*$`, "m").test(r.stdout);
}

/**
 * Looks the saved octex up with `octex sample` at model-space points ([x, y, z] or
 * [x, y, z, nx, ny, nz]); returns one value of `channel` per point.
 */
export function sampleOtx(otx, model, points, channel = "diffuse") {
  const dir = tmpDir("sample");
  const file = path.join(dir, "points.txt");
  fs.writeFileSync(file, points.map((p) => p.join(" ")).join("\n") + "\n");
  const out = JSON.parse(octex(["sample", otx, model, "--points", file]));
  fs.rmSync(dir, { recursive: true, force: true });
  return out.map((v) => v[channel]);
}

export class Reporter {
  constructor() {
    this.failed = 0;
    this.passed = 0;
  }
  /** Runs test `f`, unless E2E_ONLY is set and `name` does not contain it. */
  async run(name, f) {
    if (process.env.E2E_ONLY && !name.includes(process.env.E2E_ONLY)) return;
    const t = Date.now();
    try {
      await f();
      this.passed++;
      console.log(`ok    ${name} (${Date.now() - t} ms)`);
    } catch (e) {
      this.failed++;
      console.log(`FAIL  ${name}: ${e?.stack ?? e}`);
    }
  }
}

export function assert(cond, msg) {
  if (!cond) throw new Error(`assertion failed: ${msg}`);
}
