import * as THREE from "three";
import type { PoolUpdate } from "./protocol";

/**
 * The two data textures of the octex (node pool R32UI, sample pool RGBA32F). A full update
 * replaces the textures; a partial one uploads only the changed row spans with
 * texSubImage2D on three.js's own WebGL texture objects.
 */
export class PoolTextures {
  nodes: THREE.DataTexture;
  samples: THREE.DataTexture;
  width = 0;
  stride = 2;
  samplesPerNode = 2;

  constructor(private readonly renderer: THREE.WebGLRenderer) {
    this.nodes = PoolTextures.nodeTexture(new Uint32Array(8), 8, 1);
    this.samples = PoolTextures.sampleTexture(new Float32Array(4), 1, 1);
  }

  private static nodeTexture(data: Uint32Array, w: number, h: number): THREE.DataTexture {
    const t = new THREE.DataTexture(data, w, h, THREE.RedIntegerFormat, THREE.UnsignedIntType);
    t.internalFormat = "R32UI";
    PoolTextures.plain(t);
    return t;
  }

  private static sampleTexture(data: Float32Array, w: number, h: number): THREE.DataTexture {
    const t = new THREE.DataTexture(data, w, h, THREE.RGBAFormat, THREE.FloatType);
    t.internalFormat = "RGBA32F";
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
      h.sample_rows !== this.samples.image.height;
    if (resized) {
      if (!h.full) throw new Error("pool resized without a full update");
      const n = new Uint32Array(h.width * h.node_rows);
      const s = new Float32Array(h.width * h.sample_rows * 4);
      h.spans.forEach(([tex, row], i) => {
        const d = u.data[i]!;
        if (tex === 0) n.set(d as Uint32Array, row * h.width);
        else s.set(d as Float32Array, row * h.width * 4);
      });
      this.nodes.dispose();
      this.samples.dispose();
      this.nodes = PoolTextures.nodeTexture(n, h.width, h.node_rows);
      this.samples = PoolTextures.sampleTexture(s, h.width, h.sample_rows);
      this.width = h.width;
      this.stride = h.sample_stride;
      this.samplesPerNode = h.samples_per_node;
      this.renderer.initTexture(this.nodes);
      this.renderer.initTexture(this.samples);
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
    h.spans.forEach(([tex, row, rows], i) => {
      const d = u.data[i]!;
      const t = tex === 0 ? this.nodes : this.samples;
      // Keep the CPU copy current too (a context restore re-uploads it).
      const mirror = t.image.data as Uint32Array | Float32Array;
      if (tex === 0) (mirror as Uint32Array).set(d as Uint32Array, row * h.width);
      else (mirror as Float32Array).set(d as Float32Array, row * h.width * 4);
      const glTex = (props.get(t) as { __webglTexture?: WebGLTexture }).__webglTexture;
      if (!glTex) {
        t.needsUpdate = true;
        return;
      }
      state.bindTexture(gl.TEXTURE_2D, glTex);
      if (tex === 0) {
        gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, row, h.width, rows, gl.RED_INTEGER, gl.UNSIGNED_INT, d);
      } else {
        gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, row, h.width, rows, gl.RGBA, gl.FLOAT, d);
      }
    });
    gl.bindTexture(gl.TEXTURE_2D, null);
    state.reset();
    return false;
  }
}
