// Per-pixel octex lookup (layout: crates/octex-studio/src/gpu.rs). The fragment shader walks
// the node pool with the interpolated reference position, as the core's filtered lookup does
// (`Octex::get_filtered`, `PackedOctex::filtered`): the level is log2(root / footprint) for
// the pixel's model-space footprint, the filtered samples (the paper's 3D MIP map) of the two
// nearest levels are blended, a leaf or a missing child stands for everything below it, and
// among a node's samples (the primary and every normal-tagged extra) the one facing the
// surface normal is taken (paper section 5), and so among a thin part's side records for its
// filtered sample. The same walk in Rust checks the textures in
// `cargo test -p octex-studio` (core_engine.rs, PageTextures::lookup).

export const POOL_WIDTH = 2048;
/// Levels of the core's lattice (`octex::tree::LATTICE_BITS`): depths 0..=20.
export const LATTICE_BITS = 21;
/// Lattice points per root edge, 2^LATTICE_BITS.
export const LATTICE_CELLS = 2 ** LATTICE_BITS;
/// Depth of the cells the grid texture indexes (crates/octex-studio/src/gpu.rs GRID_DEPTH).
export const GRID_DEPTH = 5;
/// Most records of one kind (extra samples, side records) the shader reads for a node
/// (crates/octex-studio/src/gpu.rs MAX_EXTRAS, MAX_SIDES).
export const MAX_EXTRAS_SHOWN = 15;

export const octexVertex = /* glsl */ `
varying vec3 vRef;
varying vec3 vRefNormal;
varying vec3 vViewPos;
varying vec3 vViewNormal;
void main() {
  vRef = position;            // the reference pose is the displayed pose here
  vRefNormal = normal;
  vec4 mv = modelViewMatrix * vec4(position, 1.0);
  vViewPos = mv.xyz;
  vViewNormal = normalMatrix * normal;
  gl_Position = projectionMatrix * mv;
}
`;

export const octexFragment = /* glsl */ `
precision highp float;
precision highp int;
precision highp usampler2D;

uniform usampler2D uNodes;
uniform usampler2D uInfo;      // bit 31 all children, bit 30 cut, bits 8..30 first record, 0..4 extras, 4..8 sides
uniform usampler2D uGrid;      // (slot + 1) | depth << 27 of the node holding each depth-5 cell
uniform sampler2D uSamples;    // per slot: primary tag, C values, C filtered values
uniform sampler2D uExtras;     // records: tag, C values (extra samples, then side records)
uniform vec3 uRootMin;
uniform float uRootSize;
uniform float uLatticeScale;  // 2^21 / root size, in f32 as the core computes it
uniform int uChannels;
uniform int uChannel;         // channel shown alone (mode 1)
uniform int uScalar;          // the shown channel is a scalar
uniform int uMode;            // 0 shaded (every channel combined), 1 channel alone, 2 cells
uniform float uCosThreshold;
uniform int uFilter;          // 1: level by footprint (MIP), 0: the finest cells
uniform float uFootprint;     // > 0: this model-space footprint instead of the pixel's
uniform int uBase;            // channels of the combined view (-1: none)
uniform int uRough;
uniform int uMetal;
uniform int uHeight;
uniform vec3 uCursor;         // brush cursor on the surface (model space)
uniform float uCursorRadius;  // model units (0: no cursor)
uniform float uCursorHardness;

varying vec3 vRef;
varying vec3 vRefNormal;
varying vec3 vViewPos;
varying vec3 vViewNormal;
layout(location = 0) out highp vec4 outColor;

const int W = ${POOL_WIDTH};
const uint ALL_CHILDREN = 0x80000000u;
const uint CUT = 0x40000000u;

ivec2 at(int i) { return ivec2(i % W, i / W); }

// Among a node's records in uExtras from record "first" ("count" of them), after the candidate
// already found (best, bestDot, untagged: texel addresses as below, -1 for none), the one a
// lookup facing n reads: the closest tagged one within the threshold, else the first
// untagged one, else the closest tagged one (the core's rule, paper section 5).
int pickRecords(int first, int count, vec3 n, int best, float bestDot, int untagged) {
  for (int k = 0; k < ${MAX_EXTRAS_SHOWN}; k++) {
    if (k >= count) break;
    int r = (first + k) * (1 + uChannels);
    vec4 t = texelFetch(uExtras, at(r), 0);
    if (t.w < 1.5) { if (untagged == -1) untagged = -(r + 1) - 1; }
    else {
      float d = dot(t.xyz, n);
      if (best == -1 || d > bestDot) { bestDot = d; best = -(r + 1) - 1; }
    }
  }
  if (best != -1 && bestDot >= uCosThreshold) return best;
  if (untagged != -1) return untagged;
  return best;
}

// The texel where a node's chosen sample's values start: >= 0 in uSamples, < 0 in uExtras
// (-(texel + 1)).
int pick(int node, vec3 n) {
  int base = node * (1 + 2 * uChannels);
  uint info = texelFetch(uInfo, at(node), 0).r;
  int start = int((info >> 8u) & 0x3FFFFFu);
  int count = int(info & 0xFu);
  vec4 t0 = texelFetch(uSamples, at(base), 0);
  int best = t0.w < 1.5 ? -1 : base + 1;
  int untagged = t0.w < 1.5 ? base + 1 : -1;
  int a = pickRecords(start, count, n, best, best == -1 ? -1e9 : dot(t0.xyz, n), untagged);
  return a == -1 ? base + 1 : a;
}

// The node's filtered sample as a lookup facing n reads it: at a thin part (a parent with
// side records, after its extra samples) the side facing n, else the mean of its subtree
// (Octex::get_filtered).
int filtered(int node, vec3 n) {
  uint info = texelFetch(uInfo, at(node), 0).r;
  int sides = int((info >> 4u) & 0xFu);
  if (sides > 0) {
    int first = int((info >> 8u) & 0x3FFFFFu) + int(info & 0xFu);
    int a = pickRecords(first, sides, n, -1, -1e9, -1);
    if (a != -1) return a;
  }
  return node * (1 + 2 * uChannels) + 1 + uChannels;
}

vec4 fetchValue(int addr, int ch) {
  if (addr >= 0) return texelFetch(uSamples, at(addr + ch), 0);
  return texelFetch(uExtras, at(-addr - 1 + ch), 0);
}

// The two values to blend for p (texel addresses a0, a1) and the blend weight; the node the
// walk ended at, with its depth and cell (for the cells view).
void lookup(vec3 p, vec3 n, float width, out int a0, out int a1, out float t,
            out int node, out int depth, out vec3 cmin, out float csize) {
  float lod = width > 0.0 ? max(log2(uRootSize / width), 0.0) : 1e9;
  int d0 = lod < 64.0 ? int(floor(lod)) : 1000;
  t = lod < 64.0 ? lod - floor(lod) : 0.0;
  vec3 f = (p - uRootMin) * uLatticeScale;
  uvec3 q = uvec3(clamp(f, vec3(0.0), vec3(${LATTICE_CELLS - 1}.0)));
  node = 0;
  depth = 0;
  if (d0 >= ${GRID_DEPTH}) {
    // Start below the top of the tree: the grid names the node holding p's depth-5 cell.
    uvec3 g = q >> uint(${LATTICE_BITS - GRID_DEPTH});
    uint e = texelFetch(uGrid, at(int(g.x + ${2 ** GRID_DEPTH}u * (g.y + ${2 ** GRID_DEPTH}u * g.z))), 0).r;
    if (e != 0u) {
      node = int(e & 0x7FFFFFFu) - 1;
      depth = int(e >> 27u);
    }
  }
  csize = uRootSize / float(1 << depth);
  cmin = uRootMin + vec3(q >> uint(${LATTICE_BITS} - depth)) * csize;
  a0 = -2147483647;
  for (int i = 0; i < ${LATTICE_BITS + 1}; i++) {
    uint info = texelFetch(uInfo, at(node), 0).r;
    if (depth == d0 || depth == d0 + 1) {
      // At the two levels blended: a leaf gives its sample, a parent (or a node on the
      // level-of-detail cut) its filtered one.
      uint kids = 0u;
      for (int o = 0; o < 8; o++) kids |= texelFetch(uNodes, at(node * 8 + o), 0).r;
      int here = (kids == 0u && (info & CUT) == 0u) ? pick(node, n) : filtered(node, n);
      if (depth == d0) a0 = here;
      if (depth == d0 + 1 || kids == 0u) {
        a1 = here;
        if (a0 == -2147483647) a0 = a1;
        return;
      }
    }
    uvec3 o = (q >> uint(${LATTICE_BITS} - 1 - depth)) & 1u;
    uint child = texelFetch(uNodes, at(node * 8 + int(o.x | (o.y << 1) | (o.z << 2))), 0).r;
    if (child == 0u) {
      // A leaf, or a missing child: the node's own sample stands for everything below
      // (off the surface below a parent with all its children, or on the cut: the filtered).
      a1 = (info & (ALL_CHILDREN | CUT)) != 0u ? filtered(node, n) : pick(node, n);
      if (a0 == -2147483647) a0 = a1;
      return;
    }
    node = int(child) - 1;
    csize *= 0.5;
    cmin += vec3(o) * csize;
    depth += 1;
  }
  a1 = filtered(node, n);
  if (a0 == -2147483647) a0 = a1;
}

vec4 value(int a0, int a1, float t, int ch) {
  return mix(fetchValue(a0, ch), fetchValue(a1, ch), t);
}

vec3 hash3(int i) {
  uint x = uint(i) * 747796405u + 2891336453u;
  x = ((x >> ((x >> 28u) + 4u)) ^ x) * 277803737u;
  x = (x >> 22u) ^ x;
  return vec3(float(x & 255u), float((x >> 8u) & 255u), float((x >> 16u) & 255u)) / 255.0;
}

void main() {
  vec3 n = normalize(vRefNormal);
  vec3 vn = normalize(vViewNormal);
  if (!gl_FrontFacing) { n = -n; vn = -vn; }
  // The pixel's footprint in model units.
  float px = max(length(dFdx(vRef)), length(dFdy(vRef)));
  float width = uFootprint > 0.0 ? uFootprint : (uFilter == 1 ? px : 0.0);
  int a0; int a1; float t; int node; int depth; vec3 cmin; float csize;
  lookup(vRef, n, width, a0, a1, t, node, depth, cmin, csize);

  vec3 v = normalize(-vViewPos);
  vec3 col;
  if (uMode == 1) {
    vec4 c = value(a0, a1, t, uChannel);
    col = uScalar == 1 ? vec3(c.r) : c.rgb;
  } else if (uMode == 2) {
    float diff = max(dot(vn, v), 0.0);
    vec3 f = (vRef - cmin) / csize;
    vec3 e = min(f, 1.0 - f) * csize;
    vec3 w = fwidth(vRef) * 1.2;
    float edge = (e.x < w.x || e.y < w.y || e.z < w.z) ? 1.0 : 0.0;
    vec3 tint = 0.45 + 0.55 * hash3(node);
    col = mix(tint * (0.25 + 0.75 * diff), vec3(0.05), edge * 0.85);
  } else {
    // Every channel combined: base colour, roughness, metallic, height (bump).
    vec3 base = uBase >= 0 ? value(a0, a1, t, uBase).rgb : vec3(0.8);
    float rough = uRough >= 0 ? clamp(value(a0, a1, t, uRough).r, 0.03, 1.0) : 0.55;
    float metal = uMetal >= 0 ? clamp(value(a0, a1, t, uMetal).r, 0.0, 1.0) : 0.0;
    if (uHeight >= 0) {
      float h = value(a0, a1, t, uHeight).r;
      vec3 dpx = dFdx(vViewPos);
      vec3 dpy = dFdy(vViewPos);
      vec3 g = dFdx(h) * cross(dpy, vn) + dFdy(h) * cross(vn, dpx);
      float det = dot(dpx, cross(dpy, vn));
      if (abs(det) > 1e-12) vn = normalize(vn - 0.6 * g / det * length(dpx));
    }
    float diff = max(dot(vn, v), 0.0);
    vec3 hv = normalize(v + vec3(0.3, 0.5, 0.0));
    float shin = 2.0 / (rough * rough * rough * rough) + 2.0;
    float spec = pow(max(dot(vn, normalize(hv)), 0.0), min(shin, 512.0)) * (1.0 - rough) * 0.6;
    vec3 specCol = mix(vec3(0.2), base, metal);
    col = base * (1.0 - metal * 0.8) * (0.25 + 0.75 * diff) + specCol * spec;
  }
  if (uCursorRadius > 0.0) {
    // The brush on the surface: its radius, and its hardness inside.
    float d = length(vRef - uCursor);
    float w = max(px * 1.5, uCursorRadius * 0.015);
    float ring = 1.0 - smoothstep(0.0, w, abs(d - uCursorRadius));
    float inner = uCursorHardness < 0.999 ? 1.0 - smoothstep(0.0, w * 0.7, abs(d - uCursorRadius * uCursorHardness)) : 0.0;
    col = mix(col, vec3(1.0), ring * 0.9);
    col = mix(col, vec3(0.1, 0.1, 0.1), inner * 0.6);
  }
  outColor = vec4(col, 1.0);
}
`;
