// Browser tests of issue #14 (the studio for texture artists): framing at any scale, live
// painting, the brush cursor, shortcuts and per-browser settings, the eyedropper, symmetry,
// the panel at two window sizes, unsaved state, strokes that miss, strokes drawn while
// disconnected, starting from a model's texture, filtered display against `octex sample
// --footprint`, the level-of-detail cut, channels, and the thin wing against `octex sample`
// (painted on one side, and red above / blue below at coarse footprints).
// Run by web/e2e/run.sh after run.mjs; prints one line per test.
import fs from "node:fs";
import path from "node:path";
import zlib from "node:zlib";
import {
  Reporter,
  assert,
  drag,
  isRed,
  launchBrowser,
  modelsDir,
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

const rep = new Reporter();
const browser = await launchBrowser();
const studios = [];
process.on("exit", () => studios.forEach((s) => s.proc.kill("SIGKILL")));
async function studio(model, otx, port = 0, extra = []) {
  const st = await startStudio(model, otx, port, extra);
  studios.push(st);
  return st;
}
const BG = [0x2b, 0x2f, 0x36];
const red = (v) => v[0] > 0.6 && v[1] < 0.4 && v[2] < 0.4;

/** Share of canvas pixels that are not the background. */
async function modelShare(page) {
  const img = await screenshot(page);
  const { width, height } = await page.evaluate(() => window.octexStudio.viewer.size());
  let n = 0;
  let all = 0;
  for (let y = 2; y < height - 2; y += 4) {
    for (let x = 2; x < width - 2; x += 4) {
      const c = img.at(x, y);
      all++;
      if (Math.abs(c[0] - BG[0]) + Math.abs(c[1] - BG[1]) + Math.abs(c[2] - BG[2]) > 12) n++;
    }
  }
  return n / all;
}

/** An OFF file of `src` scaled by `s` and moved to `offset * s`. */
function scaledOff(src, s, offset, out) {
  const lines = fs.readFileSync(src, "latin1").split("\n");
  let i = 0;
  while (!lines[i].trim() || lines[i].startsWith("#")) i++;
  let head = lines[i].trim();
  let rest = i + 1;
  if (head === "OFF") {
    while (!lines[rest].trim() || lines[rest].startsWith("#")) rest++;
    head = lines[rest].trim();
    rest++;
  }
  const [nv] = head.split(/\s+/).map(Number);
  const body = lines.slice(rest).filter((l) => l.trim() && !l.startsWith("#"));
  const outLines = ["OFF", head];
  for (let k = 0; k < nv; k++) {
    const v = body[k].trim().split(/\s+/).map(Number);
    outLines.push(v.map((x, j) => (x + offset[j]) * s).join(" "));
  }
  outLines.push(...body.slice(nv));
  fs.writeFileSync(out, outLines.join("\n"));
}

// ---------------------------------------------------------------------------------------
await rep.run("any model appears framed on the first frame (1e-3 .. 1e5 units, anywhere)", async () => {
  const dir = tmpDir("scale");
  const shares = [];
  const nodes = [];
  for (const s of [1e-3, 1, 1e3, 1e5]) {
    const f = path.join(dir, `camel-${s}.off`);
    scaledOff(path.join(modelsDir, "camel.off"), s, [3, -2, 1.5], f);
    const st = await studio(f, path.join(dir, `camel-${s}.otx`));
    const page = await openPage(browser, st.url);
    const share = await modelShare(page);
    shares.push([s, share.toFixed(3)]);
    assert(share > 0.08, `scale ${s}: the model covers ${(share * 100).toFixed(1)}% of the first frame`);
    // Painting works at every scale (the camera's near plane follows the model).
    const { width, height } = await page.evaluate(() => window.octexStudio.viewer.size());
    const c = [width / 2, height / 2];
    const hit = await pick(page, c[0], c[1]);
    if (hit) {
      await paintDrag(page, [c[0] - 10, c[1]], [c[0] + 10, c[1]]);
      const s1 = await status(page);
      nodes.push([s, s1.nodes]);
      assert(s1.nodes > 1, `scale ${s}: the stroke painted (${s1.nodes} nodes)`);
      // The same stroke on the same view of the same shape refines about as far at every
      // scale (at 1e5 units, 3e5 from the origin, the core's pixel rays once carried an f32
      // error of a few percent and painted a few blocks in the wrong place).
      const [s0, n0] = nodes[0];
      assert(s1.nodes > 0.7 * n0 && s1.nodes < 1.3 * n0, `scale ${s}: ${s1.nodes} nodes, at scale ${s0}: ${n0}`);
    }
    // Zoomed far out, F frames again.
    await page.evaluate(() => {
      window.octexStudio.viewer.orbit.zoom(50);
      window.octexStudio.viewer.invalidate();
    });
    await page.waitForTimeout(200);
    const small = await modelShare(page);
    await page.keyboard.press("f");
    await page.waitForTimeout(300);
    const again = await modelShare(page);
    assert(again > 0.08 && again > small * 3, `scale ${s}: F reframes (${small} -> ${again})`);
    await page.close();
    await stopStudio(st);
  }
  console.log(`      model share of the first frame by scale: ${JSON.stringify(shares)}`);
  console.log(`      nodes after the same stroke, by scale: ${JSON.stringify(nodes)}`);
});

// ---------------------------------------------------------------------------------------
const dirA = tmpDir("s14");
const FAN = path.join(modelsDir, "fandisk.off");
const otxA = path.join(dirA, "fandisk.otx");
const stA = await studio(FAN, otxA);
const page = await openPage(browser, stA.url);
const { width: W, height: H } = await page.evaluate(() => window.octexStudio.viewer.size());

await rep.run("live painting: dabs land under the cursor while the pointer moves", async () => {
  const box = await page.locator("#gl").boundingBox();
  const y = Math.round(H / 2);
  const a = [Math.round(W / 2 - 80), y];
  await page.mouse.move(box.x + a[0], box.y + a[1]);
  await page.mouse.down();
  for (let i = 1; i <= 20; i++) await page.mouse.move(box.x + a[0] + 4 * i, box.y + y);
  // Still dragging: the paint is on the model already.
  await page.waitForFunction(() => window.octexStudio.pieces.length > 3, null, { timeout: 20000 });
  await page.waitForTimeout(300);
  const mid = await screenshot(page, path.join(tmpDir("live"), "mid-drag.png"));
  const px = mid.at(a[0] + 20, y);
  assert(isRed(px), `red under the stroke before the button is released: ${px}`);
  const n0 = await page.evaluate(() => window.octexStudio.strokesDone);
  await page.mouse.up();
  await page.waitForFunction((n) => window.octexStudio.strokesDone > n, n0, { timeout: 20000 });
  const pieces = await page.evaluate(() => window.octexStudio.pieces.map((p) => p.toUpload));
  const sorted = [...pieces].sort((p, q) => p - q);
  console.log(`      ${pieces.length} pieces; pointer event -> texels uploaded: median ${sorted[sorted.length >> 1].toFixed(1)} ms, max ${sorted.at(-1).toFixed(1)} ms (software GL, shared machine)`);
  const script = await page.evaluate(async () => (await fetch("/api/script")).json());
  const st = script.views.at(-1).strokes.at(-1);
  assert(st.pieces && st.pieces.length >= 1, `the stroke was painted in pieces: ${JSON.stringify(st.pieces)}`);
  const s = await status(page);
  assert(s.can_undo, "one undo step");
});

await rep.run("a stroke that touches no surface is not an undo step", async () => {
  await page.keyboard.press("Control+z");
  await page.waitForFunction(() => !window.octexStudio.status.can_undo, null, { timeout: 10000 });
  const n0 = await page.evaluate(() => window.octexStudio.strokesDone);
  await drag(page, [5, 5], [40, 8]);
  await page.waitForFunction((n) => window.octexStudio.strokesDone > n, n0, { timeout: 20000 });
  const s = await status(page);
  assert(!s.can_undo, "a stroke in the empty corner made no undo step");
  await page.keyboard.press("Control+Shift+z");
  await page.waitForFunction(() => window.octexStudio.status.can_undo, null, { timeout: 10000 });
});

await rep.run("the tab title and the status bar show unsaved changes", async () => {
  const seen = page.waitForFunction(
    () => window.octexStudio.status?.saved === false && document.title.startsWith("●") &&
      document.getElementById("status").textContent.includes("unsaved"),
    null,
    { polling: 20, timeout: 20000 },
  );
  await paintDrag(page, [W / 2 - 40, H / 2 + 30], [W / 2 + 40, H / 2 + 30]);
  await seen;
  let title;
  await page.keyboard.press("Control+s");
  await waitSaved(page);
  await page.waitForTimeout(100);
  title = await page.title();
  assert(!title.startsWith("●"), `saved title: ${title}`);
});

await rep.run("the brush cursor shows on the surface, with radius and hardness", async () => {
  const box = await page.locator("#gl").boundingBox();
  const c = [W / 2, H / 2 - 60];
  await page.mouse.move(box.x + c[0], box.y + c[1]);
  await page.waitForTimeout(400);
  const u = await page.evaluate(() => {
    const m = window.octexStudio.viewer;
    return { r: m.material.uniforms.uCursorRadius.value, h: m.material.uniforms.uCursorHardness.value };
  });
  assert(u.r > 0, `cursor radius ${u.r}`);
  const img = await screenshot(page);
  const r = Number(await page.inputValue("#radius"));
  const ring = [0, 1, 2, 3].map((k) => img.at(c[0] + Math.cos(k * 1.57) * r, c[1] + Math.sin(k * 1.57) * r));
  const bright = ring.filter((p) => p[0] > 200 && p[1] > 200 && p[2] > 200).length;
  assert(bright >= 2, `the ring is drawn at the radius: ${JSON.stringify(ring)}`);
});

await rep.run("shortcuts, the ? list, and brush settings kept per browser", async () => {
  const r0 = Number(await page.inputValue("#radius"));
  await page.keyboard.press("]");
  const r1 = Number(await page.inputValue("#radius"));
  assert(r1 > r0, `] grows the brush (${r0} -> ${r1})`);
  await page.keyboard.press("[");
  await page.keyboard.press("[");
  assert(Number(await page.inputValue("#radius")) < r1, "[ shrinks it");
  const h0 = Number(await page.inputValue("#hardness"));
  await page.keyboard.press("Shift+BracketLeft");
  assert(Number(await page.inputValue("#hardness")) < h0, "Shift+[ softens");
  await page.keyboard.press("5");
  assert(Number(await page.inputValue("#opacity")) === 0.5, "5 sets opacity 50%");
  await page.keyboard.press("e");
  assert(await page.evaluate(() => window.octexStudio.brushMode === "erase"), "E: eraser");
  await page.keyboard.press("b");
  assert(await page.evaluate(() => window.octexStudio.brushMode === "paint"), "B: brush");
  await page.keyboard.press("Shift+Slash");
  assert(await page.locator("#shortcuts").evaluate((d) => d.open), "? opens the shortcut list");
  await page.click("#shortcuts-close");
  const radius = await page.inputValue("#radius");
  await page.reload();
  await waitReady(page);
  assert((await page.inputValue("#radius")) === radius, "the radius survives a reload");
  assert(Number(await page.inputValue("#opacity")) === 0.5, "so does the opacity");
  await page.keyboard.press("0");
});

await rep.run("the eyedropper takes the octex value under the cursor (Alt+click)", async () => {
  await page.fill("#color", "#00ff00");
  const p = [W / 2, H / 2 + 30];
  const box = await page.locator("#gl").boundingBox();
  await page.keyboard.down("Alt");
  await page.mouse.move(box.x + p[0], box.y + p[1]);
  await page.mouse.down();
  await page.mouse.up();
  await page.keyboard.up("Alt");
  await page.waitForFunction(() => document.getElementById("color").value !== "#00ff00", null, { timeout: 10000 });
  const c = await page.inputValue("#color");
  const rgb = [1, 3, 5].map((i) => parseInt(c.slice(i, i + 2), 16));
  assert(rgb[0] > 180 && rgb[1] < 90, `picked the painted red: ${c}`);
  const recent = await page.evaluate(() => window.octexStudio.recent);
  assert(recent[0] === c, `recent colours start with it: ${recent}`);
});

for (const size of [{ width: 1280, height: 800 }, { width: 1920, height: 1080 }]) {
  await rep.run(`nothing in the panel is cut off at ${size.width}x${size.height}`, async () => {
    const p = await openPage(browser, stA.url, size);
    const bad = await p.evaluate(() => {
      const panel = document.getElementById("panel").getBoundingClientRect();
      const out = [];
      for (const el of document.querySelectorAll("#panel label, #panel button, #panel select, #panel input, #panel output, #status")) {
        if (el.offsetParent === null) continue;
        const r = el.getBoundingClientRect();
        if (el.id !== "status" && (r.right > panel.right + 0.5 || r.left < panel.left - 0.5)) out.push(`${el.id || el.textContent} sticks out`);
        if (el.scrollWidth > el.clientWidth + 1 && el.tagName !== "SELECT" && el.tagName !== "INPUT") out.push(`${el.id || el.textContent.trim().slice(0, 20)} is cut`);
      }
      const hard = document.getElementById("hardness-out");
      if (hard.scrollWidth > hard.clientWidth) out.push("hardness value cut");
      return out;
    });
    assert(bad.length === 0, bad.join("; "));
    await p.close();
  });
}

await rep.run("a scalar channel shows a value field, a colour channel a colour picker", async () => {
  const colorShown = await page.locator("#color-row").isVisible();
  const valueShown = await page.locator("#value-row").isVisible();
  assert(colorShown && !valueShown, "diffuse: colour only");
});

await rep.run("filtered display: the page shows what `octex sample --footprint` reads", async () => {
  await page.click("#save");
  await waitSaved(page);
  const root = await page.evaluate(() => window.octexStudio.viewer.material.uniforms.uRootSize.value);
  for (const fp of [root / 64, root / 512]) {
    // The view first: choosing a view applies the panel's filter setting, footprint 0.
    await page.selectOption("#view", "channel:0");
    await page.evaluate((fp) => window.octexStudio.viewer.setFilter(true, fp), fp);
    await page.waitForTimeout(300);
    const img = await screenshot(page);
    const probes = [];
    for (let y = H / 2 - 40; y <= H / 2 + 60; y += 10) {
      for (let x = W / 2 - 90; x <= W / 2 + 90; x += 15) {
        // Only pixels inside a flat patch: level blends and cell edges fall between pixels.
        const c = img.at(x, y);
        const flat = [[-2, 0], [2, 0], [0, -2], [0, 2]].every(([dx, dy]) => img.at(x + dx, y + dy).every((v, k) => Math.abs(v - c[k]) <= 3));
        const q = flat && (await pick(page, x + 0.5, y + 0.5));
        if (q) probes.push({ c, q });
      }
    }
    const file = path.join(dirA, "pts.txt");
    fs.writeFileSync(file, probes.map(({ q }) => [...q.point, ...q.normal].join(" ")).join("\n") + "\n");
    const vals = JSON.parse(octex(["sample", otxA, FAN, "--points", file, "--footprint", String(fp)])).map((v) => v.diffuse);
    let bad = 0;
    probes.forEach(({ c }, i) => {
      if (!vals[i].every((v, k) => Math.abs(v * 255 - c[k]) <= 14)) bad++;
    });
    console.log(`      footprint ${fp.toExponential(2)}: ${probes.length} pixels compared, ${bad} differ`);
    assert(probes.length > 20 && bad === 0, `${bad} of ${probes.length} differ`);
  }
  await page.evaluate(() => window.octexStudio.viewer.setFilter(true, 0));
  await page.selectOption("#view", "shaded");
});

await rep.run("a channel added from the page is painted with a value and shown alone", async () => {
  await page.fill("#new-channel-name", "roughness");
  await page.selectOption("#new-channel-type", "f32");
  await page.fill("#new-channel-default", "0.25");
  await page.click("#add-channel");
  await page.waitForFunction(() => window.octexStudio.channels.length === 2 && window.octexStudio.meshLoaded, null, { timeout: 20000 });
  await waitReady(page);
  await page.selectOption("#channel", "roughness");
  assert(await page.locator("#value-row").isVisible(), "a value field for the scalar channel");
  assert(!(await page.locator("#color-row").isVisible()), "no colour picker for it");
  await page.fill("#value", "0.75");
  await paintDrag(page, [W / 2 - 60, H / 2 - 20], [W / 2 + 60, H / 2 - 20]);
  await page.selectOption("#view", "channel:1");
  await page.waitForTimeout(300);
  const img = await screenshot(page);
  const on = img.at(W / 2, H / 2 - 20);
  assert(Math.abs(on[0] - 191) < 20, `the value 0.75 shows as grey ${on}`);
  await page.selectOption("#view", "shaded");
  await page.selectOption("#channel", "diffuse");
});

await page.close();
await stopStudio(stA);

// ---------------------------------------------------------------------------------------
await rep.run("symmetry: a stroke mirrored across X through the centre, recorded and replayed", async () => {
  const dir = tmpDir("mirror");
  const otx = path.join(dir, "sphere.otx");
  const st = await studio("builtin:sphere", otx);
  const p = await openPage(browser, st.url);
  await p.evaluate(() => {
    const o = window.octexStudio.viewer.orbit;
    o.yaw = 0;
    o.pitch = 0;
    o.apply();
    window.octexStudio.viewer.invalidate();
  });
  await p.selectOption("#mirror", "x");
  const { width, height } = await p.evaluate(() => window.octexStudio.viewer.size());
  const a = [width / 2 - 120, height / 2 - 30];
  const b = [width / 2 - 60, height / 2 - 30];
  const probe = await pick(p, (a[0] + b[0]) / 2, a[1]);
  await paintDrag(p, a, b);
  await p.click("#save");
  await waitSaved(p);
  const m = [-probe.point[0], probe.point[1], probe.point[2], -probe.normal[0], probe.normal[1], probe.normal[2]];
  const v = sampleOtx(otx, "builtin:sphere", [[...probe.point, ...probe.normal], m]);
  assert(red(v[0]) && red(v[1]), `the stroke and its mirror image: ${JSON.stringify(v)}`);
  const script = await p.evaluate(async () => (await fetch("/api/script")).json());
  assert(script.views[0].strokes[0].mirror === "x", "the script records the mirror");
  const sf = path.join(dir, "s.json");
  fs.writeFileSync(sf, JSON.stringify(script));
  octex(["paint", "builtin:sphere", path.join(dir, "replay.otx"), "--script", sf]);
  assert(fs.readFileSync(otx).equals(fs.readFileSync(path.join(dir, "replay.otx"))), "octex paint replays it to the same file");
  await p.selectOption("#mirror", "off");
  await p.close();
  await stopStudio(st);
});

await rep.run("strokes drawn while disconnected wait and go when the server is back", async () => {
  const dir = tmpDir("offline");
  const otx = path.join(dir, "sphere.otx");
  let st = await studio("builtin:sphere", otx);
  const port = st.port;
  const p = await openPage(browser, st.url);
  const { width, height } = await p.evaluate(() => window.octexStudio.viewer.size());
  const a = [width / 2 - 40, height / 2];
  const b = [width / 2 + 40, height / 2];
  const probe = await pick(p, width / 2, height / 2);
  await stopStudio(st);
  await p.waitForFunction(() => !window.octexStudio.connected, null, { timeout: 10000 });
  await drag(p, a, b);
  const text = await p.locator("#status").textContent();
  assert(/not applied yet/.test(text), `the page says so: ${text}`);
  st = await studio("builtin:sphere", otx, port);
  await p.waitForFunction(() => window.octexStudio.connected && window.octexStudio.offline.length === 0 && window.octexStudio.strokesDone > 0, null, { timeout: 30000 });
  await p.click("#save");
  await waitSaved(p);
  const v = sampleOtx(otx, "builtin:sphere", [[...probe.point, ...probe.normal]]);
  assert(red(v[0]), `the stroke landed: ${JSON.stringify(v)}`);
  await p.close();
  await stopStudio(st);
});

await rep.run("a tree too large for the textures is shown as a coarser cut, and the status bar says so", async () => {
  const dir = tmpDir("cut");
  const otx = path.join(dir, "sphere.otx");
  const st = await studio("builtin:sphere", otx, 0, ["--max-texture-rows", "16"]);
  const p = await openPage(browser, st.url);
  const { width, height } = await p.evaluate(() => window.octexStudio.viewer.size());
  await p.evaluate(async ({ width, height }) => {
    const app = window.octexStudio;
    const pts = [];
    for (let y = 0; y < height; y += 4) pts.push([0, y], [width, y]);
    await app.sendStroke(pts, app.viewer.cameraJson(), { radius: 1.5, hardness: 1 });
  }, { width, height });
  await p.waitForFunction(() => window.octexStudio.status.cut_depth !== null, null, { timeout: 30000 });
  const text = await p.locator("#status").textContent();
  assert(/coarser cut/.test(text), `status: ${text}`);
  assert(p.errors.length === 0, `no page errors: ${p.errors}`);
  await p.close();
  await stopStudio(st);
});

await rep.run("a model with a UV texture offers to start from it (and --bake does it)", async () => {
  const dir = tmpDir("bake");
  // A textured quad: OBJ + MTL + a 2x2 PNG (red, green / blue, white).
  const png = (() => {
    const w = 2, h = 2;
    const px = [[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]];
    const raw = Buffer.alloc(h * (1 + 3 * w));
    for (let y = 0; y < h; y++) {
      raw[y * (1 + 3 * w)] = 0;
      for (let x = 0; x < w; x++) raw.set(px[y * w + x], y * (1 + 3 * w) + 1 + 3 * x);
    }
    const crcTable = Array.from({ length: 256 }, (_, n) => {
      let c = n;
      for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
      return c >>> 0;
    });
    const crc = (b) => {
      let c = 0xffffffff;
      for (const x of b) c = crcTable[(c ^ x) & 255] ^ (c >>> 8);
      return (c ^ 0xffffffff) >>> 0;
    };
    const chunk = (type, data) => {
      const len = Buffer.alloc(4);
      len.writeUInt32BE(data.length);
      const td = Buffer.concat([Buffer.from(type), data]);
      const c = Buffer.alloc(4);
      c.writeUInt32BE(crc(td));
      return Buffer.concat([len, td, c]);
    };
    const ihdr = Buffer.alloc(13);
    ihdr.writeUInt32BE(w, 0);
    ihdr.writeUInt32BE(h, 4);
    ihdr[8] = 8;
    ihdr[9] = 2;
    return Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), chunk("IHDR", ihdr), chunk("IDAT", zlib.deflateSync(raw)), chunk("IEND", Buffer.alloc(0))]);
  })();
  fs.writeFileSync(path.join(dir, "tex.png"), png);
  fs.writeFileSync(path.join(dir, "quad.mtl"), "newmtl m\nKd 1 1 1\nmap_Kd tex.png\n");
  fs.writeFileSync(path.join(dir, "quad.obj"), "mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl m\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n");
  const model = path.join(dir, "quad.obj");
  const st = await studio(model, path.join(dir, "quad.otx"));
  const p = await openPage(browser, st.url);
  await p.waitForFunction(() => !document.getElementById("bake-offer").hidden, null, { timeout: 10000 });
  await p.click("#bake");
  await p.waitForFunction(() => (window.octexStudio.status?.nodes ?? 0) > 1 && window.octexStudio.meshLoaded, null, { timeout: 30000 });
  await waitReady(p);
  assert(await p.locator("#bake-offer").isHidden(), "the offer goes once baked");
  await p.close();
  await stopStudio(st);
  // The command-line way.
  const otx2 = path.join(dir, "quad2.otx");
  const st2 = await studio(model, otx2, 0, ["--bake"]);
  await stopStudio(st2);
  const v = sampleOtx(otx2, model, [[-0.5, -0.5, 0, 0, 0, 1], [0.5, 0.5, 0, 0, 0, 1]]);
  // UV (0.25, 0.25) is near the texture's bottom-left texel (blue), (0.75, 0.75) near its
  // top-right one (green), bilinearly blended with the others.
  const dom = (c, k) => c[k] > 0.6 && c.every((x, j) => j === k || x < 0.45);
  assert(dom(v[0], 2) && dom(v[1], 1), `texture baked: ${JSON.stringify(v)}`);
});

await rep.run("the thin wing: the page and `octex sample` agree at every probe", async () => {
  const dir = tmpDir("wing");
  const otx = path.join(dir, "wing.otx");
  const st = await studio("builtin:wing", otx);
  const p = await openPage(browser, st.url);
  await p.evaluate(() => {
    const o = window.octexStudio.viewer.orbit;
    o.yaw = 0.3;
    o.pitch = 1.2;
    o.apply();
    window.octexStudio.viewer.invalidate();
  });
  const { width, height } = await p.evaluate(() => window.octexStudio.viewer.size());
  await p.evaluate(() => window.octexStudio.viewer.setFilter(false));
  await paintDrag(p, [width / 2 - 150, height / 2], [width / 2 + 150, height / 2]);
  await p.click("#save");
  await waitSaved(p);
  await p.selectOption("#view", "channel:0");
  await p.waitForTimeout(300);
  const img = await screenshot(p);
  const probes = [];
  for (let y = height / 2 - 30; y <= height / 2 + 30; y += 6) {
    for (let x = width / 2 - 160; x <= width / 2 + 160; x += 16) {
      const c = img.at(x, y);
      const flat = [[-2, 0], [2, 0], [0, -2], [0, 2]].every(([dx, dy]) => img.at(x + dx, y + dy).every((v, k) => Math.abs(v - c[k]) <= 3));
      const q = flat && (await pick(p, x + 0.5, y + 0.5));
      if (q) probes.push({ c, q });
    }
  }
  const vals = sampleOtx(otx, "builtin:wing", probes.map(({ q }) => [...q.point, ...q.normal]));
  const bad = probes.filter(({ c }, i) => !vals[i].every((v, k) => Math.abs(v * 255 - c[k]) <= 12));
  console.log(`      ${probes.length} wing probes, ${bad.length} differ`);
  assert(probes.length > 20 && bad.length === 0, `${bad.length} of ${probes.length} differ`);
  await p.close();
  await stopStudio(st);
});

await rep.run("the thin wing painted red above and blue below shows no purple when small (page = octex sample)", async () => {
  // A coarse cell holds both sides of the wing: its side records (one per side) answer a
  // lookup facing that side, as `octex sample` does; the mean of both would be purple.
  const dir = tmpDir("wing2");
  const otx = path.join(dir, "wing.otx");
  const st = await studio("builtin:wing", otx);
  const p = await openPage(browser, st.url);
  const view = (pitch) =>
    p.evaluate((pitch) => {
      const o = window.octexStudio.viewer.orbit;
      o.yaw = 0.3;
      o.pitch = pitch;
      o.apply();
      window.octexStudio.viewer.invalidate();
    }, pitch);
  const { width, height } = await p.evaluate(() => window.octexStudio.viewer.size());
  await p.evaluate(() => {
    window.octexStudio.viewer.setFilter(false);
    for (const [id, v] of [["radius", "150"], ["hardness", "1"]]) document.getElementById(id).value = v;
  });
  for (const [pitch, colour] of [[1.2, "#ff0000"], [-1.2, "#0000ff"]]) {
    await view(pitch);
    await p.fill("#color", colour);
    for (const dy of [-120, 0, 120]) await paintDrag(p, [width / 2 - 350, height / 2 + dy], [width / 2 + 350, height / 2 + dy]);
  }
  await p.click("#save");
  await waitSaved(p);
  await view(1.2);
  await p.selectOption("#view", "channel:0");
  const root = await p.evaluate(() => window.octexStudio.viewer.material.uniforms.uRootSize.value);
  // Red and blue both, well above green (white and pink, red with white, are not purple).
  const purple = (c) => c[0] > 60 && c[2] > 60 && c[1] < 0.6 * Math.min(c[0], c[2]);
  // At every depth the cells that hold both sides read the side facing the view (their side
  // records; before the core gave untagged samples their cell's facing, depths 3-5 read the
  // purple mean where a cell's children were one-sided leaves: 47-49 of 136 probes at root/32),
  // and the page agrees with `octex sample`.
  for (const d of [1, 2, 3, 5]) {
    const fp = root / 2 ** d;
    await p.evaluate((fp) => window.octexStudio.viewer.setFilter(true, fp), fp);
    await p.waitForTimeout(300);
    const img = await screenshot(p);
    const probes = [];
    for (let y = height / 2 - 60; y <= height / 2 + 60; y += 12) {
      for (let x = width / 2 - 200; x <= width / 2 + 200; x += 20) {
        const c = img.at(x, y);
        const flat = [[-2, 0], [2, 0], [0, -2], [0, 2]].every(([dx, dy]) => img.at(x + dx, y + dy).every((v, k) => Math.abs(v - c[k]) <= 3));
        const q = flat && (await pick(p, x + 0.5, y + 0.5));
        if (q) probes.push({ c, q });
      }
    }
    const file = path.join(dir, "pts.txt");
    fs.writeFileSync(file, probes.map(({ q }) => [...q.point, ...q.normal].join(" ")).join("\n") + "\n");
    const vals = JSON.parse(octex(["sample", otx, "builtin:wing", "--points", file, "--footprint", String(fp), "--filter", "box"])).map((v) => v.diffuse);
    const bad = probes.filter(({ c }, i) => !vals[i].every((v, k) => Math.abs(v * 255 - c[k]) <= 14));
    const mixed = probes.filter(({ c }) => purple(c));
    const reds = probes.filter(({ c }) => c[0] > c[2] + 60);
    console.log(`      footprint root/${2 ** d}: ${probes.length} probes, ${bad.length} differ from octex sample, ${mixed.length} purple, ${reds.length} red`);
    assert(probes.length > 20 && bad.length === 0, `${bad.length} of ${probes.length} differ: ${JSON.stringify(bad.slice(0, 3))}`);
    assert(mixed.length === 0 && reds.length > probes.length / 2, `root/${2 ** d}: ${mixed.length} purple, ${reds.length} red of ${probes.length}`);
  }
  await p.close();
  await stopStudio(st);
});

for (const st of studios) await stopStudio(st);
await browser.close();
console.log(`${rep.passed} passed, ${rep.failed} failed`);
process.exit(rep.failed ? 1 : 0);
