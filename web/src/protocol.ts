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
  /** Near plane (model units): must be closer than the surface painted. */
  near: number;
}

export interface StrokeJson {
  channel: string;
  /** RGB for colour channels, one number for scalar channels. */
  color?: [number, number, number];
  value?: number;
  radius: number;
  hardness: number;
  opacity: number;
  spacing: number;
  mode: "paint" | "erase";
  points: number[][];
  mirror?: "x" | "y" | "z";
  mirror_through?: "center" | "origin";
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
  type: string;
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
  can_bake: boolean;
  cut_depth: number | null;
  max_depth: number;
  stroke_open: number | null;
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
  bytes?: number;
  revision?: number;
  added?: number;
  removed?: number;
  logged?: boolean;
  merged?: boolean;
  warning?: string | null;
  status?: StatusMsg;
  value?: [number, number, number, number];
  kind?: "color" | "scalar";
  channels?: ChannelInfo[];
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
  bounds_min: [number, number, number];
  bounds_max: [number, number, number];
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

/** Textures of the pool, in span order: nodes, info (R32UI), samples, extras (RGBA16F), grid (R32UI). */
export const TEXTURES = ["nodes", "info", "samples", "extras", "grid"] as const;

/** [texture index, first texel, texel count]; texel i is at (i % width, i / width). */
export type Span = [number, number, number];

export interface PoolHeader {
  kind: "pool";
  /** The first part of a whole pool: the page (re)allocates every texture. */
  full: boolean;
  part: number;
  parts: number;
  width: number;
  /** Rows of each texture, in TEXTURES order. */
  rows: number[];
  channels: number;
  grid_depth: number;
  /** Depth of the level-of-detail cut shown when the tree is larger than the textures. */
  cut_depth: number | null;
  spans: number;
  raw_bytes: number;
  deflate: boolean;
  revision: number;
  client?: number;
  seq?: number;
}

export interface PoolUpdate {
  header: PoolHeader;
  spans: Span[];
  /** One typed array per span: Uint32Array for nodes, info and grid, Uint16Array (half floats) for samples. */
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

async function inflate(bytes: Uint8Array): Promise<ArrayBuffer> {
  const ds = new DecompressionStream("deflate");
  const out = new Blob([bytes as BlobPart]).stream().pipeThrough(ds);
  return new Response(out).arrayBuffer();
}

/** Decodes a binary message (pool blocks may be deflate-compressed, hence async). */
export async function decodeBinary(buf: ArrayBuffer): Promise<MeshData | PoolUpdate> {
  const { magic, json, offset } = header(buf);
  if (magic === POOL_MAGIC && (json as PoolHeader).deflate) {
    return pool(json as PoolHeader, await inflate(new Uint8Array(buf, offset)), buf.byteLength);
  }
  return decode(buf, magic, json, offset);
}

/**
 * Decodes a binary message at once, or returns null when its block is compressed (then
 * {@link decodeBinary}). A live stroke's small updates come uncompressed: decoding them here
 * spares the DecompressionStream's tasks, each of which waits its turn behind the frames.
 */
export function decodeBinarySync(buf: ArrayBuffer): MeshData | PoolUpdate | null {
  const { magic, json, offset } = header(buf);
  if (magic === POOL_MAGIC && (json as PoolHeader).deflate) return null;
  return decode(buf, magic, json, offset);
}

function decode(buf: ArrayBuffer, magic: number, json: unknown, offset: number): MeshData | PoolUpdate {
  if (magic === MESH_MAGIC) {
    const h = json as MeshHeader;
    const n = h.vertices * 3;
    const positions = new Float32Array(buf, offset, n);
    const normals = new Float32Array(buf, offset + 4 * n, n);
    const indices = new Uint32Array(buf, offset + 8 * n, h.triangles * 3);
    return { header: h, positions, normals, indices };
  }
  if (magic === POOL_MAGIC) {
    return pool(json as PoolHeader, new Uint8Array(buf, offset).slice().buffer, buf.byteLength);
  }
  throw new Error(`unknown binary message 0x${magic.toString(16)}`);
}

/** A pool message's update from its (inflated) block. */
function pool(h: PoolHeader, block: ArrayBuffer, bytes: number): PoolUpdate {
  const dv = new DataView(block);
  const spans: Span[] = [];
  for (let k = 0; k < h.spans; k++) {
    spans.push([dv.getUint32(12 * k, true), dv.getUint32(12 * k + 4, true), dv.getUint32(12 * k + 8, true)]);
  }
  const data: (Uint32Array | Uint16Array)[] = [];
  let o = 12 * h.spans;
  for (const [tex, , texels] of spans) {
    if (tex === 2 || tex === 3) {
      // RGBA half floats (IEEE binary16 bits).
      data.push(new Uint16Array(block, o, texels * 4));
      o += 8 * texels;
    } else {
      data.push(new Uint32Array(block, o, texels));
      o += 4 * texels;
    }
  }
  return { header: h, spans, data, bytes };
}

export function isMesh(m: MeshData | PoolUpdate): m is MeshData {
  return (m as MeshData).positions !== undefined;
}
