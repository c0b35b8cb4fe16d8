// Reading and writing binary glTF for the appearance checks: a reader for the JSON chunk (what a
// level file declares: attributes, materials, triangle counts) and a small builder that the
// synthetic-asset generator uses (one buffer, 4-byte aligned views, images embedded as views).
import fs from 'node:fs';
import path from 'node:path';

const GLB_MAGIC = 0x46546c67;
const CHUNK_JSON = 0x4e4f534a;
const CHUNK_BIN = 0x004e4942;

export function parseGlb(bytes) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (bytes.byteLength < 20 || view.getUint32(0, true) !== GLB_MAGIC) throw new Error('not a GLB file');
  const jsonLength = view.getUint32(12, true);
  if (view.getUint32(16, true) !== CHUNK_JSON) throw new Error('GLB: first chunk is not JSON');
  const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
  let bin = null;
  const at = 20 + jsonLength;
  if (at + 8 <= bytes.byteLength && view.getUint32(at + 4, true) === CHUNK_BIN) {
    bin = bytes.subarray(at + 8, at + 8 + view.getUint32(at, true));
  }
  return { json, bin };
}

// The glTF JSON of a .glb or .gltf file.
export function readGltfJson(file) {
  const bytes = fs.readFileSync(file);
  if (path.extname(file).toLowerCase() === '.gltf') return JSON.parse(bytes.toString('utf8'));
  return parseGlb(new Uint8Array(bytes.buffer, bytes.byteOffset, bytes.byteLength)).json;
}

// Triangles drawn by the default scene (mode 4 primitives; node instancing counted per node).
export function triangleCount(json) {
  let n = 0;
  const sceneIndex = json.scene ?? 0;
  const roots = json.scenes?.[sceneIndex]?.nodes ?? (json.nodes ?? []).map((_, i) => i);
  const visit = (i) => {
    const node = json.nodes[i];
    if (node.mesh !== undefined) {
      for (const p of json.meshes[node.mesh].primitives) {
        if ((p.mode ?? 4) !== 4) continue;
        const count = p.indices !== undefined ? json.accessors[p.indices].count
                                              : json.accessors[p.attributes.POSITION].count;
        n += Math.floor(count / 3);
      }
    }
    for (const c of node.children ?? []) visit(c);
  };
  roots.forEach(visit);
  return n;
}

// Whether any primitive declares the attribute (e.g. TEXCOORD_0), Draco-compressed or not.
export function hasAttribute(json, name) {
  return (json.meshes ?? []).some((m) => m.primitives.some((p) => p.attributes && name in p.attributes));
}

const COMPONENT_BYTES = { 5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4 };
const TYPE_COMPONENTS = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 };

export class GlbBuilder {
  constructor(generator) {
    this.json = { asset: { version: '2.0', generator }, scene: 0, scenes: [{ nodes: [] }], nodes: [],
                  meshes: [], accessors: [], bufferViews: [], buffers: [] };
    this.parts = [];
    this.length = 0;
  }

  bufferView(bytes, target) {
    const pad = (4 - (this.length % 4)) % 4;
    if (pad) { this.parts.push(new Uint8Array(pad)); this.length += pad; }
    const view = { buffer: 0, byteOffset: this.length, byteLength: bytes.byteLength };
    if (target) view.target = target;
    this.parts.push(new Uint8Array(bytes.buffer, bytes.byteOffset, bytes.byteLength));
    this.length += bytes.byteLength;
    this.json.bufferViews.push(view);
    return this.json.bufferViews.length - 1;
  }

  // data: a typed array; POSITION accessors need min/max (the validator requires them).
  accessor(data, type, { componentType, normalized = false, minMax = false, indices = false } = {}) {
    const ct = componentType ?? (data instanceof Float32Array ? 5126 : data instanceof Uint32Array ? 5125
                                 : data instanceof Uint16Array ? 5123 : 5121);
    const n = TYPE_COMPONENTS[type];
    if (data.byteLength !== (data.length / n) * n * COMPONENT_BYTES[ct]) throw new Error('accessor: size mismatch');
    const acc = { bufferView: this.bufferView(data, indices ? 34963 : 34962), componentType: ct,
                  count: data.length / n, type };
    if (normalized) acc.normalized = true;
    if (minMax) {
      acc.min = Array(n).fill(Infinity);
      acc.max = Array(n).fill(-Infinity);
      for (let i = 0; i < data.length; i++) {
        acc.min[i % n] = Math.min(acc.min[i % n], data[i]);
        acc.max[i % n] = Math.max(acc.max[i % n], data[i]);
      }
    }
    this.json.accessors.push(acc);
    return this.json.accessors.length - 1;
  }

  image(pngBytes) {
    (this.json.images ??= []).push({ bufferView: this.bufferView(pngBytes), mimeType: 'image/png' });
    return this.json.images.length - 1;
  }

  // Linear filtering with mipmaps and repeat: what a viewer does by default.
  texture(image) {
    this.json.samplers ??= [{ magFilter: 9729, minFilter: 9987, wrapS: 10497, wrapT: 10497 }];
    (this.json.textures ??= []).push({ sampler: 0, source: image });
    return this.json.textures.length - 1;
  }

  material(m) {
    (this.json.materials ??= []).push(m);
    return this.json.materials.length - 1;
  }

  // primitives: [{ attributes: { POSITION: accessor, ... }, indices, material }]
  mesh(name, primitives) {
    this.json.meshes.push({ name, primitives: primitives.map((p) => ({ mode: 4, ...p })) });
    this.json.nodes.push({ name, mesh: this.json.meshes.length - 1 });
    this.json.scenes[0].nodes.push(this.json.nodes.length - 1);
  }

  useExtension(name) {
    this.json.extensionsUsed ??= [];
    if (!this.json.extensionsUsed.includes(name)) this.json.extensionsUsed.push(name);
  }

  toGlb() {
    const binPad = (4 - (this.length % 4)) % 4;
    const binLength = this.length + binPad;
    this.json.buffers = [{ byteLength: binLength }];
    let jsonBytes = Buffer.from(JSON.stringify(this.json), 'utf8');
    const jsonPad = (4 - (jsonBytes.length % 4)) % 4;
    jsonBytes = Buffer.concat([jsonBytes, Buffer.alloc(jsonPad, 0x20)]);
    const header = Buffer.alloc(20);
    header.writeUInt32LE(GLB_MAGIC, 0);
    header.writeUInt32LE(2, 4);
    header.writeUInt32LE(12 + 8 + jsonBytes.length + 8 + binLength, 8);
    header.writeUInt32LE(jsonBytes.length, 12);
    header.writeUInt32LE(CHUNK_JSON, 16);
    const binHeader = Buffer.alloc(8);
    binHeader.writeUInt32LE(binLength, 0);
    binHeader.writeUInt32LE(CHUNK_BIN, 4);
    return Buffer.concat([header, jsonBytes, binHeader, ...this.parts.map((p) => Buffer.from(p)),
                          Buffer.alloc(binPad)]);
  }
}

// A copy of a GLB with its JSON changed by edit(json) and the same binary chunk: how the tests make
// "the same asset without its texture" and similar near-twins.
export function editGlb(bytes, edit) {
  const { json, bin } = parseGlb(bytes);
  edit(json);
  let jsonBytes = Buffer.from(JSON.stringify(json), 'utf8');
  jsonBytes = Buffer.concat([jsonBytes, Buffer.alloc((4 - (jsonBytes.length % 4)) % 4, 0x20)]);
  const parts = [jsonBytes];
  const header = Buffer.alloc(20);
  header.writeUInt32LE(GLB_MAGIC, 0);
  header.writeUInt32LE(2, 4);
  header.writeUInt32LE(jsonBytes.length, 12);
  header.writeUInt32LE(CHUNK_JSON, 16);
  if (bin) {
    const binHeader = Buffer.alloc(8);
    binHeader.writeUInt32LE(bin.byteLength, 0);
    binHeader.writeUInt32LE(CHUNK_BIN, 4);
    parts.push(binHeader, Buffer.from(bin.buffer, bin.byteOffset, bin.byteLength));
  }
  const out = Buffer.concat([header, ...parts]);
  out.writeUInt32LE(out.length, 8);
  return out;
}
