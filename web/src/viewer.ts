import * as THREE from "three";
import { acceleratedRaycast, computeBoundsTree } from "three-mesh-bvh";
import { Orbit } from "./orbit";
import { PoolTextures } from "./pool";
import type { CameraJson, ChannelInfo, MeshData, PoolUpdate } from "./protocol";
import { LATTICE_CELLS, octexFragment, octexVertex } from "./shaders/octex.glsl";

export type ViewMode = "shaded" | "channel" | "cells";

/** The 3D viewport: renderer, camera rig, the model and its octex material. */
export class Viewer {
  readonly renderer: THREE.WebGLRenderer;
  readonly camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
  readonly orbit = new Orbit(this.camera);
  readonly pool: PoolTextures;
  private readonly scene = new THREE.Scene();
  private readonly material: THREE.ShaderMaterial;
  private mesh: THREE.Mesh | null = null;
  private channels: ChannelInfo[] = [];
  private dirty = true;
  /**
   * An update in several parts is being applied: frames wait for its last part (a frame
   * would show a torn pool, and in software GL each frame of a large tree takes most of a
   * second: drawn between the parts of a whole pool, they held its opening for seconds).
   */
  private partial = false;
  private frameCallbacks: (() => void)[] = [];
  /** Rendered frames (for the frame-rate benchmark). */
  frames = 0;
  /** Render every animation frame, not only when something changed (benchmarks). */
  continuous = false;

  constructor(readonly canvas: HTMLCanvasElement) {
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(1);
    this.scene.background = new THREE.Color(0x2b2f36);
    this.pool = new PoolTextures(this.renderer);
    this.material = new THREE.ShaderMaterial({
      glslVersion: THREE.GLSL3,
      vertexShader: octexVertex,
      fragmentShader: octexFragment,
      side: THREE.DoubleSide,
      uniforms: {
        uNodes: { value: this.pool.tex[0] },
        uInfo: { value: this.pool.tex[1] },
        uSamples: { value: this.pool.tex[2] },
        uExtras: { value: this.pool.tex[3] },
        uGrid: { value: this.pool.tex[4] },
        uRootMin: { value: new THREE.Vector3() },
        uRootSize: { value: 1 },
        uLatticeScale: { value: LATTICE_CELLS },
        uChannels: { value: 1 },
        uChannel: { value: 0 },
        uScalar: { value: 0 },
        uMode: { value: 0 },
        uCosThreshold: { value: 0 },
        uFilter: { value: 1 },
        uFootprint: { value: 0 },
        uBase: { value: 0 },
        uRough: { value: -1 },
        uMetal: { value: -1 },
        uHeight: { value: -1 },
        uCursor: { value: new THREE.Vector3() },
        uCursorRadius: { value: 0 },
        uCursorHardness: { value: 1 },
      },
    });
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
    const loop = () => {
      requestAnimationFrame(loop);
      this.render();
    };
    requestAnimationFrame(loop);
  }

  /** Canvas size in CSS pixels: the camera's width and height in the protocol. */
  size(): { width: number; height: number } {
    return { width: Math.max(1, this.canvas.clientWidth), height: Math.max(1, this.canvas.clientHeight) };
  }

  private resize(): void {
    const { width, height } = this.size();
    this.renderer.setSize(width, height, false);
    this.camera.aspect = width / height;
    this.orbit.apply();
    this.invalidate();
  }

  invalidate(): void {
    this.dirty = true;
  }

  /** Runs `f` right after the next frame has been drawn (and finished, see `render`). */
  afterNextFrame(f: () => void): void {
    this.frameCallbacks.push(f);
    this.dirty = true;
  }

  setMesh(m: MeshData): void {
    if (this.mesh) {
      this.scene.remove(this.mesh);
      this.mesh.geometry.dispose();
    }
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(new Float32Array(m.positions), 3));
    g.setAttribute("normal", new THREE.BufferAttribute(new Float32Array(m.normals), 3));
    g.setIndex(new THREE.BufferAttribute(new Uint32Array(m.indices), 1));
    g.computeBoundingSphere();
    // A BVH for picking: the brush cursor and the eyedropper raycast on every move.
    (g as unknown as { computeBoundsTree: typeof computeBoundsTree }).computeBoundsTree = computeBoundsTree;
    (g as unknown as { computeBoundsTree: () => void }).computeBoundsTree();
    this.mesh = new THREE.Mesh(g, this.material);
    this.mesh.raycast = acceleratedRaycast;
    this.mesh.frustumCulled = false;
    this.scene.add(this.mesh);
    const u = this.material.uniforms;
    u.uRootMin!.value = new THREE.Vector3(...m.header.root_min);
    u.uRootSize!.value = m.header.root_size;
    // As the core computes it: 2^21 / size, rounded to f32.
    u.uLatticeScale!.value = Math.fround(LATTICE_CELLS / m.header.root_size);
    this.channels = m.header.channels;
    const find = (names: string[], kind: "color" | "scalar") =>
      this.channels.findIndex((c) => c.kind === kind && names.includes(c.name));
    const base = find(["base_color", "diffuse", "albedo", "color"], "color");
    u.uBase!.value = base >= 0 ? base : this.channels.findIndex((c) => c.kind === "color");
    u.uRough!.value = find(["roughness"], "scalar");
    u.uMetal!.value = find(["metallic", "metalness"], "scalar");
    u.uHeight!.value = find(["height", "bump"], "scalar");
    this.frame();
  }

  /** Frames the model (its bounding sphere fills the view), from the current direction. */
  frame(): void {
    const s = this.mesh?.geometry.boundingSphere;
    if (!s) return;
    this.orbit.frame(s.center, s.radius);
    this.invalidate();
  }

  /** Shows the brush on the surface at `point` (model space), or hides it. */
  setCursor(point: [number, number, number] | null, radiusModel: number, hardness: number): void {
    const u = this.material.uniforms;
    if (point) (u.uCursor!.value as THREE.Vector3).set(...point);
    u.uCursorRadius!.value = point ? radiusModel : 0;
    u.uCursorHardness!.value = hardness;
    this.invalidate();
  }

  /** Model units per CSS pixel at the model-space point `p`. */
  pixelSizeAt(p: [number, number, number]): number {
    const d = new THREE.Vector3(...p).applyMatrix4(this.camera.matrixWorldInverse).z;
    const h = this.size().height;
    return (2 * Math.abs(d) * Math.tan(THREE.MathUtils.degToRad(this.camera.fov) / 2)) / h;
  }

  /** Display filtering: the level by footprint (MIP) or the finest cells; `footprint` > 0
   * forces one model-space footprint (tests compare it with `octex sample --footprint`). */
  setFilter(mip: boolean, footprint = 0): void {
    const u = this.material.uniforms;
    u.uFilter!.value = mip ? 1 : 0;
    u.uFootprint!.value = footprint;
    this.invalidate();
  }

  applyPool(u: PoolUpdate): void {
    this.partial = u.header.part + 1 < u.header.parts;
    const un = this.material.uniforms;
    if (this.pool.apply(u)) {
      un.uNodes!.value = this.pool.tex[0];
      un.uInfo!.value = this.pool.tex[1];
      un.uSamples!.value = this.pool.tex[2];
      un.uExtras!.value = this.pool.tex[3];
      un.uGrid!.value = this.pool.tex[4];
    }
    un.uChannels!.value = this.pool.channels;
    this.invalidate();
  }

  setView(mode: ViewMode, channel: number, thresholdDeg: number): void {
    const u = this.material.uniforms;
    u.uMode!.value = mode === "shaded" ? 0 : mode === "channel" ? 1 : 2;
    u.uChannel!.value = channel;
    u.uScalar!.value = this.channels[channel]?.kind === "scalar" ? 1 : 0;
    u.uCosThreshold!.value = Math.cos(THREE.MathUtils.degToRad(thresholdDeg));
    this.invalidate();
  }

  /** The model-space point and normal under canvas pixel (x, y) (CSS pixels), if any. */
  pick(x: number, y: number): { point: [number, number, number]; normal: [number, number, number] } | null {
    if (!this.mesh) return null;
    const { width, height } = this.size();
    const ray = new THREE.Raycaster();
    (ray as unknown as { firstHitOnly: boolean }).firstHitOnly = true;
    ray.setFromCamera(new THREE.Vector2((2 * x) / width - 1, 1 - (2 * y) / height), this.camera);
    const hit = ray.intersectObject(this.mesh, false)[0];
    if (!hit || !hit.face) return null;
    const n = hit.face.normal;
    return { point: [hit.point.x, hit.point.y, hit.point.z], normal: [n.x, n.y, n.z] };
  }

  cameraJson(): CameraJson {
    const { width, height } = this.size();
    const p = this.camera.position;
    const t = this.orbit.target;
    return {
      eye: [p.x, p.y, p.z],
      target: [t.x, t.y, t.z],
      up: [0, 1, 0],
      fov_y: this.camera.fov,
      width,
      height,
      near: this.camera.near,
    };
  }

  private render(): void {
    if ((!this.dirty && !this.continuous) || this.partial) return;
    this.dirty = false;
    this.renderer.render(this.scene, this.camera);
    this.frames++;
    if (this.frameCallbacks.length) {
      // Force the GPU to finish so a timing taken now is "pixels on screen".
      const gl = this.renderer.getContext();
      const px = new Uint8Array(4);
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      const cbs = this.frameCallbacks;
      this.frameCallbacks = [];
      cbs.forEach((f) => f());
    }
  }
}
