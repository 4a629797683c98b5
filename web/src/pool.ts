import * as THREE from "three";
import { TEXTURES, type PoolUpdate } from "./protocol";

/**
 * The data textures of the octex (crates/octex-studio/src/gpu.rs): nodes, info (R32UI),
 * samples, extras (RGBA16F) and grid (R32UI). A full update reallocates them; a partial one
 * uploads the changed texel spans with texSubImage2D on three.js's own WebGL textures, after
 * growing a texture (keeping its content) when the pool grew.
 */
export class PoolTextures {
  readonly tex: THREE.DataTexture[];
  width = 0;
  channels = 1;
  cutDepth: number | null = null;
  /** Rows the pages' GPU can take (MAX_TEXTURE_SIZE). */
  readonly maxRows: number;

  constructor(private readonly renderer: THREE.WebGLRenderer) {
    this.tex = TEXTURES.map((_, i) => PoolTextures.texture(i, i === 2 || i === 3 ? new Uint16Array(4) : new Uint32Array(1), 1, 1));
    const gl = renderer.getContext() as WebGL2RenderingContext;
    this.maxRows = gl.getParameter(gl.MAX_TEXTURE_SIZE) as number;
  }

  private static texture(i: number, data: Uint32Array | Uint16Array, w: number, h: number): THREE.DataTexture {
    const half = i === 2 || i === 3;
    const t = half
      ? new THREE.DataTexture(data, w, h, THREE.RGBAFormat, THREE.HalfFloatType)
      : new THREE.DataTexture(data, w, h, THREE.RedIntegerFormat, THREE.UnsignedIntType);
    t.internalFormat = half ? "RGBA16F" : "R32UI";
    t.minFilter = THREE.NearestFilter;
    t.magFilter = THREE.NearestFilter;
    t.generateMipmaps = false;
    t.flipY = false;
    t.unpackAlignment = 4;
    t.needsUpdate = true;
    return t;
  }

  /** Applies an update; returns true when textures were replaced (rebind uniforms). */
  apply(u: PoolUpdate): boolean {
    const h = u.header;
    if (h.rows.some((r) => r > this.maxRows)) {
      throw new Error(`the octex needs ${Math.max(...h.rows)} texture rows; this GPU allows ${this.maxRows}`);
    }
    let replaced = false;
    this.channels = h.channels;
    this.cutDepth = h.cut_depth;
    for (let i = 0; i < TEXTURES.length; i++) {
      const t = this.tex[i]!;
      const rows = h.rows[i]!;
      if (h.full || h.width !== this.width || rows !== t.image.height) {
        // (Re)allocate, keeping what the texture held unless this is a whole new pool.
        const per = i === 2 || i === 3 ? 4 : 1;
        const data = per === 4 ? new Uint16Array(h.width * rows * 4) : new Uint32Array(h.width * rows);
        const old = t.image.data as Uint32Array | Uint16Array;
        if (!h.full && h.width === this.width) data.set(old.subarray(0, Math.min(old.length, data.length)));
        t.dispose();
        const n = PoolTextures.texture(i, data, h.width, rows);
        this.tex[i] = n;
        replaced = true;
      }
    }
    this.width = h.width;
    const last = h.part + 1 === h.parts;
    if (replaced) {
      // Fill the CPU copies first; the textures upload them whole, once the update's last
      // part is in (the parts of a whole pool fill the copies; uploading at each part would
      // upload the textures again and again).
      u.spans.forEach(([tex, start], k) => {
        const c = tex === 2 || tex === 3 ? 4 : 1;
        (this.tex[tex]!.image.data as Uint32Array | Uint16Array).set(u.data[k]!, start * c);
      });
      this.tex.forEach((t) => (t.needsUpdate = true));
      if (last) this.uploadPending();
      return true;
    }
    const gl = this.renderer.getContext() as WebGL2RenderingContext;
    const props = this.renderer.properties;
    const state = this.renderer.state;
    state.activeTexture(gl.TEXTURE0);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 4);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_ROW_LENGTH, 0);
    gl.pixelStorei(gl.UNPACK_SKIP_ROWS, 0);
    gl.pixelStorei(gl.UNPACK_SKIP_PIXELS, 0);
    const W = h.width;
    u.spans.forEach(([tex, start, len], k) => {
      const d = u.data[k]!;
      const t = this.tex[tex]!;
      const half = tex === 2 || tex === 3;
      const c = half ? 4 : 1; // array elements per texel
      // Keep the CPU copy current too (a context restore or a growth re-uploads it).
      (t.image.data as Uint32Array | Uint16Array).set(d, start * c);
      const glTex = (props.get(t) as { __webglTexture?: WebGLTexture }).__webglTexture;
      if (!glTex) {
        t.needsUpdate = true;
        return;
      }
      state.bindTexture(gl.TEXTURE_2D, glTex);
      const [format, type] = half ? [gl.RGBA, gl.HALF_FLOAT] : [gl.RED_INTEGER, gl.UNSIGNED_INT];
      // A linear texel range is a partial first row, whole rows, a partial last row.
      let at = start;
      let off = 0;
      const end = start + len;
      while (at < end) {
        const x = at % W;
        const y = Math.floor(at / W);
        const rows = x === 0 ? Math.floor((end - at) / W) : 0;
        if (rows > 0) {
          gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, y, W, rows, format, type, d, off * c);
          at += rows * W;
          off += rows * W;
        } else {
          const w = Math.min(W - x, end - at);
          gl.texSubImage2D(gl.TEXTURE_2D, 0, x, y, w, 1, format, type, d, off * c);
          at += w;
          off += w;
        }
      }
    });
    gl.bindTexture(gl.TEXTURE_2D, null);
    state.reset();
    if (last) this.uploadPending();
    return false;
  }

  /** Uploads the textures reallocated by this update's parts (their CPU copies are complete). */
  private uploadPending(): void {
    for (const t of this.tex) {
      if (!(this.renderer.properties.get(t) as { __webglTexture?: WebGLTexture }).__webglTexture) this.renderer.initTexture(t);
    }
  }
}
