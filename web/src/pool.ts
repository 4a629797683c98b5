import * as THREE from "three";
import type { PoolUpdate } from "./protocol";

/**
 * The three data textures of the octex (node pool R32UI, sample pool RGBA16F, grid R32UI:
 * crates/octex-studio/src/gpu.rs). A full update replaces the textures; a partial one
 * uploads only the changed row spans with texSubImage2D on three.js's own WebGL texture
 * objects.
 */
export class PoolTextures {
  nodes: THREE.DataTexture;
  samples: THREE.DataTexture;
  grid: THREE.DataTexture;
  width = 0;
  stride = 2;
  samplesPerNode = 2;

  constructor(private readonly renderer: THREE.WebGLRenderer) {
    this.nodes = PoolTextures.nodeTexture(new Uint32Array(8), 8, 1);
    this.samples = PoolTextures.sampleTexture(new Uint16Array(4), 1, 1);
    this.grid = PoolTextures.nodeTexture(new Uint32Array(8), 8, 1);
  }

  private static nodeTexture(data: Uint32Array, w: number, h: number): THREE.DataTexture {
    const t = new THREE.DataTexture(data, w, h, THREE.RedIntegerFormat, THREE.UnsignedIntType);
    t.internalFormat = "R32UI";
    PoolTextures.plain(t);
    return t;
  }

  private static sampleTexture(data: Uint16Array, w: number, h: number): THREE.DataTexture {
    const t = new THREE.DataTexture(data, w, h, THREE.RGBAFormat, THREE.HalfFloatType);
    t.internalFormat = "RGBA16F";
    PoolTextures.plain(t);
    return t;
  }

  private static plain(t: THREE.DataTexture): void {
    t.minFilter = THREE.NearestFilter;
    t.magFilter = THREE.NearestFilter;
    t.generateMipmaps = false;
    t.flipY = false;
    t.unpackAlignment = 4;
    t.needsUpdate = true;
  }

  /** Applies an update; returns true when the textures were replaced (rebind uniforms). */
  apply(u: PoolUpdate): boolean {
    const h = u.header;
    const resized =
      h.full ||
      h.width !== this.width ||
      h.node_rows !== this.nodes.image.height ||
      h.sample_rows !== this.samples.image.height ||
      h.grid_rows !== this.grid.image.height;
    if (resized) {
      if (!h.full) throw new Error("pool resized without a full update");
      const n = new Uint32Array(h.width * h.node_rows);
      const s = new Uint16Array(h.width * h.sample_rows * 4);
      const g = new Uint32Array(h.width * h.grid_rows);
      h.spans.forEach(([tex, start], i) => {
        const d = u.data[i]!;
        if (tex === 0) n.set(d, start);
        else if (tex === 1) s.set(d, start * 4);
        else g.set(d, start);
      });
      this.nodes.dispose();
      this.samples.dispose();
      this.grid.dispose();
      this.nodes = PoolTextures.nodeTexture(n, h.width, h.node_rows);
      this.samples = PoolTextures.sampleTexture(s, h.width, h.sample_rows);
      this.grid = PoolTextures.nodeTexture(g, h.width, h.grid_rows);
      this.width = h.width;
      this.stride = h.sample_stride;
      this.samplesPerNode = h.samples_per_node;
      this.renderer.initTexture(this.nodes);
      this.renderer.initTexture(this.samples);
      this.renderer.initTexture(this.grid);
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
    h.spans.forEach(([tex, start, len], i) => {
      const d = u.data[i]!;
      const t = tex === 0 ? this.nodes : tex === 1 ? this.samples : this.grid;
      const c = tex === 1 ? 4 : 1; // array elements per texel
      // Keep the CPU copy current too (a context restore re-uploads it).
      (t.image.data as Uint32Array | Uint16Array).set(d, start * c);
      const glTex = (props.get(t) as { __webglTexture?: WebGLTexture }).__webglTexture;
      if (!glTex) {
        t.needsUpdate = true;
        return;
      }
      state.bindTexture(gl.TEXTURE_2D, glTex);
      const [format, type] = tex === 1 ? [gl.RGBA, gl.HALF_FLOAT] : [gl.RED_INTEGER, gl.UNSIGNED_INT];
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
    return false;
  }
}
