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
  /** pointer up (stroke sent) → pool update received */
  roundTrip: number;
  /** server: paint engine */
  serverPaint: number;
  /** server: GPU pool rewrite + encode */
  serverPack: number;
  /** round trip minus server work: transfer, (de)serialisation, queueing */
  transfer: number;
  /** texSubImage2D of the changed rows */
  gpuUpload: number;
  /** update received → frame drawn and finished (readPixels) */
  toPixels: number;
  /** pointer up → pixels on screen */
  total: number;
  bytes: number;
}

type Drag =
  | { kind: "paint"; points: number[][]; pointer: number }
  | { kind: "orbit" | "pan"; x: number; y: number; pointer: number };

interface Pending {
  t0: number;
  camera: CameraJson;
  stroke: StrokeJson;
  ack?: AckMsg;
  update?: { at: number; upload: number; bytes: number };
}

function $(id: string): HTMLElement {
  const e = document.getElementById(id);
  if (!e) throw new Error(`#${id} missing`);
  return e;
}
function input(id: string): HTMLInputElement {
  return $(id) as HTMLInputElement;
}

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
  readonly timings: StrokeTiming[] = [];
  private drag: Drag | null = null;
  private pending = new Map<number, Pending>();
  private readonly overlay: CanvasRenderingContext2D;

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
    this.wireUi(canvas);
  }

  // ---- brush and settings from the panel ----

  brush(): Omit<StrokeJson, "points"> {
    const hex = input("color").value;
    const rgb: [number, number, number] = [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16) / 255) as [
      number,
      number,
      number,
    ];
    const channel = ($("channel") as HTMLSelectElement).value || "diffuse";
    const info = this.channels.find((c) => c.name === channel);
    const b: Omit<StrokeJson, "points"> = {
      channel,
      color: info?.kind === "scalar" ? Number(input("value").value) : rgb,
      radius: Number(input("radius").value),
      hardness: Number(input("hardness").value),
      opacity: Number(input("opacity").value),
      spacing: 0.25,
      mode: this.brushMode,
    };
    return b;
  }

  settings(): SettingsJson {
    return {
      max_depth: Math.max(1, Math.min(20, Number(input("max-depth").value) || 14)),
      frozen: input("frozen").checked,
    };
  }

  // ---- actions (also used by the e2e tests through window.octexStudio) ----

  /** Sends one stroke; resolves when its pixels are on screen. */
  sendStroke(points: number[][], camera?: CameraJson, brush?: Partial<StrokeJson>): Promise<AckMsg> {
    const stroke: StrokeJson = { ...this.brush(), ...brush, points };
    const cam = camera ?? this.viewer.cameraJson();
    const t0 = performance.now();
    const { seq, ack } = this.conn.request({ type: "stroke", camera: cam, stroke, settings: this.settings() });
    this.pending.set(seq, { t0, camera: cam, stroke });
    return ack.then((a) => {
      const p = this.pending.get(seq);
      if (!a.ok || !p) {
        this.pending.delete(seq);
        this.clearOverlay();
        if (!a.ok) this.flash(a.error ?? "stroke failed");
        return a;
      }
      p.ack = a;
      return new Promise<AckMsg>((resolve) => {
        const check = () => {
          if (p.update) {
            this.viewer.afterNextFrame(() => {
              this.finishTiming(seq, p, performance.now());
              resolve(a);
            });
          } else setTimeout(check, 1);
        };
        check();
      });
    });
  }

  private finishTiming(seq: number, p: Pending, tPixels: number): void {
    this.pending.delete(seq);
    const a = p.ack!;
    const u = p.update!;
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
        break;
    }
  }

  private onBinary(m: MeshData | PoolUpdate, at: number): void {
    if (isMesh(m)) {
      this.channels = m.header.channels;
      const st = m.header.settings;
      this.normalThresholdDeg = st.normal_threshold_deg;
      input("max-depth").value = String(st.max_depth);
      input("frozen").checked = st.frozen;
      this.viewer.setMesh(m);
      this.fillChannelLists();
      this.meshLoaded = true;
      this.viewSettled(0);
      return;
    }
    const t = performance.now();
    this.viewer.applyPool(m);
    const upload = performance.now() - t;
    this.revision = m.header.revision;
    if (m.header.client === this.client && m.header.seq !== undefined) {
      const p = this.pending.get(m.header.seq);
      if (p) p.update = { at, upload, bytes: m.bytes };
    }
  }

  // ---- UI ----

  private fillChannelLists(): void {
    const ch = $("channel") as HTMLSelectElement;
    const view = $("view") as HTMLSelectElement;
    const keepCh = ch.value;
    const keepView = view.value;
    ch.innerHTML = "";
    view.innerHTML = "";
    view.add(new Option("Shaded", "shaded"));
    this.channels.forEach((c, i) => {
      ch.add(new Option(`${c.name} (${c.kind})`, c.name));
      view.add(new Option(`Channel: ${c.name}`, `channel:${i}`));
    });
    view.add(new Option("Octex cells", "cells"));
    if ([...ch.options].some((o) => o.value === keepCh)) ch.value = keepCh;
    if ([...view.options].some((o) => o.value === keepView)) view.value = keepView;
    this.applyView();
  }

  private applyView(): void {
    const v = ($("view") as HTMLSelectElement).value || "shaded";
    const mode: ViewMode = v.startsWith("channel") ? "channel" : v === "cells" ? "cells" : "shaded";
    const idx = v.startsWith("channel:") ? Number(v.slice(8)) : 0;
    this.viewer.setView(mode, idx, this.normalThresholdDeg);
  }

  private renderStatus(): void {
    const s = this.status;
    const el = $("status");
    if (!this.connected) {
      el.textContent = "disconnected: reconnecting…";
      return;
    }
    if (!s) return;
    const mb = (b: number) => (b / (1 << 20)).toFixed(1);
    const saved = s.save_error ? `save failed: ${s.save_error}` : s.saved ? "saved" : "unsaved changes";
    el.textContent = `${s.model} → ${s.octex} · ${s.nodes.toLocaleString()} nodes · ${mb(
      s.memory_bytes,
    )} MiB (GPU ${mb(s.gpu_bytes)} MiB) · ${saved}`;
    el.dataset.saved = String(s.saved);
    ($("undo") as HTMLButtonElement).disabled = !s.can_undo;
    ($("redo") as HTMLButtonElement).disabled = !s.can_redo;
  }

  private flash(text: string): void {
    const m = $("message");
    m.textContent = text;
    m.hidden = false;
    setTimeout(() => (m.hidden = true), 4000);
  }

  private setMouseMode(m: "paint" | "orbit"): void {
    this.mouseMode = m;
    $("mode-paint").classList.toggle("on", m === "paint");
    $("mode-orbit").classList.toggle("on", m === "orbit");
  }

  private setBrushMode(m: "paint" | "erase"): void {
    this.brushMode = m;
    $("brush-paint").classList.toggle("on", m === "paint");
    $("brush-erase").classList.toggle("on", m === "erase");
  }

  private clearOverlay(): void {
    const c = this.overlay.canvas;
    this.overlay.clearRect(0, 0, c.width, c.height);
  }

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

  private wireUi(canvas: HTMLCanvasElement): void {
    $("mode-paint").onclick = () => this.setMouseMode("paint");
    $("mode-orbit").onclick = () => this.setMouseMode("orbit");
    $("brush-paint").onclick = () => this.setBrushMode("paint");
    $("brush-erase").onclick = () => this.setBrushMode("erase");
    $("undo").onclick = () => void this.undo();
    $("redo").onclick = () => void this.redo();
    $("save").onclick = () => void this.save();
    $("view").onchange = () => this.applyView();
    for (const id of ["radius", "hardness", "opacity"]) {
      input(id).oninput = () => ($(`${id}-out`).textContent = input(id).value);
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
      const k = e.key.toLowerCase();
      const mod = e.ctrlKey || e.metaKey;
      if (mod && k === "z") {
        e.preventDefault();
        void (e.shiftKey ? this.redo() : this.undo());
      } else if (mod && k === "y") {
        e.preventDefault();
        void this.redo();
      } else if (mod && k === "s") {
        e.preventDefault();
        void this.save();
      } else if (!mod && (e.target as HTMLElement).tagName !== "INPUT") {
        if (k === "p") this.setMouseMode("paint");
        if (k === "o") this.setMouseMode("orbit");
      }
    });

    canvas.addEventListener("contextmenu", (e) => e.preventDefault());
    canvas.addEventListener("pointerdown", (e) => {
      if (this.drag) return;
      const { x, y } = this.local(e, canvas);
      const paints = e.button === 0 && !e.altKey && this.mouseMode === "paint";
      if (paints) {
        this.drag = { kind: "paint", points: [this.point(e, x, y)], pointer: e.pointerId };
        this.drawDab(x, y, this.pressure(e));
      } else {
        const pan = e.button === 1 || (e.button === 2 && e.shiftKey);
        this.drag = { kind: pan ? "pan" : "orbit", x, y, pointer: e.pointerId };
      }
      try {
        canvas.setPointerCapture(e.pointerId);
      } catch {
        // A synthetic event's pointer cannot be captured; the drag still works.
      }
      e.preventDefault();
    });
    canvas.addEventListener("pointermove", (e) => {
      const d = this.drag;
      if (!d || d.pointer !== e.pointerId) return;
      const events = e.getCoalescedEvents ? e.getCoalescedEvents() : [e];
      for (const ev of events.length ? events : [e]) {
        const { x, y } = this.local(ev, canvas);
        if (d.kind === "paint") {
          d.points.push(this.point(ev, x, y));
          this.drawDab(x, y, this.pressure(ev));
        } else {
          if (d.kind === "orbit") this.viewer.orbit.rotate(x - d.x, y - d.y);
          else this.viewer.orbit.pan(x - d.x, y - d.y, this.viewer.size().height);
          d.x = x;
          d.y = y;
          this.viewer.invalidate();
        }
      }
    });
    const end = (e: PointerEvent) => {
      const d = this.drag;
      if (!d || d.pointer !== e.pointerId) return;
      this.drag = null;
      if (d.kind === "paint") void this.sendStroke(d.points);
      else this.viewSettled(0);
    };
    canvas.addEventListener("pointerup", end);
    canvas.addEventListener("pointercancel", end);
    canvas.addEventListener(
      "wheel",
      (e) => {
        e.preventDefault();
        this.viewer.orbit.zoom(Math.exp(e.deltaY * 0.001));
        this.viewer.invalidate();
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

  private pressure(e: PointerEvent): number {
    return e.pointerType === "pen" && input("pressure").checked ? e.pressure : 1;
  }

  private point(e: PointerEvent, x: number, y: number): number[] {
    return e.pointerType === "pen" && input("pressure").checked ? [x, y, e.pressure] : [x, y];
  }
}
