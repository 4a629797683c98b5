import { Connection } from "./connection";
import {
  isMesh,
  type AckMsg,
  type CameraJson,
  type ChannelInfo,
  type MeshData,
  type PoolUpdate,
  type SettingsJson,
  type StatusMsg,
  type StrokeJson,
  type TextMsg,
} from "./protocol";
import { Viewer, type ViewMode } from "./viewer";

/** Largest model the page uploads (the server refuses more too). */
export const MAX_UPLOAD_BYTES = 64 << 20;

/** One stroke's timings, milliseconds (see `web/e2e/bench.mjs`). */
export interface StrokeTiming {
  seq: number;
  /** stroke sent → pool update received */
  roundTrip: number;
  /** server: paint engine */
  serverPaint: number;
  /** server: GPU pool rewrite + encode */
  serverPack: number;
  /** round trip minus server work: transfer, (de)serialisation, queueing */
  transfer: number;
  /** texSubImage2D of the changed texels */
  gpuUpload: number;
  /** update received → frame drawn and finished (readPixels) */
  toPixels: number;
  /** stroke sent → pixels on screen */
  total: number;
  bytes: number;
}

/** A live piece's latency: pointer event → the pool texels it changed uploaded. */
export interface PieceTiming {
  seq: number;
  /** pointer event (its timeStamp) → texels uploaded, ready for the next frame */
  toUpload: number;
  /** pointer event → the points were sent */
  toSend: number;
  bytes: number;
}

type Drag =
  | { kind: "paint"; pointer: number; seq0: number; sent: number; points: number[][]; offline: boolean; camera: CameraJson }
  | { kind: "orbit" | "pan"; x: number; y: number; pointer: number; moved: number; alt: boolean };

interface Pending {
  t0: number;
  ack?: AckMsg;
  update?: { at: number; upload: number; bytes: number };
}

interface Offline {
  camera: CameraJson;
  stroke: StrokeJson;
  settings: SettingsJson;
}

/** What the page keeps per browser (localStorage). */
interface Saved {
  color: string;
  value: number;
  radius: number;
  hardness: number;
  opacity: number;
  mode: "paint" | "erase";
  pressure: boolean;
  mirror: string;
  through: string;
  recent: string[];
  filter: boolean;
}

const STORE = "octex-studio.brush";
const SWATCHES = ["#e03020", "#f0a020", "#f0e040", "#40b040", "#2080e0", "#6040c0", "#ffffff", "#808080", "#202020", "#8a5a3a"];

function $(id: string): HTMLElement {
  const e = document.getElementById(id);
  if (!e) throw new Error(`#${id} missing`);
  return e;
}
function input(id: string): HTMLInputElement {
  return $(id) as HTMLInputElement;
}
function select(id: string): HTMLSelectElement {
  return $(id) as HTMLSelectElement;
}
const hex2 = (v: number) => Math.round(Math.min(1, Math.max(0, v)) * 255).toString(16).padStart(2, "0");

/** The studio page: state, UI wiring, input and the connection. */
export class App {
  readonly viewer: Viewer;
  readonly conn: Connection;
  private viewTimer: number | undefined;
  status: StatusMsg | null = null;
  channels: ChannelInfo[] = [];
  /** The octex's normal threshold: samples whose tags differ by more are kept apart. */
  normalThresholdDeg = 90;
  revision = -1;
  client = 0;
  mouseMode: "paint" | "orbit" = "paint";
  brushMode: "paint" | "erase" = "paint";
  connected = false;
  meshLoaded = false;
  modelName = "";
  /** The next left click picks a colour (I). */
  eyedropper = false;
  readonly timings: StrokeTiming[] = [];
  readonly pieces: PieceTiming[] = [];
  /** Strokes drawn while disconnected, sent when the connection is back. */
  readonly offline: Offline[] = [];
  /** Strokes whose server ack said ok (e2e tests wait on it). */
  strokesDone = 0;
  private drag: Drag | null = null;
  private pending = new Map<number, Pending>();
  /** Live pieces sent and not yet on the GPU: seq → (event time, send time). */
  private inflight = new Map<number, { tEvent: number; tSend: number }>();
  private readonly overlay: CanvasRenderingContext2D;
  private hover: { x: number; y: number } | null = null;
  private hoverQueued = false;
  recent: string[] = [];

  constructor() {
    const canvas = $("gl") as HTMLCanvasElement;
    this.viewer = new Viewer(canvas);
    const ov = $("overlay") as HTMLCanvasElement;
    this.overlay = ov.getContext("2d")!;
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    this.conn = new Connection(`${proto}//${location.host}/ws`, {
      onText: (m) => this.onText(m),
      onBinary: (m, t) => this.onBinary(m, t),
      onState: (c) => {
        this.connected = c;
        if (!c) this.meshLoaded = false;
        this.renderStatus();
      },
    });
    this.load();
    this.wireUi(canvas);
  }

  // ---- brush and settings from the panel ----

  channel(): ChannelInfo | undefined {
    const name = select("channel").value;
    return this.channels.find((c) => c.name === name) ?? this.channels[0];
  }

  brush(): Omit<StrokeJson, "points"> {
    const hex = input("color").value;
    const rgb = [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16) / 255) as [number, number, number];
    const info = this.channel();
    const b: Omit<StrokeJson, "points"> = {
      channel: info?.name ?? "diffuse",
      radius: Number(input("radius").value),
      hardness: Number(input("hardness").value),
      opacity: Number(input("opacity").value),
      spacing: 0.25,
      mode: this.brushMode,
    };
    if (info?.kind === "scalar") b.value = Number(input("value").value);
    else b.color = rgb;
    const m = select("mirror").value;
    if (m === "x" || m === "y" || m === "z") {
      b.mirror = m;
      if (select("mirror-through").value === "origin") b.mirror_through = "origin";
    }
    return b;
  }

  settings(): SettingsJson {
    return {
      max_depth: Math.max(1, Math.min(20, Number(input("max-depth").value) || 14)),
      frozen: input("frozen").checked,
    };
  }

  // ---- actions (also used by the e2e tests through window.octexStudio) ----

  /** Sends one whole stroke; resolves when its pixels are on screen. */
  sendStroke(points: number[][], camera?: CameraJson, brush?: Partial<StrokeJson>): Promise<AckMsg> {
    const stroke: StrokeJson = { ...this.brush(), ...brush, points };
    const cam = camera ?? this.viewer.cameraJson();
    const t0 = performance.now();
    const { seq, ack } = this.conn.request({ type: "stroke", camera: cam, stroke, settings: this.settings() });
    this.pending.set(seq, { t0 });
    return ack.then((a) => this.settle(seq, a));
  }

  /** After a stroke's ack: wait for its pool update and the frame that shows it. */
  private settle(seq: number, a: AckMsg): Promise<AckMsg> {
    const p = this.pending.get(seq);
    if (!a.ok || !p) {
      this.pending.delete(seq);
      this.clearOverlay();
      if (!a.ok) this.flash(a.error ?? "stroke failed");
      return Promise.resolve(a);
    }
    if (a.warning) this.flash(a.warning);
    p.ack = a;
    return new Promise<AckMsg>((resolve) => {
      const t = performance.now();
      const check = () => {
        // A stroke that changed nothing sends no update.
        if (p.update || (a.bytes === 0 && performance.now() - t > 50) || performance.now() - t > 5000) {
          this.viewer.afterNextFrame(() => {
            this.finishTiming(seq, p, performance.now());
            this.strokesDone++;
            resolve(a);
          });
        } else setTimeout(check, 1);
      };
      check();
    });
  }

  private finishTiming(seq: number, p: Pending, tPixels: number): void {
    this.pending.delete(seq);
    const a = p.ack!;
    const u = p.update ?? { at: tPixels, upload: 0, bytes: 0 };
    const serverPaint = a.paint_ms ?? 0;
    const serverPack = (a.pack_ms ?? 0) + (a.encode_ms ?? 0);
    const roundTrip = u.at - p.t0;
    this.timings.push({
      seq,
      roundTrip,
      serverPaint,
      serverPack,
      transfer: Math.max(0, roundTrip - serverPaint - serverPack),
      gpuUpload: u.upload,
      toPixels: tPixels - u.at,
      total: tPixels - p.t0,
      bytes: u.bytes,
    });
    if (this.timings.length > 1000) this.timings.shift();
    this.clearOverlay();
  }

  async undo(): Promise<AckMsg> {
    return this.conn.request({ type: "undo" }).ack;
  }
  async redo(): Promise<AckMsg> {
    return this.conn.request({ type: "redo" }).ack;
  }
  async save(): Promise<AckMsg> {
    const a = await this.conn.request({ type: "save" }).ack;
    if (!a.ok) this.flash(a.error ?? "save failed");
    return a;
  }
  async bake(): Promise<AckMsg> {
    const a = await this.conn.request({ type: "bake" }).ack;
    if (!a.ok) this.flash(a.error ?? "bake failed");
    return a;
  }
  async addChannel(spec: string): Promise<AckMsg> {
    const a = await this.conn.request({ type: "add_channel", spec }).ack;
    if (!a.ok) this.flash(a.error ?? "cannot add the channel");
    return a;
  }
  /** The octex value at canvas pixel (x, y) (the server's lookup), or null off the model. */
  async lookup(x: number, y: number): Promise<AckMsg | null> {
    const hit = this.viewer.pick(x, y);
    if (!hit) return null;
    const ch = this.channel();
    return this.conn.request({ type: "lookup", point: hit.point, normal: hit.normal, channel: ch?.name }).ack;
  }

  /** The eyedropper: takes the colour (or value) under (x, y) for the brush. */
  async pickColor(x: number, y: number): Promise<void> {
    const a = await this.lookup(x, y);
    if (!a?.ok || !a.value) return;
    if (a.kind === "scalar") {
      input("value").value = String(Math.round(a.value[0] * 1000) / 1000);
    } else {
      this.setColor(`#${hex2(a.value[0])}${hex2(a.value[1])}${hex2(a.value[2])}`);
    }
    this.setEyedropper(false);
    this.store();
  }

  async openFile(file: File): Promise<void> {
    if (file.size > MAX_UPLOAD_BYTES) {
      this.flash(`${file.name}: larger than ${MAX_UPLOAD_BYTES >> 20} MiB`);
      return;
    }
    const r = await fetch(`/api/open?name=${encodeURIComponent(file.name)}`, { method: "POST", body: file });
    if (!r.ok) this.flash(`${file.name}: ${await r.text()}`);
  }

  // ---- messages ----

  private onText(m: TextMsg): void {
    switch (m.type) {
      case "hello":
        this.client = m.client;
        break;
      case "status":
        this.status = m;
        this.renderStatus();
        break;
      case "reload":
        this.conn.reconnect();
        break;
      case "ack":
        if (!m.ok && m.error && this.inflight.has(m.seq)) {
          this.flash(m.error);
          this.inflight.delete(m.seq);
          this.pending.delete(m.seq);
        }
        if (m.ok && m.logged !== undefined && this.pending.has(m.seq)) void this.settle(m.seq, m);
        break;
    }
  }

  private onBinary(m: MeshData | PoolUpdate, at: number): void {
    if (isMesh(m)) {
      this.channels = m.header.channels;
      this.modelName = m.header.model;
      const st = m.header.settings;
      this.normalThresholdDeg = st.normal_threshold_deg;
      input("max-depth").value = String(st.max_depth);
      input("frozen").checked = st.frozen;
      this.viewer.setMesh(m);
      this.fillChannelLists();
      this.meshLoaded = true;
      this.viewSettled(0);
      this.sendOffline();
      return;
    }
    const t = performance.now();
    try {
      this.viewer.applyPool(m);
    } catch (e) {
      this.flash(String(e));
      return;
    }
    const done = performance.now();
    const upload = done - t;
    this.revision = m.header.revision;
    const last = m.header.part + 1 === m.header.parts;
    if (last && m.header.client === this.client && m.header.seq !== undefined) {
      const seq = m.header.seq;
      const p = this.pending.get(seq);
      if (p) p.update = { at, upload, bytes: m.bytes };
      for (const [s, f] of this.inflight) {
        if (s <= seq) {
          this.pieces.push({ seq: s, toUpload: done - f.tEvent, toSend: f.tSend - f.tEvent, bytes: m.bytes });
          this.inflight.delete(s);
        }
      }
      if (this.pieces.length > 5000) this.pieces.splice(0, this.pieces.length - 5000);
    }
    this.renderStatus();
  }

  // ---- live strokes ----

  private beginLive(pointer: number, first: number[], tEvent: number): void {
    const camera = this.viewer.cameraJson();
    const stroke: StrokeJson = { ...this.brush(), points: [first] };
    this.rememberColor();
    const seq = this.connected
      ? this.conn.post({ type: "begin", camera, stroke, settings: this.settings() })
      : null;
    this.drag = { kind: "paint", pointer, seq0: seq ?? -1, sent: 1, points: [first], offline: seq === null, camera };
    if (seq !== null) this.inflight.set(seq, { tEvent, tSend: performance.now() });
    else this.drawDab(first[0]!, first[1]!, first[2] ?? 1);
  }

  private extendLive(points: number[][], tEvent: number, end: boolean): void {
    const d = this.drag;
    if (!d || d.kind !== "paint") return;
    d.points.push(...points);
    if (d.offline || !this.connected) {
      d.offline = true;
      points.forEach((p) => this.drawDab(p[0]!, p[1]!, p[2] ?? 1));
      if (end) {
        this.offline.push({ camera: d.camera, stroke: { ...this.brush(), points: d.points }, settings: this.settings() });
        this.renderStatus();
        if (this.connected) this.sendOffline();
      }
      return;
    }
    const fresh = d.points.slice(d.sent);
    d.sent = d.points.length;
    const seq = this.conn.post({ type: end ? "end" : "points", points: fresh });
    if (seq === null) return;
    this.inflight.set(seq, { tEvent, tSend: performance.now() });
    if (end) {
      this.pending.set(seq, { t0: tEvent });
    }
  }

  /** Strokes drawn while disconnected go now, in order. */
  private sendOffline(): void {
    if (!this.connected || !this.meshLoaded) return;
    const list = this.offline.splice(0);
    for (const s of list) {
      void this.conn.request({ type: "stroke", ...s }).ack.then((a) => {
        if (!a.ok) {
          this.flash(`a stroke drawn while disconnected was not applied: ${a.error}`);
          this.offline.unshift(s);
        } else this.strokesDone++;
        this.clearOverlay();
        this.renderStatus();
      });
    }
  }

  // ---- UI ----

  private fillChannelLists(): void {
    const ch = select("channel");
    const view = select("view");
    const keepCh = ch.value;
    const keepView = view.value;
    ch.innerHTML = "";
    view.innerHTML = "";
    view.add(new Option("Shaded (all channels)", "shaded"));
    this.channels.forEach((c, i) => {
      ch.add(new Option(`${c.name} (${c.kind === "scalar" ? "value" : "colour"})`, c.name));
      view.add(new Option(`${c.name} alone`, `channel:${i}`));
    });
    view.add(new Option("Octex cells", "cells"));
    if ([...ch.options].some((o) => o.value === keepCh)) ch.value = keepCh;
    if ([...view.options].some((o) => o.value === keepView)) view.value = keepView;
    this.applyChannel();
    this.applyView();
  }

  /** Shows the controls of the current channel only: a colour for colour channels, a value
   * for scalar ones. */
  private applyChannel(): void {
    const scalar = this.channel()?.kind === "scalar";
    $("color-row").hidden = scalar;
    $("swatches").hidden = scalar;
    $("value-row").hidden = !scalar;
  }

  private applyView(): void {
    const v = select("view").value || "shaded";
    const mode: ViewMode = v.startsWith("channel") ? "channel" : v === "cells" ? "cells" : "shaded";
    const idx = v.startsWith("channel:") ? Number(v.slice(8)) : 0;
    this.viewer.setView(mode, idx, this.normalThresholdDeg);
    this.viewer.setFilter(input("filter").checked);
  }

  private renderStatus(): void {
    const s = this.status;
    const el = $("status");
    const waiting = this.offline.length + (this.drag?.kind === "paint" && this.drag.offline ? 1 : 0);
    const wait = waiting ? ` · ${waiting} stroke${waiting > 1 ? "s" : ""} drawn offline, not applied yet` : "";
    if (!this.connected) {
      el.textContent = `disconnected: reconnecting…${wait}`;
      el.dataset.saved = "false";
      document.title = `◌ ${this.modelName || "octex"} — octex studio (disconnected)`;
      return;
    }
    if (!s) return;
    const mb = (b: number) => (b / (1 << 20)).toFixed(1);
    const saved = s.save_error ? `save failed: ${s.save_error}` : s.saved ? "saved" : "unsaved changes";
    const cut = s.cut_depth !== null && s.cut_depth !== undefined
      ? ` · display: a coarser cut (depth ${s.cut_depth} of ${s.max_depth}: the tree is larger than the GPU textures)`
      : "";
    const file = s.octex.split(/[\\/]/).pop() ?? s.octex;
    el.textContent = `${file} · ${s.nodes.toLocaleString()} nodes · ${mb(s.memory_bytes)} MiB (GPU ${mb(
      s.gpu_bytes,
    )} MiB) · ${saved}${cut}${wait}`;
    el.title = `${s.model} → ${s.octex}`;
    el.dataset.saved = String(s.saved);
    document.title = `${s.saved ? "" : "● "}${file} — octex studio`;
    ($("undo") as HTMLButtonElement).disabled = !s.can_undo;
    ($("redo") as HTMLButtonElement).disabled = !s.can_redo;
    $("bake-offer").hidden = !(s.can_bake && s.nodes <= 1 && !s.can_undo);
  }

  private flash(text: string): void {
    const m = $("message");
    m.textContent = text;
    m.hidden = false;
    window.clearTimeout(Number(m.dataset.timer ?? 0));
    m.dataset.timer = String(window.setTimeout(() => (m.hidden = true), 5000));
  }

  private setMouseMode(m: "paint" | "orbit"): void {
    this.mouseMode = m;
    $("mode-paint").classList.toggle("on", m === "paint");
    $("mode-orbit").classList.toggle("on", m === "orbit");
  }

  setBrushMode(m: "paint" | "erase"): void {
    this.brushMode = m;
    $("brush-paint").classList.toggle("on", m === "paint");
    $("brush-erase").classList.toggle("on", m === "erase");
    this.store();
  }

  private setEyedropper(on: boolean): void {
    this.eyedropper = on;
    $("eyedropper").classList.toggle("on", on);
    ($("gl") as HTMLCanvasElement).style.cursor = on ? "copy" : "";
  }

  private setColor(hex: string): void {
    input("color").value = hex;
    this.rememberColor();
  }

  /** The brush colour goes to the front of the recent colours. */
  private rememberColor(): void {
    if (this.channel()?.kind === "scalar") return;
    const c = input("color").value;
    this.recent = [c, ...this.recent.filter((r) => r !== c)].slice(0, 8);
    this.renderSwatches();
    this.store();
  }

  private renderSwatches(): void {
    const fill = (id: string, colors: string[]) => {
      const el = $(id);
      el.innerHTML = "";
      for (const c of colors) {
        const b = document.createElement("button");
        b.className = "swatch";
        b.style.background = c;
        b.title = c;
        b.dataset.color = c;
        b.onclick = () => this.setColor(c);
        el.appendChild(b);
      }
    };
    fill("swatch-list", SWATCHES);
    fill("recent-list", this.recent);
  }

  private setSlider(id: string, v: number): void {
    const el = input(id);
    const min = Number(el.min);
    const max = Number(el.max);
    el.value = String(Math.min(max, Math.max(min, v)));
    $(`${id}-out`).textContent = el.value;
    this.store();
    this.updateCursor();
  }

  private load(): void {
    let s: Partial<Saved>;
    try {
      s = JSON.parse(localStorage.getItem(STORE) ?? "{}") as Partial<Saved>;
    } catch {
      s = {};
    }
    if (s.color && /^#[0-9a-f]{6}$/i.test(s.color)) input("color").value = s.color;
    for (const [id, v] of [["radius", s.radius], ["hardness", s.hardness], ["opacity", s.opacity]] as const) {
      if (typeof v === "number" && Number.isFinite(v)) {
        input(id).value = String(v);
        $(`${id}-out`).textContent = input(id).value;
      }
    }
    if (typeof s.value === "number") input("value").value = String(s.value);
    if (typeof s.pressure === "boolean") input("pressure").checked = s.pressure;
    if (typeof s.filter === "boolean") input("filter").checked = s.filter;
    if (s.mirror) select("mirror").value = s.mirror;
    if (s.through) select("mirror-through").value = s.through;
    if (Array.isArray(s.recent)) this.recent = s.recent.filter((c) => /^#[0-9a-f]{6}$/i.test(c)).slice(0, 8);
    if (s.mode === "erase") this.setBrushMode("erase");
    this.renderSwatches();
  }

  private store(): void {
    const s: Saved = {
      color: input("color").value,
      value: Number(input("value").value),
      radius: Number(input("radius").value),
      hardness: Number(input("hardness").value),
      opacity: Number(input("opacity").value),
      mode: this.brushMode,
      pressure: input("pressure").checked,
      mirror: select("mirror").value,
      through: select("mirror-through").value,
      recent: this.recent,
      filter: input("filter").checked,
    };
    try {
      localStorage.setItem(STORE, JSON.stringify(s));
    } catch {
      // Private mode: settings last for this page only.
    }
  }

  private clearOverlay(): void {
    const c = this.overlay.canvas;
    this.overlay.clearRect(0, 0, c.width, c.height);
  }

  /** A dot of the stroke on the 2D overlay: only for strokes drawn while disconnected. */
  private drawDab(x: number, y: number, pressure: number): void {
    const c = this.overlay.canvas;
    if (c.width !== c.clientWidth || c.height !== c.clientHeight) {
      c.width = c.clientWidth;
      c.height = c.clientHeight;
    }
    const b = this.brush();
    const r = b.radius * (input("pressure").checked ? pressure : 1);
    this.overlay.fillStyle = b.mode === "erase" ? "rgba(255,255,255,0.35)" : input("color").value + "59";
    this.overlay.beginPath();
    this.overlay.arc(x, y, Math.max(r, 0.5), 0, Math.PI * 2);
    this.overlay.fill();
  }

  /** The brush cursor follows the surface under the pointer (once per frame). */
  private updateCursor(): void {
    if (this.hoverQueued) return;
    this.hoverQueued = true;
    requestAnimationFrame(() => {
      this.hoverQueued = false;
      const h = this.hover;
      const hit = h && this.mouseMode === "paint" && !this.eyedropper ? this.viewer.pick(h.x, h.y) : null;
      if (!hit) {
        this.viewer.setCursor(null, 0, 1);
        return;
      }
      const r = Number(input("radius").value) * this.viewer.pixelSizeAt(hit.point);
      this.viewer.setCursor(hit.point, r, Number(input("hardness").value));
    });
  }

  private wireUi(canvas: HTMLCanvasElement): void {
    $("mode-paint").onclick = () => this.setMouseMode("paint");
    $("mode-orbit").onclick = () => this.setMouseMode("orbit");
    $("brush-paint").onclick = () => this.setBrushMode("paint");
    $("brush-erase").onclick = () => this.setBrushMode("erase");
    $("eyedropper").onclick = () => this.setEyedropper(!this.eyedropper);
    $("undo").onclick = () => void this.undo();
    $("redo").onclick = () => void this.redo();
    $("save").onclick = () => void this.save();
    $("frame").onclick = () => {
      this.viewer.frame();
      this.viewSettled(0);
    };
    $("bake").onclick = () => void this.bake();
    $("help").onclick = () => ($("shortcuts") as HTMLDialogElement).showModal();
    $("shortcuts-close").onclick = () => ($("shortcuts") as HTMLDialogElement).close();
    $("add-channel").onclick = () => {
      const name = input("new-channel-name").value.trim();
      const ty = select("new-channel-type").value;
      const def = input("new-channel-default").value.trim();
      if (!name) return this.flash("a channel needs a name");
      void this.addChannel(def ? `${name}:${ty}=${def}` : `${name}:${ty}`);
    };
    select("view").onchange = () => this.applyView();
    input("filter").onchange = () => {
      this.applyView();
      this.store();
    };
    select("channel").onchange = () => this.applyChannel();
    for (const id of ["mirror", "mirror-through"]) select(id).onchange = () => this.store();
    for (const id of ["value", "pressure", "color"]) input(id).onchange = () => this.store();
    input("color").oninput = () => this.store();
    for (const id of ["radius", "hardness", "opacity"]) {
      input(id).oninput = () => {
        $(`${id}-out`).textContent = input(id).value;
        this.store();
        this.updateCursor();
      };
    }
    input("open").onchange = () => {
      const f = input("open").files?.[0];
      if (f) void this.openFile(f);
      input("open").value = "";
    };
    const area = $("view-area");
    area.ondragover = (e) => {
      e.preventDefault();
      area.classList.add("drop");
    };
    area.ondragleave = () => area.classList.remove("drop");
    area.ondrop = (e) => {
      e.preventDefault();
      area.classList.remove("drop");
      const f = e.dataTransfer?.files[0];
      if (f) void this.openFile(f);
    };

    window.addEventListener("keydown", (e) => {
      const k = e.key;
      const mod = e.ctrlKey || e.metaKey;
      const typing = ["INPUT", "SELECT", "TEXTAREA"].includes((e.target as HTMLElement).tagName);
      if (mod && k.toLowerCase() === "z") {
        e.preventDefault();
        void (e.shiftKey ? this.redo() : this.undo());
      } else if (mod && k.toLowerCase() === "y") {
        e.preventDefault();
        void this.redo();
      } else if (mod && k.toLowerCase() === "s") {
        e.preventDefault();
        void this.save();
      } else if (!mod && !e.altKey && !typing) {
        const radius = Number(input("radius").value);
        const hard = Number(input("hardness").value);
        if (k === "[") this.setSlider("radius", Math.round(radius / 1.25));
        else if (k === "]") this.setSlider("radius", Math.max(radius + 1, Math.round(radius * 1.25)));
        else if (k === "{") this.setSlider("hardness", Math.round((hard - 0.1) * 100) / 100);
        else if (k === "}") this.setSlider("hardness", Math.round((hard + 0.1) * 100) / 100);
        else if (k === "e" || k === "E") this.setBrushMode("erase");
        else if (k === "b" || k === "B") this.setBrushMode("paint");
        else if (k === "f" || k === "F") $("frame").click();
        else if (k === "i" || k === "I") this.setEyedropper(!this.eyedropper);
        else if (k === "p" || k === "P") this.setMouseMode("paint");
        else if (k === "o" || k === "O") this.setMouseMode("orbit");
        else if (k === "?") ($("shortcuts") as HTMLDialogElement).showModal();
        else if (/^[0-9]$/.test(k)) this.setSlider("opacity", k === "0" ? 1 : Number(k) / 10);
        else if (k === "Escape" && this.drag?.kind === "paint" && !this.drag.offline) {
          void this.conn.post({ type: "cancel" });
          this.drag = null;
        }
      }
    });

    canvas.addEventListener("contextmenu", (e) => e.preventDefault());
    canvas.addEventListener("pointerdown", (e) => {
      if (this.drag) return;
      const { x, y } = this.local(e, canvas);
      if (e.button === 0 && this.eyedropper) {
        void this.pickColor(x, y);
        return;
      }
      const paints = e.button === 0 && !e.altKey && this.mouseMode === "paint";
      if (paints) {
        this.beginLive(e.pointerId, this.point(e, x, y), e.timeStamp);
      } else {
        const pan = e.button === 1 || (e.button === 2 && e.shiftKey);
        this.drag = { kind: pan ? "pan" : "orbit", x, y, pointer: e.pointerId, moved: 0, alt: e.altKey && e.button === 0 };
      }
      try {
        canvas.setPointerCapture(e.pointerId);
      } catch {
        // A synthetic event's pointer cannot be captured; the drag still works.
      }
      e.preventDefault();
    });
    // A live stroke's points go as each pointer move arrives: `pointerrawupdate` (Chromium)
    // is dispatched at once, where `pointermove` waits for the next animation frame (half a
    // frame on average, a whole slow frame at worst); elsewhere `pointermove` carries them.
    const raw = "onpointerrawupdate" in canvas;
    const paintMove = (e: PointerEvent) => {
      const d = this.drag;
      if (!d || d.kind !== "paint" || d.pointer !== e.pointerId) return;
      const events = e.getCoalescedEvents ? e.getCoalescedEvents() : [e];
      const evs = events.length ? events : [e];
      const pts = evs.map((ev) => {
        const { x, y } = this.local(ev, canvas);
        return this.point(ev, x, y);
      });
      this.extendLive(pts, evs[0]!.timeStamp, false);
    };
    if (raw) canvas.addEventListener("pointerrawupdate", (e) => e.isTrusted && paintMove(e as PointerEvent));
    canvas.addEventListener("pointermove", (e) => {
      const d = this.drag;
      const { x: hx, y: hy } = this.local(e, canvas);
      this.hover = { x: hx, y: hy };
      this.updateCursor();
      if (!d || d.pointer !== e.pointerId) return;
      if (d.kind === "paint") {
        // (A script's synthetic pointermove has no raw update before it.)
        if (!raw || !e.isTrusted) paintMove(e);
        return;
      }
      const events = e.getCoalescedEvents ? e.getCoalescedEvents() : [e];
      const evs = events.length ? events : [e];
      for (const ev of evs) {
        const { x, y } = this.local(ev, canvas);
        d.moved += Math.abs(x - d.x) + Math.abs(y - d.y);
        if (d.kind === "orbit") this.viewer.orbit.rotate(x - d.x, y - d.y);
        else this.viewer.orbit.pan(x - d.x, y - d.y, this.viewer.size().height);
        d.x = x;
        d.y = y;
        this.viewer.invalidate();
      }
    });
    canvas.addEventListener("pointerleave", () => {
      this.hover = null;
      this.updateCursor();
    });
    const end = (e: PointerEvent) => {
      const d = this.drag;
      if (!d || d.pointer !== e.pointerId) return;
      if (d.kind === "paint") {
        this.extendLive([], e.timeStamp, true);
        this.drag = null;
        return;
      }
      this.drag = null;
      if (d.alt && d.moved < 3) {
        // Alt+click (no drag): the eyedropper.
        const { x, y } = this.local(e, canvas);
        void this.pickColor(x, y);
        return;
      }
      this.viewSettled(0);
    };
    canvas.addEventListener("pointerup", end);
    canvas.addEventListener("pointercancel", end);
    canvas.addEventListener(
      "wheel",
      (e) => {
        e.preventDefault();
        this.viewer.orbit.zoom(Math.exp(e.deltaY * 0.001));
        this.viewer.invalidate();
        this.updateCursor();
        this.viewSettled(150);
      },
      { passive: false },
    );
  }

  /**
   * Tells the server where the camera stopped, `delayMs` after the last call: it projects the
   * model for that view in idle time, so the first stroke after an orbit does not wait for it
   * (about 30 ns a triangle: 2 ms for the bunny, tens of ms for a scan).
   */
  private viewSettled(delayMs: number): void {
    window.clearTimeout(this.viewTimer);
    this.viewTimer = window.setTimeout(() => {
      if (this.connected) void this.conn.request({ type: "view", camera: this.viewer.cameraJson() }).ack;
    }, delayMs);
  }

  private local(e: PointerEvent, canvas: HTMLCanvasElement): { x: number; y: number } {
    const r = canvas.getBoundingClientRect();
    return { x: e.clientX - r.left, y: e.clientY - r.top };
  }

  private point(e: PointerEvent, x: number, y: number): number[] {
    return e.pointerType === "pen" && input("pressure").checked ? [x, y, e.pressure] : [x, y];
  }
}
