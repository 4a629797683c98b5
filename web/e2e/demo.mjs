// `octex demo --quick` in a browser: index.html opens from file:// in headless Chromium with
// no console error, no failed request and every image decoded; every table cell holds a
// number; a full-page screenshot goes to the artefacts.
//
// The Rust test (crates/octex-cli/tests/demo.rs) leaves its run in target/tmp/demo-quick;
// without it (or with OCTEX_DEMO_DIR unset and no such run) this runs `octex demo --quick`.
import fs from "node:fs";
import path from "node:path";
import { pathToFileURL } from "node:url";
import { assert, launchBrowser, octex, repo, Reporter, tmpDir } from "./lib.mjs";

const rep = new Reporter();
const artifacts = tmpDir("demo-artifacts");
let dir = process.env.OCTEX_DEMO_DIR ?? path.join(repo, "target/tmp/demo-quick");
if (!fs.existsSync(path.join(dir, "index.html"))) {
  dir = tmpDir("demo");
  console.log(`running octex demo --quick -o ${dir}`);
  octex(["demo", "--quick", "-o", dir], { cwd: repo });
}
const browser = await launchBrowser();

await rep.run("demo report: opens offline, no console errors, every image and cell", async () => {
  const page = await browser.newPage({ viewport: { width: 1200, height: 900 } });
  const errors = [];
  const requests = [];
  page.on("pageerror", (e) => errors.push(e.message));
  page.on("console", (m) => m.type() === "error" && errors.push(m.text()));
  page.on("requestfailed", (r) => errors.push(`request failed: ${r.url()}`));
  page.on("request", (r) => requests.push(r.url()));
  await page.goto(pathToFileURL(path.join(dir, "index.html")).href, { waitUntil: "load" });
  const imgs = await page.$$eval("img", (xs) => xs.map((i) => ({ src: i.getAttribute("src"), w: i.naturalWidth, ok: i.complete })));
  assert(imgs.length >= 10, `at least 10 pictures and plots, got ${imgs.length}`);
  for (const i of imgs) assert(i.ok && i.w > 0, `image ${i.src} decoded`);
  const cells = await page.$$eval("td.n", (xs) => xs.map((x) => x.textContent));
  assert(cells.length > 50, `number cells: ${cells.length}`);
  for (const c of cells) assert(/^-?[\d,]+(\.\d+)?$/.test(c), `cell ${JSON.stringify(c)} is a number`);
  const rows = await page.$$eval("tr", (xs) => xs.map((r) => [...r.children].map((c) => c.textContent.trim())));
  for (const r of rows) assert(r.every((c, k) => k === 0 || c.length > 0), `no empty cell in ${JSON.stringify(r)}`);
  const offsite = requests.filter((u) => !u.startsWith("file:"));
  assert(offsite.length === 0, `no network requests: ${offsite.join(", ")}`);
  await page.screenshot({ path: path.join(artifacts, "demo-index.png"), fullPage: true });
  assert(errors.length === 0, `console errors: ${errors.join(" | ")}`);
  await page.close();
});

await browser.close();
console.log(`${rep.passed} passed, ${rep.failed} failed (screenshot in ${artifacts})`);
process.exit(rep.failed ? 1 : 0);
