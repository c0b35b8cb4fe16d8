// Independent checks of the GLB writer: `pdemesh convert` output is validated by the Khronos
// glTF validator (0 errors, 0 warnings for uncompressed files) and Draco output is decoded by the
// npm draco3d decoder (not the C++ library that wrote it) to the counts the CLI reported.
// Exit 77 (skip) when web/node_modules lacks the two packages.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..');
const binaryDir = process.env.PDEMESH_BINARY_DIR || path.join(sourceDir, 'build');
const sharedDir = process.env.PDEMESH_SHARED_DATA || path.resolve(sourceDir, '..', 'shared', 'data');
const exe = path.join(binaryDir, 'pdemesh');

const require = createRequire(path.join(sourceDir, 'web', 'package.json'));
let validator, draco3d;
try {
  validator = require('gltf-validator');
  draco3d = require('draco3d');
} catch {
  console.log('SKIP: web/node_modules has no gltf-validator/draco3d (run scripts/setup.sh)');
  process.exit(77);
}
if (!fs.existsSync(exe)) {
  console.error(`FAIL: ${exe} is not built`);
  process.exit(1);
}

const models = [path.join(sourceDir, 'tests', 'data', 'torus.glb')];
for (const rel of ['original/stanford-bunny/bunny.off', 'original/3holes/3holes.off',
                   'dirty/teapot.obj', 'converted/camelhead.draco.glb']) {
  const p = path.join(sharedDir, rel);
  if (fs.existsSync(p)) models.push(p);
  else console.log(`note: ${rel} absent, not checked`);
}

function parseGlb(bytes) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (view.getUint32(0, true) !== 0x46546c67) throw new Error('not a GLB');
  const jsonLength = view.getUint32(12, true);
  const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
  const binStart = 20 + jsonLength + 8;
  const binLength = view.getUint32(20 + jsonLength, true);
  return { json, bin: bytes.subarray(binStart, binStart + binLength) };
}

const decoderModule = await draco3d.createDecoderModule({});
function dracoCounts(data) {
  const decoder = new decoderModule.Decoder();
  const buffer = new decoderModule.DecoderBuffer();
  buffer.Init(new Int8Array(data.buffer, data.byteOffset, data.byteLength), data.byteLength);
  if (decoder.GetEncodedGeometryType(buffer) !== decoderModule.TRIANGULAR_MESH) throw new Error('Draco data is not a mesh');
  const mesh = new decoderModule.Mesh();
  const status = decoder.DecodeBufferToMesh(buffer, mesh);
  if (!status.ok()) throw new Error('draco3d could not decode the mesh');
  const counts = { points: mesh.num_points(), faces: mesh.num_faces() };
  decoderModule.destroy(mesh);
  decoderModule.destroy(buffer);
  decoderModule.destroy(decoder);
  return counts;
}

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-gltf-check-'));
let failures = 0;
function check(ok, what) {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures++;
}

for (const model of models) {
  const name = path.basename(model);
  const counts = {};
  for (const compression of ['none', 'draco']) {
    const out = path.join(tmp, `${name}.${compression}.glb`);
    const stdout = execFileSync(exe, ['convert', model, out, '--compression', compression], { encoding: 'utf8' });
    const m = /(\d+) vertices, (\d+) faces/.exec(stdout);
    check(m !== null, `${name} ${compression}: convert reports counts`);
    if (!m) continue;
    const vertices = Number(m[1]), faces = Number(m[2]);
    counts[compression] = [vertices, faces];
    const bytes = new Uint8Array(fs.readFileSync(out));
    const report = await validator.validateBytes(bytes, { maxIssues: 100 });
    const issues = report.issues;
    const listed = issues.messages.filter((x) => x.severity <= 1).map((x) => x.code).join(', ');
    check(issues.numErrors === 0, `${name} ${compression}: validator errors = ${issues.numErrors} ${listed}`);
    if (compression === 'none') {
      check(issues.numWarnings === 0, `${name} none: validator warnings = ${issues.numWarnings} ${listed}`);
    }
    const { json, bin } = parseGlb(bytes);
    const prim = json.meshes[0].primitives[0];
    check(json.accessors[prim.attributes.POSITION].count === vertices, `${name} ${compression}: POSITION count = ${vertices}`);
    check(json.accessors[prim.indices].count === 3 * faces, `${name} ${compression}: index count = ${3 * faces}`);
    if (compression === 'draco') {
      const ext = prim.extensions.KHR_draco_mesh_compression;
      const bv = json.bufferViews[ext.bufferView];
      const decoded = dracoCounts(bin.subarray(bv.byteOffset || 0, (bv.byteOffset || 0) + bv.byteLength));
      check(decoded.points === vertices && decoded.faces === faces,
            `${name} draco: draco3d decodes ${decoded.points} points / ${decoded.faces} faces (CLI said ${vertices} / ${faces})`);
    }
  }
  if (counts.none && counts.draco) {
    check(counts.none[0] === counts.draco[0] && counts.none[1] === counts.draco[1], `${name}: same counts with and without Draco`);
  }
}
fs.rmSync(tmp, { recursive: true, force: true });
if (failures > 0) {
  console.error(`${failures} check(s) failed`);
  process.exit(1);
}
console.log('all glTF checks passed');
