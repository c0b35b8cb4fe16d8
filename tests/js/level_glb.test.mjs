// Independent checks of the level writer with appearance (core/io_write_level.cpp, issue 16): the
// Khronos glTF validator on textured levels with external PNG/JPEG files, plain and Draco (0
// errors; 0 warnings when plain; every image loaded through its relative URI), and the npm draco3d
// decoder on the Draco one (every attribute the extension names decodes, with the counts the
// accessors declare). The levels come from level_encoder_test (LevelSample.WritesValidatorSamples),
// which writes them with our writer. Then every level of a `pdemesh remesh` OUTDIR of a textured
// asset is validated beside the textures manifest.json lists.
// Exit 77 (skip) when web/node_modules lacks the two packages.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import { parseGlb } from './lib/glb.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..');
const binaryDir = process.env.PDEMESH_BINARY_DIR || path.join(sourceDir, 'build');
const sampleWriter = path.join(binaryDir, 'level_encoder_test');
const exe = path.join(binaryDir, 'pdemesh');
const textured = path.join(sourceDir, 'tests', 'data', 'appearance', 'checker_sphere.glb');

const require = createRequire(path.join(sourceDir, 'web', 'package.json'));
let validator, draco3d;
try {
  validator = require('gltf-validator');
  draco3d = require('draco3d');
} catch {
  console.log('SKIP: web/node_modules has no gltf-validator/draco3d (run scripts/setup.sh)');
  process.exit(77);
}
for (const f of [sampleWriter, exe]) {
  if (!fs.existsSync(f)) {
    console.error(`FAIL: ${f} is not built`);
    process.exit(1);
  }
}

let failures = 0;
function check(ok, what) {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures++;
  return ok;
}

// Validates a GLB whose relative URIs resolve in `dir`, as a viewer resolves them against the
// level's URL. Returns the report.
async function validate(file, dir) {
  const bytes = new Uint8Array(fs.readFileSync(file));
  return validator.validateBytes(bytes, {
    maxIssues: 100,
    externalResourceFunction: (uri) => {
      const name = decodeURIComponent(uri);
      if (name.includes('/') || name.includes('\\')) return Promise.reject(new Error(`not a file next to it: ${uri}`));
      return Promise.resolve(new Uint8Array(fs.readFileSync(path.join(dir, name))));
    },
  });
}

function listed(report, severity) {
  return report.issues.messages.filter((m) => m.severity <= severity).map((m) => `${m.code} ${m.pointer}`).join(', ');
}

const decoderModule = await draco3d.createDecoderModule({});
// Decodes the Draco stream of the first primitive and returns {points, faces, attributes: {NAME: count}}.
function dracoAttributes(json, bin) {
  const ext = json.meshes[0].primitives[0].extensions.KHR_draco_mesh_compression;
  const bv = json.bufferViews[ext.bufferView];
  const data = bin.subarray(bv.byteOffset || 0, (bv.byteOffset || 0) + bv.byteLength);
  const decoder = new decoderModule.Decoder();
  const buffer = new decoderModule.DecoderBuffer();
  buffer.Init(new Int8Array(data.buffer, data.byteOffset, data.byteLength), data.byteLength);
  const mesh = new decoderModule.Mesh();
  const status = decoder.DecodeBufferToMesh(buffer, mesh);
  const out = { ok: status.ok(), points: mesh.num_points(), faces: mesh.num_faces(), attributes: {} };
  if (out.ok) {
    for (const [name, id] of Object.entries(ext.attributes)) {
      const att = decoder.GetAttributeByUniqueId(mesh, id);
      if (!att || att.ptr === 0) continue;
      const values = new decoderModule.DracoFloat32Array();
      decoder.GetAttributeFloatForAllPoints(mesh, att, values);
      out.attributes[name] = { components: att.num_components(), values: values.size() };
      decoderModule.destroy(values);
    }
  }
  decoderModule.destroy(mesh);
  decoderModule.destroy(buffer);
  decoderModule.destroy(decoder);
  return out;
}

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-level-glb-'));
try {
  // ---- levels written by our writer ----------------------------------------------------------
  const samples = path.join(tmp, 'samples');
  execFileSync(sampleWriter, ['--gtest_filter=LevelSample.WritesValidatorSamples', '--gtest_brief=1'],
               { env: { ...process.env, PDEMESH_LEVEL_SAMPLE_DIR: samples }, encoding: 'utf8' });
  const sizes = {};
  for (const compression of ['none', 'draco']) {
    for (const kind of ['textured', 'untextured']) {
      const name = `${kind}_${compression}.glb`;
      const file = path.join(samples, name);
      if (!check(fs.existsSync(file), `${name} was written`)) continue;
      sizes[name] = fs.statSync(file).size;
      const report = await validate(file, samples);
      check(report.issues.numErrors === 0, `${name}: validator errors = ${report.issues.numErrors} ${listed(report, 0)}`);
      if (compression === 'none') {
        check(report.issues.numWarnings === 0, `${name}: validator warnings = ${report.issues.numWarnings} ${listed(report, 1)}`);
      }
      const bytes = new Uint8Array(fs.readFileSync(file));
      const { json, bin } = parseGlb(bytes);
      const material = json.materials?.[0];
      check(material && material.pbrMetallicRoughness && material.pbrMetallicRoughness.metallicFactor !== undefined,
            `${name}: a material with an explicit metallicFactor`);
      if (kind === 'textured') {
        const images = (report.info.resources || []).filter((r) => r.pointer.startsWith('/images/'));
        check(images.length === 4 && images.every((r) => r.storage === 'external' && r.image && r.image.width > 0),
              `${name}: the validator loaded all 4 images through their relative URIs (${images.map((r) => `${r.mimeType} ${r.image?.width}`).join(', ')})`);
        check(images.some((r) => r.mimeType === 'image/jpeg') && images.some((r) => r.mimeType === 'image/png'),
              `${name}: JPEG and PNG textures`);
      }
      if (compression === 'draco') {
        const prim = json.meshes[0].primitives[0];
        const decoded = dracoAttributes(json, bin);
        const count = json.accessors[prim.attributes.POSITION].count;
        check(decoded.ok && decoded.points === count, `${name}: draco3d decodes ${decoded.points} points (accessors say ${count})`);
        for (const attr of Object.keys(prim.attributes)) {
          const a = decoded.attributes[attr];
          const want = { POSITION: 3, NORMAL: 3, TANGENT: 4, TEXCOORD_0: 2, COLOR_0: 4 }[attr];
          check(a && a.components === want && a.values === want * count,
                `${name}: draco3d decodes ${attr} (${a ? `${a.components} components` : 'missing'})`);
        }
      }
    }
  }
  console.log(`note: textured level ${sizes['textured_none.glb']} bytes plain, ${sizes['textured_draco.glb']} with Draco`);

  // ---- a remeshed textured asset -------------------------------------------------------------
  const outDir = path.join(tmp, 'remesh');
  execFileSync(exe, ['remesh', textured, '--levels', '2', '-o', outDir, '--quiet'], { encoding: 'utf8' });
  const manifest = JSON.parse(fs.readFileSync(path.join(outDir, 'manifest.json'), 'utf8'));
  check(Array.isArray(manifest.textures), 'manifest.json lists its textures (an array)');
  for (const t of manifest.textures || []) {
    const file = path.join(outDir, t.file);
    check(/^texture_[a-z0-9_]{1,64}\.(png|jpg)$/.test(t.file) && fs.existsSync(file) && fs.statSync(file).size === t.bytes,
          `texture ${t.file} (${t.role}, ${t.media_type}) is in OUTDIR with the manifest's ${t.bytes} bytes`);
  }
  const listedFiles = new Set((manifest.textures || []).map((t) => t.file));
  for (const l of manifest.levels) {
    const file = path.join(outDir, l.file);
    const report = await validate(file, outDir);
    check(report.issues.numErrors === 0, `remesh ${l.file}: validator errors = ${report.issues.numErrors} ${listed(report, 0)}`);
    const { json } = parseGlb(new Uint8Array(fs.readFileSync(file)));
    const uris = (json.images || []).map((im) => im.uri);
    check(uris.every((u) => listedFiles.has(u)), `remesh ${l.file}: every image URI is a texture of the manifest (${uris.join(', ') || 'none'})`);
    check(json.materials?.[0]?.pbrMetallicRoughness?.metallicFactor !== undefined, `remesh ${l.file}: has a material`);
  }
  if (!manifest.textures || manifest.textures.length === 0) {
    console.log('note: this build of the pipeline did not bake the textured asset (no textures in OUTDIR)');
  }
} catch (err) {
  ++failures;
  console.error(`FAIL: ${err.stack || err}`);
} finally {
  fs.rmSync(tmp, { recursive: true, force: true });
}
if (failures > 0) {
  console.error(`${failures} check(s) failed`);
  process.exit(1);
}
console.log('all level GLB checks passed');
