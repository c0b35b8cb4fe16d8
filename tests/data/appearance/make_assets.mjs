// Writes the synthetic assets of the appearance tests (issue 16) as GLB files with embedded PNG
// textures, each aimed at one part of the bake: a checkerboard on a UV sphere (texture lookup
// across a UV seam and at the poles), a cube of two primitives with two materials (the merge into
// one mesh and one material), a vertex-coloured sphere (COLOR_0), a plane whose texture is moved by
// KHR_texture_transform, and a plane whose only detail is a normal map (bumps).
// Everything is computed here (no randomness, no external files), so re-running gives the same
// meshes and pixels.   node tests/data/appearance/make_assets.mjs [OUTDIR]   (default: this folder)
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { GlbBuilder } from '../../js/lib/glb.mjs';
import { encodePng } from '../../js/lib/png.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const outDir = path.resolve(process.argv[2] || here);
const GENERATOR = 'pdemesh tests/data/appearance/make_assets.mjs';
const MATTE = { metallicFactor: 0, roughnessFactor: 0.6 };

// ---- textures -----------------------------------------------------------------------------------

function image(size, channels, pixel) {
  const px = new Uint8Array(size * size * channels);
  for (let y = 0; y < size; y++) {
    for (let x = 0; x < size; x++) px.set(pixel(x, y), (y * size + x) * channels);
  }
  return encodePng(size, size, channels, px);
}

function checkerboard(size, cells) {
  const a = [235, 130, 30], b = [25, 55, 150];
  return image(size, 3, (x, y) => ((Math.floor(x * cells / size) + Math.floor(y * cells / size)) % 2 ? a : b));
}

// Not symmetric under flips or quarter turns, so a wrong offset, rotation or scale shows.
function transformTarget(size) {
  return image(size, 3, (x, y) => {
    const u = x / size, v = y / size;
    if (x % 16 === 0 || y % 16 === 0) return [20, 20, 20];
    if (u > 0.6 && v < 0.3) return [240, 240, 60];
    return [Math.round(40 + 200 * u), Math.round(40 + 200 * (1 - v)), 110];
  });
}

// A tangent-space normal map of round bumps on a grid, from the gradient of a height field.
// glTF's convention: +X right, +Y up in the image (rows go down), +Z out of the surface.
function bumpNormals(size, cells, strength) {
  const height = (x, y) => {
    const cx = ((x * cells / size) % 1) - 0.5, cy = ((y * cells / size) % 1) - 0.5;
    const r2 = (cx * cx + cy * cy) / 0.16;
    return r2 < 1 ? Math.pow(1 - r2, 2) : 0;
  };
  return image(size, 3, (x, y) => {
    const dx = (height(x + 0.5, y) - height(x - 0.5, y)) * strength;
    const dyUp = (height(x, y - 0.5) - height(x, y + 0.5)) * strength;
    const n = [-dx, -dyUp, 1];
    const len = Math.hypot(...n);
    return n.map((c) => Math.round((c / len * 0.5 + 0.5) * 255));
  });
}

// ---- geometry -----------------------------------------------------------------------------------

// Latitude-longitude sphere; the seam column is duplicated (u = 0 and u = 1), and each pole is a
// ring of vertices with their own u, as modelling tools write it.
function uvSphere(segments, rings, radius) {
  const pos = [], nrm = [], uv = [], idx = [];
  for (let r = 0; r <= rings; r++) {
    const theta = Math.PI * r / rings;
    for (let s = 0; s <= segments; s++) {
      const phi = 2 * Math.PI * s / segments;
      const n = [Math.sin(theta) * Math.cos(phi), Math.cos(theta), -Math.sin(theta) * Math.sin(phi)];
      nrm.push(...n);
      pos.push(...n.map((c) => c * radius));
      uv.push(s / segments, r / rings);
    }
  }
  const at = (r, s) => r * (segments + 1) + s;
  for (let r = 0; r < rings; r++) {
    for (let s = 0; s < segments; s++) {
      if (r > 0) idx.push(at(r, s), at(r + 1, s), at(r, s + 1));
      if (r < rings - 1) idx.push(at(r, s + 1), at(r + 1, s), at(r + 1, s + 1));
    }
  }
  return { pos, nrm, uv, idx };
}

function icosphere(subdivisions, radius) {
  const t = (1 + Math.sqrt(5)) / 2;
  let verts = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
               [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]];
  let faces = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
               [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
               [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]];
  const unit = (v) => { const l = Math.hypot(...v); return v.map((c) => c / l); };
  verts = verts.map(unit);
  for (let k = 0; k < subdivisions; k++) {
    const mid = new Map();
    const midpoint = (a, b) => {
      const key = a < b ? `${a},${b}` : `${b},${a}`;
      if (!mid.has(key)) {
        verts.push(unit(verts[a].map((c, i) => c + verts[b][i])));
        mid.set(key, verts.length - 1);
      }
      return mid.get(key);
    };
    faces = faces.flatMap(([a, b, c]) => {
      const ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      return [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]];
    });
  }
  return { pos: verts.flatMap((v) => v.map((c) => c * radius)), nrm: verts.flat(), idx: faces.flat() };
}

// A square in the z = 0 plane facing +z, n x n quads; the image stands upright seen from +z.
function gridPlane(n, size) {
  const pos = [], nrm = [], uv = [], idx = [];
  for (let j = 0; j <= n; j++) {
    for (let i = 0; i <= n; i++) {
      pos.push((i / n - 0.5) * size, (0.5 - j / n) * size, 0);
      nrm.push(0, 0, 1);
      uv.push(i / n, j / n);
    }
  }
  for (let j = 0; j < n; j++) {
    for (let i = 0; i < n; i++) {
      const a = j * (n + 1) + i;
      idx.push(a, a + n + 1, a + 1, a + 1, a + n + 1, a + n + 2);
    }
  }
  return { pos, nrm, uv, idx };
}

// Cube faces as n x n grids; `faces` picks which of the six (+x, -x, +y, -y, +z, -z).
function cubeFaces(faces, n, size) {
  const axes = [[[0, 0, 1], [0, 1, 0], [1, 0, 0]], [[0, 0, -1], [0, 1, 0], [-1, 0, 0]],
                [[1, 0, 0], [0, 0, 1], [0, 1, 0]], [[1, 0, 0], [0, 0, -1], [0, -1, 0]],
                [[-1, 0, 0], [0, 1, 0], [0, 0, 1]], [[1, 0, 0], [0, 1, 0], [0, 0, -1]]];
  const pos = [], nrm = [], idx = [];
  for (const f of faces) {
    const [u, v, w] = axes[f];
    const base = pos.length / 3;
    for (let j = 0; j <= n; j++) {
      for (let i = 0; i <= n; i++) {
        const a = (i / n - 0.5) * size, b = (j / n - 0.5) * size;
        pos.push(...[0, 1, 2].map((k) => u[k] * a + v[k] * b + w[k] * size / 2));
        nrm.push(...w);
      }
    }
    for (let j = 0; j < n; j++) {
      for (let i = 0; i < n; i++) {
        const a = base + j * (n + 1) + i;
        idx.push(a, a + n + 1, a + 1, a + 1, a + n + 1, a + n + 2);
      }
    }
  }
  return { pos, nrm, idx };
}

function primitive(b, g, extra = {}) {
  const attributes = { POSITION: b.accessor(new Float32Array(g.pos), 'VEC3', { minMax: true }),
                       NORMAL: b.accessor(new Float32Array(g.nrm), 'VEC3') };
  if (g.uv) attributes.TEXCOORD_0 = b.accessor(new Float32Array(g.uv), 'VEC2');
  if (g.tangent) attributes.TANGENT = b.accessor(new Float32Array(g.tangent), 'VEC4');
  if (g.color) attributes.COLOR_0 = b.accessor(new Float32Array(g.color), 'VEC3');
  const indices = b.accessor(new Uint16Array(g.idx), 'SCALAR', { indices: true });
  return { attributes, indices, ...extra };
}

// ---- the assets ---------------------------------------------------------------------------------

const assets = {
  'checker_sphere.glb': () => {
    const b = new GlbBuilder(GENERATOR);
    const tex = b.texture(b.image(checkerboard(128, 8)));
    const mat = b.material({ name: 'checker', pbrMetallicRoughness: { baseColorTexture: { index: tex }, ...MATTE } });
    b.mesh('checker_sphere', [primitive(b, uvSphere(48, 24, 1), { material: mat })]);
    return b;
  },
  'two_material_cube.glb': () => {
    const b = new GlbBuilder(GENERATOR);
    const red = b.material({ name: 'red', pbrMetallicRoughness: { baseColorFactor: [0.8, 0.08, 0.05, 1], ...MATTE } });
    const blue = b.material({ name: 'blue', pbrMetallicRoughness: { baseColorFactor: [0.05, 0.2, 0.8, 1], ...MATTE } });
    b.mesh('two_material_cube', [primitive(b, cubeFaces([0, 2, 4], 4, 1), { material: red }),
                                 primitive(b, cubeFaces([1, 3, 5], 4, 1), { material: blue })]);
    return b;
  },
  'vertex_color_sphere.glb': () => {
    const b = new GlbBuilder(GENERATOR);
    const g = icosphere(3, 1);
    g.color = [];
    for (let i = 0; i < g.pos.length; i += 3) {
      const [x, y, z] = g.pos.slice(i, i + 3);
      g.color.push(0.5 + 0.5 * Math.sin(3 * x), 0.5 + 0.5 * Math.sin(3 * y + 1), 0.5 + 0.5 * Math.cos(3 * z));
    }
    const mat = b.material({ name: 'vertex_colours', pbrMetallicRoughness: { ...MATTE } });
    b.mesh('vertex_color_sphere', [primitive(b, g, { material: mat })]);
    return b;
  },
  'texture_transform_plane.glb': () => {
    const b = new GlbBuilder(GENERATOR);
    b.useExtension('KHR_texture_transform');
    const tex = b.texture(b.image(transformTarget(64)));
    const transform = { offset: [0.15, -0.2], rotation: 0.4, scale: [1.5, 1.25] };
    const mat = b.material({
      name: 'transformed', doubleSided: true,
      pbrMetallicRoughness: { baseColorTexture: { index: tex, extensions: { KHR_texture_transform: transform } },
                              ...MATTE },
    });
    b.mesh('texture_transform_plane', [primitive(b, gridPlane(8, 1), { material: mat })]);
    return b;
  },
  'normal_map_plane.glb': () => {
    const b = new GlbBuilder(GENERATOR);
    const tex = b.texture(b.image(bumpNormals(128, 4, 40)));
    const mat = b.material({
      name: 'bumps', doubleSided: true, normalTexture: { index: tex, scale: 1 },
      pbrMetallicRoughness: { baseColorFactor: [0.75, 0.75, 0.7, 1], ...MATTE },
    });
    // Stored tangents (+u along +x; w = 1 makes the bitangent +y, the image's up): a renderer has
    // nothing to generate, so the original's look does not depend on its MikkTSpace.
    const g = gridPlane(8, 1);
    g.tangent = g.nrm.flatMap((_, i) => (i % 3 === 0 ? [1, 0, 0, 1] : []));
    b.mesh('normal_map_plane', [primitive(b, g, { material: mat })]);
    return b;
  },
};

fs.mkdirSync(outDir, { recursive: true });
for (const [name, make] of Object.entries(assets)) {
  const bytes = make().toGlb();
  fs.writeFileSync(path.join(outDir, name), bytes);
  console.log(`${name}: ${bytes.length} bytes`);
}
