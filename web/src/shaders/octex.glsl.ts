// Per-pixel octex lookup: walk the node pool from the root with the interpolated reference
// position, then pick the sample whose normal tag faces the surface normal (paper section 5).
// Layout: crates/octex-studio/src/gpu.rs.

export const POOL_WIDTH = 2048;
/// Levels of the core's lattice (`octex::tree::LATTICE_BITS`): depths 0..=20.
export const LATTICE_BITS = 21;
/// Lattice points per root edge, 2^LATTICE_BITS.
export const LATTICE_CELLS = 2 ** LATTICE_BITS;
/// Depth of the cells the grid texture indexes (crates/octex-studio/src/gpu.rs GRID_DEPTH).
export const GRID_DEPTH = 5;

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
uniform usampler2D uGrid;      // (slot + 1) | depth << 27 of the node holding each depth-5 cell
uniform sampler2D uSamples;
uniform vec3 uRootMin;
uniform float uRootSize;
uniform float uLatticeScale;  // 2^21 / root size, in f32 as the core computes it
uniform int uStride;          // texels per sample: 1 + channels
uniform int uSamplesPerNode;
uniform int uChannel;         // channel shown (mode 1) or shaded (mode 0)
uniform int uScalar;          // the shown channel is a scalar
uniform int uMode;            // 0 shaded, 1 channel alone, 2 cells
uniform float uCosThreshold;

varying vec3 vRef;
varying vec3 vRefNormal;
varying vec3 vViewPos;
varying vec3 vViewNormal;
layout(location = 0) out highp vec4 outColor;

const int W = ${POOL_WIDTH};

ivec2 at(int i) { return ivec2(i % W, i / W); }

// Walks to the deepest node holding p; returns its slot, depth and cell. Descends by the bits
// of p's lattice coordinates, the same arithmetic as the core's RootCube::lattice, so the page
// and \`octex sample\` pick the same cell for a point even on a cell face.
int walk(vec3 p, out int depth, out vec3 cmin, out float csize) {
  vec3 f = (p - uRootMin) * uLatticeScale;
  uvec3 q = uvec3(clamp(f, vec3(0.0), vec3(${LATTICE_CELLS - 1}.0)));
  // Start below the top of the tree: the grid names the node holding p's depth-5 cell.
  uvec3 g = q >> uint(${LATTICE_BITS - GRID_DEPTH});
  uint e = texelFetch(uGrid, at(int(g.x + ${2 ** GRID_DEPTH}u * (g.y + ${2 ** GRID_DEPTH}u * g.z))), 0).r;
  int node = 0;
  depth = 0;
  if (e != 0u) {
    node = int(e & 0x7FFFFFFu) - 1;
    depth = int(e >> 27u);
  }
  csize = uRootSize / float(1 << depth);
  cmin = uRootMin + vec3(q >> uint(${LATTICE_BITS} - depth)) * csize;
  for (int d = depth; d < ${LATTICE_BITS} - 1; d++) {
    uvec3 o = (q >> uint(${LATTICE_BITS} - 1 - d)) & 1u;
    int oct = int(o.x | (o.y << 1) | (o.z << 2));
    uint child = texelFetch(uNodes, at(node * 8 + oct), 0).r;
    if (child == 0u) break;
    node = int(child) - 1;
    csize *= 0.5;
    cmin += vec3(o) * csize;
    depth = d + 1;
  }
  return node;
}

vec4 lookup(int node, vec3 n, int ch) {
  int base = node * uSamplesPerNode * uStride;
  float best = -1e9;
  vec4 v = vec4(1.0, 0.0, 1.0, 1.0);
  for (int k = 0; k < 4; k++) {
    if (k >= uSamplesPerNode) break;
    int i = base + k * uStride;
    vec4 h = texelFetch(uSamples, at(i), 0);
    if (h.w < 0.5) continue;
    float score;
    if (h.w < 1.5) {
      score = 1.0;                       // untagged: fits any normal
    } else {
      float c = dot(normalize(h.xyz), n);
      score = c >= uCosThreshold ? 2.0 + c : c;
    }
    if (score > best) {
      best = score;
      v = texelFetch(uSamples, at(i + 1 + ch), 0);
    }
  }
  return v;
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
  int depth; vec3 cmin; float csize;
  int node = walk(vRef, depth, cmin, csize);
  vec4 value = lookup(node, n, uChannel);
  vec3 base = uScalar == 1 ? vec3(value.r) : value.rgb;

  vec3 v = normalize(-vViewPos);
  float diff = max(dot(vn, v), 0.0);
  vec3 hv = normalize(v + vec3(0.3, 0.5, 0.0));
  float spec = pow(max(dot(vn, hv), 0.0), 48.0);
  float light = 0.25 + 0.75 * diff;

  vec3 col;
  if (uMode == 1) {
    col = base;
  } else if (uMode == 2) {
    vec3 f = (vRef - cmin) / csize;
    vec3 e = min(f, 1.0 - f) * csize;
    vec3 w = fwidth(vRef) * 1.2;
    float edge = (e.x < w.x || e.y < w.y || e.z < w.z) ? 1.0 : 0.0;
    vec3 tint = 0.45 + 0.55 * hash3(node);
    col = mix(tint * light, vec3(0.05), edge * 0.85);
  } else {
    col = base * light + vec3(0.12) * spec;
  }
  outColor = vec4(col, 1.0);
}
`;
