// pdemesh progressive viewer: shows a job's levels coarse to fine as the service produces them
// (SSE `level_ready`, or the manifest of a finished job), or uploads a model and then does so.
// Endpoints and JSON shapes are those of server/http_api.cpp and proto/wire.cpp.
//
// Textured levels (issue 16) are drawn with their own material; the texture files they name by
// relative URI (beside the level, /v1/jobs/<id>/levels/texture_*.png|jpg) are fetched once for all
// levels (THREE.Cache). The "original" toggle draws the job's upload (/v1/jobs/<id>/input) in place
// of the level, from the same camera.
//
// Signals for tests and scripts: window.pdemeshViewer (state, levelsShown, error, ...), and on
// <body> data-state, data-level-drawn (the level last drawn), data-levels-shown ("0,1,2"),
// data-complete (every level of a finished job drawn), data-wireframe and data-original
// (hidden | loading | shown | error).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { DRACOLoader } from 'three/addons/loaders/DRACOLoader.js';
import { OBJLoader } from 'three/addons/loaders/OBJLoader.js';
import { PLYLoader } from 'three/addons/loaders/PLYLoader.js';
import { STLLoader } from 'three/addons/loaders/STLLoader.js';
import { mergeGeometries } from 'three/addons/utils/BufferGeometryUtils.js';
import { specTextureTransforms } from './texture_transform.js';
import { StreamDecoder } from './stream_decoder.js';

const DRACO_DECODER_PATH = '/viewer/vendor/three/examples/jsm/libs/draco/gltf/';
const BACKGROUND = 0xe9ecf1;
const MESH_COLOR = 0xb9c4d6;
const OLD_EDGE_COLOR = 0x1d2f5e;  // halves of the coarser level's edges
const NEW_EDGE_COLOR = 0xe0792a;  // edges created by the 1-to-4 split
// A coarse vertex reappears in the next level at the same point up to Draco's position
// quantization (16 bits per axis of each file's own bounding box: <= 1.5e-5 of the extent apart
// after both roundings). The first tolerance has ~3x margin; the second covers coarser
// quantization settings. The match is accepted only when it finds every coarse vertex exactly once.
const MATCH_TOLERANCES = [5e-5, 4e-4];  // fractions of the largest bounding-box extent
// Polling interval when the event stream is unavailable (proxies that buffer SSE, reconnect loops).
const POLL_MS = 1000;
// `?stream`: a finished job's levels come from its progressive stream (/stream, issue 21), one
// download refining the mesh level by level as the bytes arrive, instead of one GLB per level.
const USE_STREAM = new URLSearchParams(location.search).has('stream');

const $ = (id) => document.getElementById(id);
const body = document.body;

const signals = {
  state: 'loading',      // upload | uploading | waiting | loading-level | ready | error
  job: null,             // job id
  status: null,          // the job's status as last seen
  progress: 0,           // the job's progress, 0..100
  levelsShown: [],       // first drawing of each level: {level, vertices, triangles, bytes, decodeMs}
  levelDrawn: null,      // level on screen
  complete: false,       // the job succeeded and all its levels were drawn
  wireframe: false,
  wireframeClasses: {},  // level -> 'split' (1-to-4 classes found) | 'plain'
  levelSources: {},      // level -> how the page learned of it: 'event' | 'manifest' | 'poll'
  bytesDownloaded: 0,     // level files plus texture files, as fetched from the network
  textureFetches: {},     // texture file -> network fetches (1 each: shared by the levels)
  original: null,         // {state, format, bytes, triangles, error} once the toggle was used
  error: null,           // {title, message, code}
};
window.pdemeshViewer = signals;

function setState(state) {
  signals.state = state;
  body.dataset.state = state;
}

// ---- rendering -------------------------------------------------------------------------------

const canvas = $('canvas');
// Without WebGL the page still says so (at start-up, below) instead of failing silently.
let renderer = null;
let webglError = null;
try {
  renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
} catch (err) {
  webglError = err;
}
const scene = new THREE.Scene();
scene.background = new THREE.Color(BACKGROUND);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
camera.position.set(0, 0, 3);
scene.add(camera);
scene.add(new THREE.HemisphereLight(0xffffff, 0x5a6070, 1.6));
const headLight = new THREE.DirectionalLight(0xffffff, 1.8);
headLight.position.set(0.5, 0.8, 1);
camera.add(headLight);
const controls = new OrbitControls(camera, canvas);
controls.addEventListener('change', requestRender);
// For tests: where the camera is (the original and the levels are drawn from the same one).
window.pdemeshViewerCamera = () => ({ position: camera.position.toArray(), target: controls.target.toArray() });

const material = new THREE.MeshStandardMaterial({
  color: MESH_COLOR, roughness: 0.7, metalness: 0.0, side: THREE.DoubleSide,
  // Pushes the faces back so the wireframe lines on their edges win the depth test.
  polygonOffset: true, polygonOffsetFactor: 1, polygonOffsetUnits: 1,
});
const oldEdgeMaterial = new THREE.LineBasicMaterial({ color: OLD_EDGE_COLOR });
const newEdgeMaterial = new THREE.LineBasicMaterial({ color: NEW_EDGE_COLOR });
const mesh = new THREE.Mesh(new THREE.BufferGeometry(), material);
mesh.visible = false;
scene.add(mesh);
const oldLines = new THREE.LineSegments(new THREE.BufferGeometry(), oldEdgeMaterial);
const newLines = new THREE.LineSegments(new THREE.BufferGeometry(), newEdgeMaterial);
oldLines.visible = newLines.visible = false;
scene.add(oldLines, newLines);

let renderPending = false;
function requestRender() {
  if (renderPending) return;
  renderPending = true;
  requestAnimationFrame(() => {
    renderPending = false;
    if (renderer) renderer.render(scene, camera);
  });
}

function resize() {
  const w = canvas.clientWidth || 1;
  const h = canvas.clientHeight || 1;
  if (renderer) renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  requestRender();
}
new ResizeObserver(resize).observe($('view'));
resize();

let framed = false;
function frame(geometry) {
  geometry.computeBoundingSphere();
  const { center, radius } = geometry.boundingSphere;
  const r = radius > 0 ? radius : 1;
  const dir = new THREE.Vector3(0.55, 0.45, 1).normalize();
  camera.position.copy(center).addScaledVector(dir, r * 2.8);
  camera.near = r / 100;
  camera.far = r * 100;
  camera.updateProjectionMatrix();
  controls.target.copy(center);
  controls.update();
  framed = true;
}

// ---- levels ----------------------------------------------------------------------------------

const dracoLoader = new DRACOLoader();
dracoLoader.setDecoderPath(DRACO_DECODER_PATH);
// Fetches and compiles the decoder now, so "decode time" measures decoding, not the start-up.
dracoLoader.preload();
// Texture images by URL, across levels: every level names the same files, so each is fetched and
// decoded once (the image bitmaps are shared; each level's material gets its own GPU texture).
THREE.Cache.enabled = true;
const loadingManager = new THREE.LoadingManager();
loadingManager.setURLModifier((url) => {
  const m = /\/levels\/(texture_[a-z0-9_]+\.(?:png|jpg))$/.exec(url);
  if (m && THREE.Cache.get(url) === undefined) signals.textureFetches[m[1]] = (signals.textureFetches[m[1]] || 0) + 1;
  return url;
});
const gltfLoader = new GLTFLoader(loadingManager);
gltfLoader.setDRACOLoader(dracoLoader);

// level -> {level, url, bytes, decodeMs, geometry, edges: {old, fresh} | null}. Geometries stay in
// memory (CPU side) so the slider can step back; only the level on screen holds GPU buffers.
const levels = new Map();
const requested = new Set();
let manifest = null;        // the public manifest once the job is complete
let finalLevelCount = null; // levels 0..L of a succeeded job: L + 1
let followFinest = true;    // the slider follows new levels until the user moves it
let loadChain = Promise.resolve();

// The level's mesh as one geometry, and its material when the file carries a texture or vertex
// colours (then the UVs, tangents and colours stay); a plain level gets the viewer's own material.
function extractGeometry(gltf) {
  const parts = [];
  let levelMaterial = null;
  gltf.scene.updateMatrixWorld(true);
  gltf.scene.traverse((o) => {
    if (!o.isMesh) return;
    const g = o.geometry.clone();
    g.applyMatrix4(o.matrixWorld);
    const m = Array.isArray(o.material) ? null : o.material;
    const textured = parts.length === 0 && m && (m.map || m.normalMap || m.roughnessMap || m.metalnessMap ||
                                                m.aoMap || m.emissiveMap || (m.vertexColors && g.attributes.color));
    for (const name of Object.keys(g.attributes)) {
      const keep = name === 'position' || name === 'normal' || (textured && ['uv', 'tangent', 'color'].includes(name));
      if (!keep) g.deleteAttribute(name);
    }
    parts.push(g);
    o.geometry.dispose();
    if (textured) {
      levelMaterial = m;
    } else {
      for (const x of Array.isArray(o.material) ? o.material : [o.material]) x.dispose();
    }
  });
  if (parts.length === 0) throw new Error('the level file contains no triangle mesh');
  if (parts.length > 1 && levelMaterial) {
    levelMaterial.dispose();  // several parts: drawn plain, as before textures
    levelMaterial = null;
    for (const g of parts) for (const name of ['uv', 'tangent', 'color']) g.deleteAttribute(name);
  }
  const g = parts.length === 1 ? parts[0] : mergeGeometries(parts);
  if (!g) throw new Error('the level file has meshes that cannot be combined');
  if (!g.index) {
    const n = g.attributes.position.count;
    const idx = new Uint32Array(n);
    for (let i = 0; i < n; ++i) idx[i] = i;
    g.setIndex(new THREE.BufferAttribute(idx, 1));
  }
  if (!g.attributes.normal) g.computeVertexNormals();
  if (levelMaterial) {
    // Like the viewer's own material: the wireframe's lines win the depth test on the faces.
    levelMaterial.polygonOffset = true;
    levelMaterial.polygonOffsetFactor = 1;
    levelMaterial.polygonOffsetUnits = 1;
  }
  return { geometry: g, material: levelMaterial };
}

// The level's connectivity for the wireframe and the vertex match: a textured level's vertices are
// split where the level crosses atlas charts, the copies with the level vertex's very position and
// normal (only UV and tangent differ), so they are welded back by both (the manifest counts the
// level's own vertices). Position alone would also weld distinct vertices that Draco's quantization
// put on one grid point.
// (Exact: BufferGeometryUtils.mergeVertices hashes through int32, where a tolerance this small
// wraps around.)
function topologyOf(geometry, textured) {
  if (!textured) return geometry;
  const p = geometry.attributes.position;
  const n = geometry.attributes.normal;
  const ids = new Map();
  const remap = new Uint32Array(p.count);
  const positions = [];
  for (let i = 0; i < p.count; ++i) {
    const key = `${p.getX(i)},${p.getY(i)},${p.getZ(i)},${n.getX(i)},${n.getY(i)},${n.getZ(i)}`;
    let v = ids.get(key);
    if (v === undefined) {
      v = ids.size;
      ids.set(key, v);
      positions.push(p.getX(i), p.getY(i), p.getZ(i));
    }
    remap[i] = v;
  }
  const index = geometry.index.array;
  const welded = new Uint32Array(index.length);
  for (let t = 0; t < index.length; ++t) welded[t] = remap[index[t]];
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(positions, 3));
  g.setIndex(new THREE.BufferAttribute(welded, 1));
  return g;
}

// Which vertices of `fine` already existed in `coarse` (levels nest: level k-1's vertices are the
// even grid points of level k). Returns a Uint8Array (1 = old) or null when the positions do not
// match one to one.
function matchOldVertices(fine, coarse) {
  const fp = fine.attributes.position.array;
  const cp = coarse.attributes.position.array;
  const nf = fp.length / 3;
  const nc = cp.length / 3;
  fine.computeBoundingBox();
  const box = fine.boundingBox;
  const extent = Math.max(box.max.x - box.min.x, box.max.y - box.min.y, box.max.z - box.min.z) || 1;
  for (const rel of MATCH_TOLERANCES) {
    const tol = rel * extent;
    const cell = 2 * tol;
    const nx = Math.ceil((box.max.x - box.min.x + 4 * cell) / cell) + 2;
    const ny = Math.ceil((box.max.y - box.min.y + 4 * cell) / cell) + 2;
    const nz = Math.ceil((box.max.z - box.min.z + 4 * cell) / cell) + 2;
    if (nx * ny * nz > Number.MAX_SAFE_INTEGER) continue;
    const ox = box.min.x - 2 * cell, oy = box.min.y - 2 * cell, oz = box.min.z - 2 * cell;
    // Each coarse vertex goes into the 2x2x2 cells nearest to it: any point within `tol` of it
    // falls into one of them, so a fine vertex looks up its own cell only.
    const head = new Map();
    const next = new Int32Array(nc * 8).fill(-1);
    const owner = new Int32Array(nc * 8);
    let slot = 0;
    for (let i = 0; i < nc; ++i) {
      const c = [(cp[3 * i] - ox) / cell, (cp[3 * i + 1] - oy) / cell, (cp[3 * i + 2] - oz) / cell];
      const lo = c.map((v) => Math.floor(v));
      const step = c.map((v, a) => (v - lo[a] < 0.5 ? -1 : 1));
      for (let m = 0; m < 8; ++m) {
        const ix = lo[0] + (m & 1 ? step[0] : 0);
        const iy = lo[1] + (m & 2 ? step[1] : 0);
        const iz = lo[2] + (m & 4 ? step[2] : 0);
        if (ix < 0 || iy < 0 || iz < 0) continue;
        const key = ix + nx * (iy + ny * iz);
        owner[slot] = i;
        next[slot] = head.has(key) ? head.get(key) : -1;
        head.set(key, slot);
        ++slot;
      }
    }
    const isOld = new Uint8Array(nf);
    const taken = new Uint8Array(nc);
    let matched = 0;
    let ambiguous = false;
    for (let j = 0; j < nf && !ambiguous; ++j) {
      const x = fp[3 * j], y = fp[3 * j + 1], z = fp[3 * j + 2];
      const key = Math.floor((x - ox) / cell) + nx * (Math.floor((y - oy) / cell) + ny * Math.floor((z - oz) / cell));
      let s = head.has(key) ? head.get(key) : -1;
      let best = -1;
      let bestD = tol * tol;
      for (; s >= 0; s = next[s]) {
        const i = owner[s];
        const dx = cp[3 * i] - x, dy = cp[3 * i + 1] - y, dz = cp[3 * i + 2] - z;
        const d = dx * dx + dy * dy + dz * dz;
        if (d <= bestD) { bestD = d; best = i; }
      }
      if (best < 0) continue;
      if (taken[best]) { ambiguous = true; break; }
      taken[best] = 1;
      isOld[j] = 1;
      ++matched;
    }
    if (!ambiguous && matched === nc) return isOld;
  }
  return null;
}

// Edge index lists for the wireframe: with the coarser level known, the halves of its edges (one
// old end) and the edges the 1-to-4 split added (two new ends); otherwise all edges as "old".
// A triangle's directed edge (a, b) is drawn when a < b: an interior edge runs both ways in its two
// triangles, so it is drawn once. A directed edge with a > b is drawn too when nothing runs it the
// other way (a boundary edge); that lookup is skipped on huge levels, which then lose boundary
// edges running "downhill" rather than the page its memory.
const BOUNDARY_LOOKUP_MAX_VERTICES = 1 << 20;
function buildEdges(entry) {
  const g = entry.topology;
  const index = g.index.array;
  const nv = g.attributes.position.count;
  const coarse = levels.get(entry.level - 1);
  const isOld = entry.level > 0 && coarse ? matchOldVertices(g, coarse.topology) : null;
  signals.wireframeClasses[entry.level] = isOld ? 'split' : 'plain';
  let forward = null;
  if (nv <= BOUNDARY_LOOKUP_MAX_VERTICES) {
    forward = new Set();
    for (let t = 0; t < index.length; t += 3) {
      for (let e = 0; e < 3; ++e) {
        const a = index[t + e], b = index[t + (e + 1) % 3];
        if (a < b) forward.add(a * nv + b);
      }
    }
  }
  const old = [];
  const fresh = [];
  for (let t = 0; t < index.length; t += 3) {
    for (let e = 0; e < 3; ++e) {
      const a = index[t + e], b = index[t + (e + 1) % 3];
      if (a > b && (!forward || forward.has(b * nv + a))) continue;
      if (isOld && !isOld[a] && !isOld[b]) fresh.push(a, b);
      else old.push(a, b);
    }
  }
  const big = nv > 65535;
  const arr = (list) => (big ? new Uint32Array(list) : new Uint16Array(list));
  return { old: arr(old), fresh: arr(fresh) };
}

function setLineGeometry(lines, position, indices) {
  lines.geometry.dispose();
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', position);
  g.setIndex(new THREE.BufferAttribute(indices, 1));
  lines.geometry = g;
}

function updateWireframe() {
  const entry = levels.get(signals.levelDrawn);
  const on = signals.wireframe && !!entry;
  if (on) {
    if (!entry.edges) entry.edges = buildEdges(entry);
    setLineGeometry(oldLines, entry.topology.attributes.position, entry.edges.old);
    setLineGeometry(newLines, entry.topology.attributes.position, entry.edges.fresh);
  }
  oldLines.visible = on && !originalShown;
  newLines.visible = on && !originalShown && entry.edges.fresh.length > 0;
  $('legend').hidden = !(on && entry.edges.fresh.length > 0);
  body.dataset.wireframe = on ? 'on' : 'off';
  requestRender();
}

function show(level) {
  const entry = levels.get(level);
  if (!entry) return;
  if (signals.levelDrawn !== level) {
    // The previous level's GPU buffers go; its CPU arrays stay for the slider.
    mesh.geometry.dispose();
    oldLines.geometry.dispose();
    newLines.geometry.dispose();
    if (!framed) frame(entry.geometry);
    mesh.geometry = entry.geometry;
    // A textured level's own material; the previous level's stays with its entry (CPU side).
    mesh.material = entry.material || material;
    mesh.visible = !originalShown;
  }
  signals.levelDrawn = level;
  $('level-slider').value = String(level);
  $('level-out').textContent = String(level);
  updateWireframe();
  updateStats();
  if (renderer) renderer.render(scene, camera);
  // The frame is on screen after the next animation frame: only then is the level "drawn".
  requestAnimationFrame(() => {
    body.dataset.levelDrawn = String(level);
    if (!signals.levelsShown.some((s) => s.level === level)) {
      signals.levelsShown.push({
        level,
        vertices: entry.topology.attributes.position.count,
        triangles: entry.geometry.index.count / 3,
        bytes: entry.bytes,
        decodeMs: entry.decodeMs,
        textured: !!entry.material,
        maps: entry.material ? ['map', 'normalMap', 'roughnessMap', 'metalnessMap', 'aoMap', 'emissiveMap']
          .filter((k) => entry.material[k]) : [],
      });
      body.dataset.levelsShown = signals.levelsShown.map((s) => s.level).join(',');
    }
    checkComplete();
  });
}

// Ready: every level of the finished job is loaded. Complete: each was also drawn (a level the
// user skipped with the slider pinned low is drawn when they step to it).
function checkComplete() {
  if (finalLevelCount === null || signals.state === 'error') return;
  if (levels.size >= finalLevelCount && signals.state !== 'ready') setState('ready');
  if (!signals.complete && signals.levelsShown.length >= finalLevelCount) {
    signals.complete = true;
    body.dataset.complete = 'true';
  }
}

async function fetchLevel(info) {
  const t0 = performance.now();
  const res = await fetch(info.url);
  if (!res.ok) throw await problemError(res, `level ${info.level} could not be downloaded`);
  const buffer = await res.arrayBuffer();
  const downloadMs = performance.now() - t0;
  signals.bytesDownloaded += buffer.byteLength;
  const t1 = performance.now();
  // The job's format (the manifest's file name says it): glb, or obj / ply for tools.
  const file = info.file || '';
  let geometry;
  let levelMaterial = null;
  if (file.endsWith('.ply')) {
    geometry = new PLYLoader().parse(buffer);
    if (!geometry.attributes.normal) geometry.computeVertexNormals();
  } else if (file.endsWith('.obj')) {
    ({ geometry } = extractGeometry({ scene: new OBJLoader().parse(new TextDecoder().decode(buffer)) }));
  } else {
    // Relative image URIs resolve against the level's own URL, where the server keeps the textures.
    const base = THREE.LoaderUtils.extractUrlBase(new URL(info.url, location.href).href);
    ({ geometry, material: levelMaterial } = extractGeometry(await gltfLoader.parseAsync(buffer, base)));
    signals.bytesDownloaded += newTextureBytes();
  }
  const decodeMs = performance.now() - t1;
  return { level: info.level, url: info.url, bytes: buffer.byteLength, downloadMs, decodeMs, geometry,
           topology: topologyOf(geometry, !!levelMaterial), material: levelMaterial, edges: null };
}

// Bytes of the texture files fetched since the last call (resource timing: what came over the
// network, so a texture shared by the levels counts once).
const countedTextures = new Set();
if (performance.setResourceTimingBufferSize) performance.setResourceTimingBufferSize(5000);
function newTextureBytes() {
  let n = 0;
  for (const e of performance.getEntriesByType('resource')) {
    if (!/\/levels\/texture_[a-z0-9_]+\.(png|jpg)$/.test(e.name) || countedTextures.has(e)) continue;
    countedTextures.add(e);
    n += e.encodedBodySize || 0;
  }
  return n;
}

function requestLevel(info, source) {
  if (requested.has(info.level)) return;
  requested.add(info.level);
  signals.levelSources[info.level] = source;
  loadChain = loadChain.then(async () => {
    if (signals.state === 'error') return;
    if (signals.state !== 'ready') setState('loading-level');
    const entry = await fetchLevel(info);
    levels.set(entry.level, entry);
    const slider = $('level-slider');
    slider.max = String(Math.max(...levels.keys()));
    $('controls').hidden = false;
    $('stats').hidden = false;
    if (followFinest || signals.levelDrawn === null) show(entry.level);
    else updateStats();
    if (finalLevelCount === null && signals.state === 'loading-level') setState('waiting');
    checkComplete();
  }).catch((err) => fail('A level could not be shown', err));
}

// The stream read chunk by chunk: each level is drawn as soon as its section is in, on the same
// mesh (its geometry replaced by the finer one), before the rest has arrived.
function streamLevels(m) {
  for (const l of m.levels) {
    requested.add(l.level);
    signals.levelSources[l.level] = 'stream';
  }
  loadChain = loadChain.then(async () => {
    const res = await fetch(m.stream.url);
    if (!res.ok) throw await problemError(res, 'the stream could not be downloaded');
    const decoder = new StreamDecoder();
    const reader = res.body.getReader();
    for (;;) {
      const { done, value } = await reader.read();
      if (done) break;
      signals.bytesDownloaded += value.length;
      const t0 = performance.now();
      const ready = decoder.push(value);
      const decodeMs = (performance.now() - t0) / Math.max(1, ready.length);
      for (const l of ready) addStreamLevel(l, decoder.levelEnd[l.level], decodeMs);
    }
    if (!decoder.complete) throw new Error('the stream ended before its finest level');
  }).catch((err) => fail('The stream could not be shown', err));
}

function addStreamLevel(l, bytes, decodeMs) {
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(Float32Array.from(l.positions), 3));
  geometry.setIndex(new THREE.BufferAttribute(l.indices, 1));
  geometry.computeVertexNormals();
  levels.set(l.level, { level: l.level, url: manifest.stream.url, bytes, downloadMs: 0, decodeMs, geometry,
                        topology: geometry, material: null, edges: null });
  $('level-slider').max = String(Math.max(...levels.keys()));
  $('controls').hidden = false;
  $('stats').hidden = false;
  if (followFinest || signals.levelDrawn === null) show(l.level);
  else updateStats();
  checkComplete();
}

// ---- the original upload ----------------------------------------------------------------------

let jobDoc = null;           // the job document last read (input format, links)
let originalShown = false;
let originalObject = null;   // the upload as drawn, once loaded
let originalLoad = null;     // its loading promise

// OFF, which three.js has no loader for: a header ("OFF", "COFF", ... possibly with the counts on
// the same line), the counts, one vertex a line (colours after x y z ignored), one polygon a line
// (fan-triangulated); '#' starts a comment.
function parseOff(text) {
  const lines = text.split(/\r\n|\r|\n/).map((l) => l.replace(/#.*/, '').trim()).filter((l) => l.length);
  let counts = lines.shift() || '';
  if (/^[A-Z]*OFF/.test(counts)) counts = counts.replace(/^[A-Z]*OFF/, '').trim() || lines.shift() || '';
  const [nv, nf] = counts.split(/\s+/).map(Number);
  if (!(nv > 0) || !(nf > 0) || lines.length < nv + nf) throw new Error('the OFF file is incomplete');
  const positions = new Float32Array(nv * 3);
  for (let i = 0; i < nv; ++i) {
    const xyz = lines[i].split(/\s+/);
    for (let k = 0; k < 3; ++k) positions[3 * i + k] = Number(xyz[k]);
  }
  const index = [];
  for (let f = 0; f < nf; ++f) {
    const v = lines[nv + f].split(/\s+/).map(Number);
    for (let k = 2; k < v[0]; ++k) index.push(v[1], v[k], v[k + 1]);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  g.setIndex(index);
  return g;
}

function decodeDraco(buffer) {
  return new Promise((resolve, reject) => dracoLoader.parse(buffer, resolve, reject));
}

// The upload as the viewer can draw it: glTF with its own materials (primitives without one get
// the viewer's grey, not three.js's metallic default), other formats as a mesh (with vertex colours
// where the file has them).
async function loadOriginal() {
  const url = jobDoc?.links?.input || `/v1/jobs/${signals.job}/input`;
  const format = jobDoc?.input?.format || 'glb';
  const res = await fetch(url);
  if (!res.ok) throw await problemError(res, 'the original upload could not be downloaded');
  const buffer = await res.arrayBuffer();
  let object;
  if (format === 'glb' || format === 'gltf') {
    const base = THREE.LoaderUtils.extractUrlBase(new URL(url, location.href).href);
    const gltf = await gltfLoader.parseAsync(buffer, base);
    gltf.scene.traverse((o) => {
      if (o.isMesh && !Array.isArray(o.material) && !gltf.parser.associations.get(o.material)) o.material = material;
    });
    specTextureTransforms(gltf.scene);
    object = gltf.scene;
  } else {
    const text = () => new TextDecoder().decode(buffer);
    let geometry;
    if (format === 'ply') geometry = new PLYLoader().parse(buffer);
    else if (format === 'stl') geometry = new STLLoader().parse(buffer);
    else if (format === 'obj') ({ geometry } = extractGeometry({ scene: new OBJLoader().parse(text()) }));
    else if (format === 'drc') geometry = await decodeDraco(buffer);
    else if (format === 'off') geometry = parseOff(text());
    else throw new Error(`the viewer cannot draw ${format} files`);
    if (!geometry.attributes.normal) geometry.computeVertexNormals();
    const m = geometry.attributes.color
      ? new THREE.MeshStandardMaterial({ vertexColors: true, roughness: 0.7, metalness: 0, side: THREE.DoubleSide })
      : material;
    object = new THREE.Mesh(geometry, m);
  }
  let triangles = 0;
  object.updateMatrixWorld(true);
  object.traverse((o) => {
    if (!o.isMesh) return;
    const g = o.geometry;
    triangles += (g.index ? g.index.count : g.attributes.position.count) / 3;
  });
  return { object, format, bytes: buffer.byteLength, triangles };
}

function applyOriginal() {
  if (originalObject) originalObject.visible = originalShown;
  mesh.visible = !originalShown && signals.levelDrawn !== null;
  updateWireframe();
  const info = $('original-info');
  info.hidden = !originalShown || !signals.original;
  if (signals.original && signals.original.state !== 'error') {
    const o = signals.original;
    info.textContent = `original (${o.format}): ${o.triangles.toLocaleString('en')} triangles, ${formatBytes(o.bytes)}`;
  }
  if (renderer) renderer.render(scene, camera);
  // As for levels: shown once the frame is on screen.
  const state = originalShown ? 'shown' : 'hidden';
  requestAnimationFrame(() => {
    if ((originalShown ? 'shown' : 'hidden') !== state) return;
    if (signals.original && signals.original.state !== 'error') signals.original.state = state;
    body.dataset.original = state;
  });
}

async function toggleOriginal(on) {
  originalShown = on;
  if (on && !originalObject) {
    body.dataset.original = 'loading';
    try {
      const loaded = await (originalLoad ||= loadOriginal());
      if (!originalObject) {
        originalObject = loaded.object;
        scene.add(originalObject);
        signals.original = { state: 'loading', format: loaded.format, bytes: loaded.bytes, triangles: loaded.triangles };
      }
    } catch (err) {
      originalLoad = null;
      originalShown = false;
      $('original').checked = false;
      signals.original = { state: 'error', error: err.message };
      const info = $('original-info');
      info.textContent = `The original cannot be shown: ${err.message}`;
      info.hidden = false;
      body.dataset.original = 'error';
      return;
    }
  }
  applyOriginal();
}
$('original').addEventListener('change', (e) => toggleOriginal(e.target.checked));

// ---- panel -----------------------------------------------------------------------------------

function formatBytes(n) {
  if (n == null) return '–';
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} KiB`;
  return `${(n / 1024 / 1024).toFixed(2)} MiB`;
}

function figure(entry, key, unit) {
  if (!entry) return 'pending';
  const v = entry[key];
  if (v === undefined) return 'pending';
  if (v === null) return 'not measured';
  return unit === '%' ? `${v.toPrecision(3)} %` : v.toFixed(3);
}

function updateStats() {
  const level = signals.levelDrawn;
  const entry = levels.get(level);
  if (!entry) return;
  const m = manifest ? manifest.levels.find((l) => l.level === level) : null;
  $('s-level').textContent = String(level);
  $('s-vertices').textContent = entry.topology.attributes.position.count.toLocaleString('en');
  $('s-triangles').textContent = (entry.geometry.index.count / 3).toLocaleString('en');
  $('s-bytes').textContent = formatBytes(entry.bytes);
  $('s-downloaded').textContent = formatBytes(signals.bytesDownloaded);
  $('s-decode').textContent = `${entry.decodeMs.toFixed(1)} ms`;
  $('s-hausdorff').textContent = figure(m, 'hausdorff_percent', '%');
  $('s-rms').textContent = figure(m, 'rms_percent', '%');
  $('s-minq').textContent = figure(m, 'min_quality');
  $('s-meanq').textContent = figure(m, 'mean_quality');
}

$('level-slider').addEventListener('input', (e) => {
  const level = Number(e.target.value);
  followFinest = level === Math.max(...levels.keys());
  if (levels.has(level)) show(level);
});
$('wireframe').addEventListener('change', (e) => {
  signals.wireframe = e.target.checked;
  updateWireframe();
});

// ---- errors ----------------------------------------------------------------------------------

class ProblemError extends Error {
  constructor(message, code, status) {
    super(message);
    this.code = code;
    this.status = status;
  }
}

// Reads an RFC 9457 problem (or any error body) into a sentence a person can act on.
function problemText(p) {
  const parts = [p.detail || p.title || 'the server gave no reason'];
  if (Array.isArray(p.issues) && p.issues.length) parts.push(...p.issues.map((i) => `• ${i}`));
  if (p.limit != null) parts.push(`Limit: ${formatBytes(p.limit)}.`);
  if (p.retry_after != null) parts.push(`Try again in ${p.retry_after} s.`);
  return parts.join('\n');
}

async function problemError(res, what) {
  let p = null;
  try { p = await res.json(); } catch { /* not JSON */ }
  if (p && typeof p === 'object') return new ProblemError(problemText(p), p.code, res.status);
  return new ProblemError(`${what} (HTTP ${res.status})`, null, res.status);
}

function fail(title, err) {
  const message = err instanceof Error ? err.message : String(err);
  signals.error = { title, message, code: err && err.code ? err.code : null };
  const box = $('message');
  box.textContent = `${title}\n${message}`;
  box.hidden = false;
  setState('error');
  stopWatching();
}

// ---- following a job -------------------------------------------------------------------------

let events = null;
let pollTimer = null;

function stopWatching() {
  if (events) { events.close(); events = null; }
  if (pollTimer) { clearTimeout(pollTimer); pollTimer = null; }
}

function showStatus(status, stage, progress) {
  signals.status = status;
  if (progress != null) signals.progress = progress;
  $('progress').value = signals.progress;
  const words = { queued: 'queued', running: 'running', succeeded: 'done', failed: 'failed', canceled: 'canceled' };
  $('status-line').textContent =
    `${words[status] || status}${stage ? ` · ${stage}` : ''}${status === 'running' ? ` · ${Math.round(signals.progress)} %` : ''}`;
}

// A job document or SSE payload that is terminal: succeeded loads every level of the manifest,
// failed and canceled say why.
function finish(job) {
  stopWatching();
  jobDoc = job;
  showStatus(job.status, null, job.status === 'succeeded' ? 100 : signals.progress);
  if (job.status === 'succeeded') {
    const m = job.manifest;
    if (!m || !Array.isArray(m.levels)) {
      fetchManifest(job.id);
      return;
    }
    useManifest(m);
  } else if (job.status === 'failed') {
    const p = job.error || {};
    fail('The job failed', new ProblemError(problemText(p), p.code, p.status));
  } else if (job.status === 'canceled') {
    const p = job.error || {};
    fail('The job was canceled', new ProblemError(p.detail || 'it was canceled before it finished', p.code, p.status));
  }
}

function useManifest(m) {
  manifest = m;
  finalLevelCount = m.levels.length;
  if (signals.state !== 'error' && signals.state !== 'ready') setState('loading-level');
  if (USE_STREAM && m.stream && m.stream.url) streamLevels(m);
  else for (const l of [...m.levels].sort((a, b) => a.level - b.level)) requestLevel(l, 'manifest');
  updateStats();
  loadChain.then(checkComplete);
}

async function fetchManifest(id) {
  try {
    const res = await fetch(`/v1/jobs/${id}/manifest`);
    if (!res.ok) throw await problemError(res, 'the manifest could not be read');
    useManifest(await res.json());
  } catch (err) {
    fail('The result could not be read', err);
  }
}

function follow(id) {
  events = new EventSource(`/v1/jobs/${id}/events`);
  events.addEventListener('status', (e) => {
    const d = JSON.parse(e.data);
    showStatus(d.status, d.stage, d.progress);
  });
  events.addEventListener('progress', (e) => {
    const d = JSON.parse(e.data);
    showStatus('running', d.stage, d.percent);
  });
  events.addEventListener('level_ready', (e) => {
    const d = JSON.parse(e.data);
    requestLevel({ level: d.level, url: d.url, file: d.file, bytes: d.bytes }, 'event');
  });
  events.addEventListener('done', (e) => finish(JSON.parse(e.data)));
  events.addEventListener('error', (e) => {
    if (e.data) {
      // The server's own `error` event: a problem object for a failed, canceled or deleted job.
      const p = JSON.parse(e.data);
      stopWatching();
      if (p.code === 'job_not_found') fail('The job is gone', new ProblemError(problemText(p), p.code, p.status));
      else poll(id);  // the job document says failed or canceled, and why
      return;
    }
    // A dropped stream: EventSource reconnects by itself unless the server refused it.
    if (events && events.readyState === EventSource.CLOSED) {
      events = null;
      poll(id);
    }
  });
}

// Without a stream: the job document says the status; the manifest lists the levels ready.
async function poll(id) {
  try {
    const res = await fetch(`/v1/jobs/${id}`);
    if (res.status === 404) throw unknownJob(id);
    if (!res.ok) throw await problemError(res, 'the job could not be read');
    const job = await res.json();
    if (['succeeded', 'failed', 'canceled'].includes(job.status)) return finish(job);
    showStatus(job.status, job.stage, job.progress);
    const mres = await fetch(`/v1/jobs/${id}/manifest`);
    if (mres.ok) for (const l of (await mres.json()).levels || []) requestLevel(l, 'poll');
    pollTimer = setTimeout(() => poll(id), POLL_MS);
  } catch (err) {
    fail(err.code === 'job_not_found' ? 'Unknown job' : 'The job could not be followed', err);
  }
}

function unknownJob(id) {
  return new ProblemError(
    `There is no job "${id}" on this server. It may have expired or been deleted, or the link is mistyped.`,
    'job_not_found', 404);
}

async function watchJob(id) {
  signals.job = id;
  $('upload').hidden = true;
  $('job').hidden = false;
  $('job-id').textContent = `job ${id}`;
  setState('waiting');
  try {
    const res = await fetch(`/v1/jobs/${encodeURIComponent(id)}`);
    if (res.status === 404) throw unknownJob(id);
    if (!res.ok) throw await problemError(res, 'the job could not be read');
    const job = await res.json();
    jobDoc = job;
    showStatus(job.status, job.stage, job.progress);
    if (['succeeded', 'failed', 'canceled'].includes(job.status)) finish(job);
    else follow(id);
  } catch (err) {
    fail(err.code === 'job_not_found' ? 'Unknown job' : 'The job could not be read', err);
  }
}

// ---- upload ----------------------------------------------------------------------------------

let chosen = null;

function contentType(file) {
  const name = file.name.toLowerCase();
  if (name.endsWith('.gltf')) return 'model/gltf+json';
  if (name.endsWith('.drc')) return 'application/octet-stream';
  return 'model/gltf-binary';
}

function choose(file) {
  chosen = file || null;
  $('drop-text').textContent = chosen ? `${chosen.name} (${formatBytes(chosen.size)})` : 'Choose or drop a GLB model';
  $('submit').disabled = !chosen;
}

function upload(file, levels, fit) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open('POST', `/v1/jobs?levels=${encodeURIComponent(levels)}&fit=${encodeURIComponent(fit)}`);
    xhr.setRequestHeader('Content-Type', contentType(file));
    xhr.responseType = 'text';
    xhr.upload.addEventListener('progress', (e) => {
      if (e.lengthComputable) $('progress').value = (100 * e.loaded) / e.total;
    });
    xhr.addEventListener('load', () => {
      let doc = null;
      try { doc = JSON.parse(xhr.responseText); } catch { /* not JSON */ }
      if ((xhr.status === 202 || xhr.status === 200) && doc && doc.id) resolve(doc);
      else if (doc && typeof doc === 'object') reject(new ProblemError(problemText(doc), doc.code, xhr.status));
      else reject(new ProblemError(`the server answered HTTP ${xhr.status}`, null, xhr.status));
    });
    xhr.addEventListener('error', () => reject(new ProblemError('the server could not be reached', null, 0)));
    xhr.send(file);
  });
}

// The levels a job may have and the default, from the server's option table (GET /v1/options):
// the form offers what the API accepts. The page's own list stays if the table cannot be read.
async function offerLevels() {
  try {
    const res = await fetch('/v1/options');
    if (!res.ok) return;
    const levels = (await res.json()).options.find((o) => o.name === 'levels');
    if (!levels) return;
    const select = $('levels');
    select.replaceChildren();
    for (let k = levels.minimum; k <= levels.maximum; ++k) {
      const option = document.createElement('option');
      option.textContent = String(k);
      option.selected = k === levels.default;
      select.append(option);
    }
  } catch { /* keep the static list */ }
}

function setupUpload() {
  const form = $('upload');
  const drop = $('drop');
  form.hidden = false;
  offerLevels();
  setState('upload');
  $('file').addEventListener('change', (e) => choose(e.target.files[0]));
  for (const t of ['dragenter', 'dragover']) {
    drop.addEventListener(t, (e) => { e.preventDefault(); drop.classList.add('over'); });
  }
  for (const t of ['dragleave', 'drop']) drop.addEventListener(t, () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    if (e.dataTransfer.files.length) choose(e.dataTransfer.files[0]);
  });
  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    if (!chosen) return;
    $('message').hidden = true;
    signals.error = null;
    $('submit').disabled = true;
    $('job').hidden = false;
    $('job-id').textContent = chosen.name;
    $('status-line').textContent = 'uploading…';
    setState('uploading');
    try {
      const job = await upload(chosen, $('levels').value, $('fit').value);
      history.replaceState(null, '', `?job=${job.id}`);
      watchJob(job.id);
    } catch (err) {
      $('job').hidden = true;
      $('submit').disabled = false;
      fail('The server refused the upload', err);
    }
  });
}

const jobId = new URLSearchParams(location.search).get('job');
if (webglError) fail('This browser cannot draw 3D graphics (WebGL is unavailable)', webglError);
else if (jobId) watchJob(jobId.trim());
else setupUpload();
