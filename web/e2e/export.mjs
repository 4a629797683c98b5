// A real client for `octex export`: the exported GLB of a painted bunny loads in three.js
// (GLTFLoader) in headless Chromium, and its screenshot matches `octex render --uv` of the
// same GLB (PSNR >= 30 dB: different renderers, same texture). Both draw the glTF's base
// colour texture with the octex renderer's lights (three.js with a small shader that
// reproduces them: key light from the camera's upper left, softened ambient, Blinn-Phong
// specular 0.04 at roughness 0.5, two-sided), so what is compared is the texture, its UVs
// and its MIP chain as a GPU samples them. Run by web/e2e/run.sh after run.mjs.
import fs from "node:fs";
import http from "node:http";
import path from "node:path";
import { Reporter, assert, launchBrowser, modelsDir, octex, tmpDir } from "./lib.mjs";
import { decodePng } from "./png.mjs";

const here = path.dirname(new URL(import.meta.url).pathname);
const nodeModules = path.resolve(here, "../node_modules");
const W = 480;
const H = 360;

/** The renderer's default framing of an OFF model (crates/octex-render/src/camera.rs). */
function framing(off) {
  const words = fs.readFileSync(off, "utf8").split(/\s+/).filter(Boolean);
  const nv = Number(words[1]);
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < nv; i++) {
    for (let c = 0; c < 3; c++) {
      const x = Number(words[4 + 3 * i + c]);
      lo[c] = Math.min(lo[c], x);
      hi[c] = Math.max(hi[c], x);
    }
  }
  const center = lo.map((l, c) => (l + hi[c]) / 2);
  const radius = 0.5 * Math.hypot(...hi.map((h, c) => h - lo[c]));
  const halfY = (20 * Math.PI) / 180;
  const halfX = Math.atan(Math.tan(halfY) * (W / H));
  const dist = (1.05 * radius) / Math.sin(Math.min(halfX, halfY));
  const d = [0.45, 0.35, 1.0];
  const len = Math.hypot(...d);
  const eye = center.map((c, k) => c + (d[k] / len) * dist);
  return { eye, target: center, up: [0, 1, 0], fov_y: 40, width: W, height: H, near: dist * 1e-3 };
}

function psnr(a, b) {
  let se = 0;
  let n = 0;
  for (let i = 0; i < W * H; i++) {
    for (let c = 0; c < 3; c++) {
      const d = a[4 * i + c] - b[4 * i + c];
      se += d * d;
      n++;
    }
  }
  return se === 0 ? 99 : 10 * Math.log10((255 * 255 * n) / se);
}

const PAGE = (camera) => `<!doctype html><html><body style="margin:0;background:#000">
<script type="importmap">{"imports": {"three": "/three/build/three.module.js", "three/addons/": "/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
THREE.ColorManagement.enabled = false;
const cam = ${JSON.stringify(camera)};
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
renderer.setPixelRatio(1);
renderer.setSize(cam.width, cam.height);
document.body.appendChild(renderer.domElement);
const camera = new THREE.PerspectiveCamera(cam.fov_y, cam.width / cam.height, cam.near, 1000 * cam.near * 1000);
camera.position.set(...cam.eye);
camera.up.set(...cam.up);
camera.lookAt(...cam.target);
const V = (a) => new THREE.Vector3(...a);
const back = V(cam.eye).sub(V(cam.target)).normalize();
const right = V(cam.up).cross(back).normalize();
const up = back.clone().cross(right);
const key = right.multiplyScalar(-0.45).add(up.multiplyScalar(0.65)).add(back.multiplyScalar(0.6)).normalize();
const scene = new THREE.Scene();
// The renderer's background: linear 0.045, shown as sRGB.
const bg = 1.055 * Math.pow(0.045, 1 / 2.4) - 0.055;
scene.background = new THREE.Color(bg, bg, bg);
new GLTFLoader().load("/model.glb", (gltf) => {
  let meshes = 0;
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    meshes++;
    const map = o.material.map;
    // Filter the raw sRGB bytes, then decode (as the octex renderer's UV texturing does).
    map.colorSpace = THREE.NoColorSpace;
    map.needsUpdate = true;
    o.material = new THREE.ShaderMaterial({
      side: THREE.DoubleSide,
      uniforms: { map: { value: map }, keyDir: { value: key }, eye: { value: V(cam.eye) } },
      vertexShader: /* glsl */ \`
        varying vec3 vN; varying vec3 vP; varying vec2 vUv;
        void main() {
          vN = normal; vP = (modelMatrix * vec4(position, 1.0)).xyz; vUv = uv;
          gl_Position = projectionMatrix * viewMatrix * vec4(vP, 1.0);
        }\`,
      fragmentShader: /* glsl */ \`
        uniform sampler2D map; uniform vec3 keyDir; uniform vec3 eye;
        varying vec3 vN; varying vec3 vP; varying vec2 vUv;
        vec3 lin(vec3 c) { return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), step(0.04045, c)); }
        vec3 srgb(vec3 c) { c = clamp(c, 0.0, 1.0); return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c)); }
        void main() {
          vec3 n = normalize(vN);
          if (!gl_FrontFacing) n = -n;
          vec3 v = normalize(eye - vP);
          vec3 d = lin(texture2D(map, vUv).rgb);
          float ndl = max(dot(n, keyDir), 0.0);
          vec3 c = d * (vec3(0.16) * (0.75 + 0.25 * dot(n, keyDir)) + vec3(0.9) * ndl);
          if (ndl > 0.0) {
            float shin = 6.0;
            float ndh = max(dot(n, normalize(keyDir + v)), 0.0);
            c += vec3(0.04 * 0.9) * ((shin + 8.0) / 8.0 * pow(ndh, shin) * ndl);
          }
          gl_FragColor = vec4(srgb(c), 1.0);
        }\`,
    });
  });
  scene.add(gltf.scene);
  renderer.render(scene, camera);
  window.exportReady = { meshes, triangles: renderer.info.render.triangles };
}, undefined, (e) => { window.exportReady = { error: String(e) }; });
</script></body></html>`;

function serve(dir, camera) {
  const types = { ".js": "text/javascript", ".glb": "model/gltf-binary", ".html": "text/html" };
  const server = http.createServer((req, res) => {
    const url = decodeURIComponent(new URL(req.url, "http://x").pathname);
    let file = null;
    if (url === "/") {
      res.writeHead(200, { "content-type": "text/html" });
      return res.end(PAGE(camera));
    }
    if (url === "/model.glb") file = path.join(dir, "bunny.glb");
    else if (url.startsWith("/three/")) file = path.join(nodeModules, path.normalize(url).replace(/^\/+/, ""));
    if (!file || !file.startsWith(nodeModules) && !file.startsWith(dir) || !fs.existsSync(file)) {
      res.writeHead(404);
      return res.end();
    }
    res.writeHead(200, { "content-type": types[path.extname(file)] ?? "application/octet-stream" });
    fs.createReadStream(file).pipe(res);
  });
  return new Promise((resolve) => server.listen(0, "127.0.0.1", () => resolve(server)));
}

const rep = new Reporter();
await rep.run("export: the GLB loads in three.js and looks like octex render --uv", async () => {
  const dir = tmpDir("export");
  const model = path.join(modelsDir, "bunny.off");
  const camera = framing(model);
  const otx = path.join(dir, "bunny.otx");
  const strokes = [0, 1, 2, 3, 4, 5].map((k) => ({
    color: [[0.9, 0.1, 0.1], [0.1, 0.6, 0.2], [0.1, 0.2, 0.9]][k % 3],
    radius: 14,
    hardness: 0.5,
    points: [[120, 110 + 25 * k], [240, 130 + 25 * k], [360, 110 + 25 * k]],
  }));
  const script = path.join(dir, "paint.json");
  fs.writeFileSync(script, JSON.stringify({ views: [{ camera, strokes }] }));
  octex(["paint", model, otx, "--script", script]);
  const glb = path.join(dir, "bunny.glb");
  octex(["export", model, otx, "-o", glb, "--size", "1024"]);
  const camFile = path.join(dir, "camera.json");
  fs.writeFileSync(camFile, JSON.stringify(camera));
  const ref = path.join(dir, "ref.png");
  octex(["render", glb, "--uv", "--camera", camFile, "--spp", "4", "-o", ref]);
  const server = await serve(dir, camera);
  const browser = await launchBrowser();
  try {
    const page = await browser.newPage({ viewport: { width: W, height: H } });
    const errors = [];
    page.on("pageerror", (e) => errors.push(e.message));
    await page.goto(`http://127.0.0.1:${server.address().port}/`);
    await page.waitForFunction(() => window.exportReady, null, { timeout: 60000 });
    const ready = await page.evaluate(() => window.exportReady);
    assert(!ready.error && errors.length === 0, `load: ${ready.error ?? errors.join("; ")}`);
    assert(ready.meshes === 1 && ready.triangles === 75408, `drawn: ${JSON.stringify(ready)}`);
    const shot = decodePng(await page.screenshot({ clip: { x: 0, y: 0, width: W, height: H } }));
    fs.writeFileSync(path.join(dir, "three.png"), await page.screenshot());
    const want = decodePng(fs.readFileSync(ref));
    const toRgba = (img) => {
      const ch = img.data.length / (img.width * img.height);
      const out = new Uint8Array(W * H * 4);
      for (let i = 0; i < W * H; i++) for (let c = 0; c < 3; c++) out[4 * i + c] = img.data[ch * i + c];
      return out;
    };
    const db = psnr(toRgba(shot), toRgba(want));
    console.log(`      three.js vs octex render --uv: PSNR ${db.toFixed(2)} dB (${dir})`);
    assert(db >= 30, `PSNR ${db.toFixed(2)} dB < 30`);
    fs.rmSync(dir, { recursive: true, force: true });
  } finally {
    await browser.close();
    server.close();
  }
});
console.log(`${rep.passed} passed, ${rep.failed} failed`);
process.exit(rep.failed ? 1 : 0);
