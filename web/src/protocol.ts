// The studio's wire protocol (server: crates/octex-studio/src/server.rs and gpu.rs).
//
// Page -> server, text JSON: {type: "stroke", seq, camera, stroke, settings} | {type: "undo" |
// "redo" | "save" | "status", seq} | {type: "view", seq, camera} (where the camera stopped). Camera and stroke are exactly the JSON of `octex paint`
// scripts; width/height are the canvas size in CSS pixels and points are CSS pixels from the
// canvas's top-left corner.
// Server -> page: text {type: "hello" | "ack" | "status" | "reload"}; binary "OXMS" (mesh) and
// "OXPL" (rows of the GPU pool). Binary layout: u32 magic, u32 header length, JSON header
// (padded to 4 bytes), payload.

export interface CameraJson {
  eye: [number, number, number];
  target: [number, number, number];
  up: [number, number, number];
  fov_y: number;
  width: number;
  height: number;
}

export interface StrokeJson {
  channel: string;
  /** RGB for colour channels, one number for scalar channels. */
  color: [number, number, number] | number;
  radius: number;
  hardness: number;
  opacity: number;
  spacing: number;
  mode: "paint" | "erase";
  points: number[][];
}

/** A field left out keeps the octex's own value (the octex stores its limits). */
export interface SettingsJson {
  max_depth?: number;
  max_nodes?: number;
  frozen?: boolean;
  normal_threshold_deg?: number;
}

export interface ChannelInfo {
  name: string;
  kind: "color" | "scalar";
  default: [number, number, number, number];
}

export interface StatusMsg {
  type: "status";
  revision: number;
  saved: boolean;
  save_error: string | null;
  nodes: number;
  leaves: number;
  memory_bytes: number;
  gpu_bytes: number;
  can_undo: boolean;
  can_redo: boolean;
  model: string;
  octex: string;
}

export interface AckMsg {
  type: "ack";
  seq: number;
  ok: boolean;
  error: string | null;
  paint_ms?: number;
  pack_ms?: number;
  encode_ms?: number;
  revision?: number;
  added?: number;
  removed?: number;
}

export interface HelloMsg {
  type: "hello";
  client: number;
  revision: number;
}

export type TextMsg = StatusMsg | AckMsg | HelloMsg | { type: "reload" };

export interface MeshHeader {
  kind: "mesh";
  vertices: number;
  triangles: number;
  root_min: [number, number, number];
  root_size: number;
  channels: ChannelInfo[];
  /** The octex's own limits and normal threshold. */
  settings: Required<SettingsJson>;
  model: string;
}

export interface MeshData {
  header: MeshHeader;
  positions: Float32Array;
  normals: Float32Array;
  indices: Uint32Array;
}

/** [texture (0 nodes, 1 samples), first texel, texel count]; texel i is at (i % width, i / width) */
export type Span = [number, number, number];

export interface PoolHeader {
  kind: "pool";
  full: boolean;
  width: number;
  node_rows: number;
  sample_rows: number;
  /** Rows of the grid texture (R32UI, `width` texels a row). */
  grid_rows: number;
  /** Depth of the cells the grid indexes (its side is 2^grid_depth). */
  grid_depth: number;
  sample_stride: number;
  samples_per_node: number;
  spans: Span[];
  revision: number;
  client?: number;
  seq?: number;
}

export interface PoolUpdate {
  header: PoolHeader;
  /** One typed array per span, in order: Uint32Array for nodes and grid, Uint16Array (half floats) for samples. */
  data: (Uint32Array | Uint16Array)[];
  bytes: number;
}

export const MESH_MAGIC = 0x534d584f; // "OXMS" little-endian
export const POOL_MAGIC = 0x4c50584f; // "OXPL"

function header(buf: ArrayBuffer): { magic: number; json: unknown; offset: number } {
  const dv = new DataView(buf);
  const magic = dv.getUint32(0, true);
  const len = dv.getUint32(4, true);
  const text = new TextDecoder().decode(new Uint8Array(buf, 8, len));
  return { magic, json: JSON.parse(text) as unknown, offset: 8 + len };
}

export function decodeBinary(buf: ArrayBuffer): MeshData | PoolUpdate {
  const { magic, json, offset } = header(buf);
  if (magic === MESH_MAGIC) {
    const h = json as MeshHeader;
    const n = h.vertices * 3;
    const positions = new Float32Array(buf, offset, n);
    const normals = new Float32Array(buf, offset + 4 * n, n);
    const indices = new Uint32Array(buf, offset + 8 * n, h.triangles * 3);
    return { header: h, positions, normals, indices };
  }
  if (magic === POOL_MAGIC) {
    const h = json as PoolHeader;
    const data: (Uint32Array | Uint16Array)[] = [];
    let o = offset;
    for (const [tex, , texels] of h.spans) {
      if (tex !== 1) {
        data.push(new Uint32Array(buf, o, texels));
        o += 4 * texels;
      } else {
        // RGBA half floats (IEEE binary16 bits).
        data.push(new Uint16Array(buf, o, texels * 4));
        o += 8 * texels;
      }
    }
    return { header: h, data, bytes: buf.byteLength };
  }
  throw new Error(`unknown binary message 0x${magic.toString(16)}`);
}

export function isMesh(m: MeshData | PoolUpdate): m is MeshData {
  return (m as MeshData).positions !== undefined;
}
