// Checks of the render check itself (tests/js/lib/render_compare.mjs) and of the synthetic
// appearance assets (tests/data/appearance): the assets validate with 0 errors and 0 warnings and
// the committed files are what the generator makes; the PSNR/IoU definitions on hand-made images;
// and in headless chromium that the harness sees what it is meant to see: an asset against itself
// (and Duck's GLB against its .gltf with external files) is identical, dropping a texture, a
// texture transform or a normal map costs PSNR, shrinking costs IoU, and Draco levels load.
// Exit 77 (skip) without chromium, playwright-core or gltf-validator.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import { editGlb, parseGlb } from './lib/glb.mjs';
import { PSNR_CAP, RenderSession, psnrOf, summarize, unavailable, viewFigures } from './lib/render_compare.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..');
const binaryDir = process.env.PDEMESH_BINARY_DIR || path.join(sourceDir, 'build');
const sharedDir = process.env.PDEMESH_SHARED_DATA || path.resolve(sourceDir, '..', 'shared', 'data');
const assetDir = path.join(sourceDir, 'tests', 'data', 'appearance');
const ASSETS = ['checker_sphere.glb', 'two_material_cube.glb', 'vertex_color_sphere.glb',
                'texture_transform_plane.glb', 'normal_map_plane.glb'];
const ASSET_BYTES_MAX = 100 * 1024;

const require = createRequire(path.join(sourceDir, 'web', 'package.json'));
let validator;
try {
  validator = require('gltf-validator');
} catch {
  console.log('SKIP: web/node_modules has no gltf-validator (run scripts/setup.sh)');
  process.exit(77);
}
const why = unavailable();
if (why) {
  console.log(`SKIP: ${why}`);
  process.exit(77);
}

let failures = 0;
const t0 = Date.now();
function check(ok, what, detail = '') {
  if (ok) console.log(`ok: ${what} [${((Date.now() - t0) / 1000).toFixed(1)} s]`);
  else { ++failures; console.error(`FAIL: ${what}${detail ? ` (${detail})` : ''}`); }
  return ok;
}
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-render-harness-'));
process.on('exit', () => fs.rmSync(tmp, { recursive: true, force: true }));

// ---- the synthetic assets ------------------------------------------------------------------------

execFileSync(process.execPath, [path.join(assetDir, 'make_assets.mjs'), path.join(tmp, 'gen')]);
// PNG bytes depend on the zlib build, so the generator's output is compared by what it declares.
const declared = (json) => JSON.stringify({ meshes: json.meshes, materials: json.materials, textures: json.textures,
  accessors: json.accessors.map(({ count, type, componentType, min, max }) => ({ count, type, componentType, min, max })),
  extensionsUsed: json.extensionsUsed });
for (const name of ASSETS) {
  const file = path.join(assetDir, name);
  if (!check(fs.existsSync(file), `${name} is committed`)) continue;
  const bytes = new Uint8Array(fs.readFileSync(file));
  const report = await validator.validateBytes(bytes, { maxIssues: 100 });
  const listed = report.issues.messages.map((m) => `${m.code}: ${m.message}`).join('; ');
  check(report.issues.numErrors === 0 && report.issues.numWarnings === 0,
        `${name}: gltf-validator 0 errors, 0 warnings (${bytes.length} bytes)`, listed);
  check(bytes.length <= ASSET_BYTES_MAX, `${name} is at most ${ASSET_BYTES_MAX} bytes`, String(bytes.length));
  const regenerated = new Uint8Array(fs.readFileSync(path.join(tmp, 'gen', name)));
  check(declared(parseGlb(bytes).json) === declared(parseGlb(regenerated).json),
        `${name}: make_assets.mjs makes the committed asset`);
}

// ---- the definitions, without a browser -----------------------------------------------------------

{
  const size = 4, supersample = 1;
  const full = new Uint8Array(2).fill(0xff);
  const rgbA = new Uint8Array(size * size * 3).fill(100);
  const rgbB = new Uint8Array(size * size * 3).fill(100);
  for (let c = 0; c < 3; c++) rgbB[c] = 110;      // one pixel off by 10 in each channel
  const v = viewFigures({ rgb: rgbA, mask: full }, { rgb: rgbB, mask: full }, { size, supersample, region: 'union' });
  const expected = 10 * Math.log10(255 * 255 / (300 / 48));
  check(Math.abs(v.psnr - expected) < 1e-9 && v.iou === 1, 'PSNR of a known difference', `${v.psnr} vs ${expected}`);
  const half = new Uint8Array([0xff, 0x00]);      // the candidate covers the first 8 of 16 pixels
  const w = viewFigures({ rgb: rgbA, mask: full }, { rgb: rgbA, mask: half }, { size, supersample, region: 'union' });
  check(w.iou === 0.5 && w.psnr === PSNR_CAP && w.pixels === 16, 'IoU of half a silhouette', JSON.stringify(w));
  const s = summarize([v, w]);
  check(Math.abs(s.psnr - psnrOf(300, 96)) < 1e-9 && s.iou === 24 / 32, 'pooled figures over views', JSON.stringify(s));
}

// ---- in the browser ----------------------------------------------------------------------------------

function variant(name, from, edit) {
  const out = path.join(tmp, name);
  fs.writeFileSync(out, editGlb(new Uint8Array(fs.readFileSync(from)), edit));
  return out;
}

const session = await RenderSession.open();
try {
  console.log(`renderer: ${session.glRenderer}`);
  const checker = path.join(assetDir, 'checker_sphere.glb');
  const same = await session.compare(checker, checker);
  check(same.views.length === 8 && same.views.every((v) => v.psnr === PSNR_CAP && v.iou === 1),
        'an asset against itself: identical in all 8 views', JSON.stringify(same.views));
  check(same.views.every((v) => v.pixels > 0.2 * 256 * 256), 'the frame fills the image',
        same.views.map((v) => v.pixels).join(' '));

  const untextured = variant('untextured.glb', checker, (j) => { delete j.materials[0].pbrMetallicRoughness.baseColorTexture; });
  const u = await session.compare(checker, untextured);
  check(u.psnr < 20 && u.iou === 1, `the checker sphere without its texture: ${u.psnr.toFixed(2)} dB, IoU 1`);

  const shrunk = variant('shrunk.glb', checker, (j) => { j.nodes[0].scale = [0.9, 0.9, 0.9]; });
  const sh = await session.compare(checker, shrunk);
  check(sh.iou < 0.85 && sh.iou > 0.75 && sh.psnr < 25,
        `the checker sphere at 0.9x: IoU ${sh.iou.toFixed(3)} (0.81 expected), ${sh.psnr.toFixed(2)} dB`);

  const plane = path.join(assetDir, 'texture_transform_plane.glb');
  const noTransform = variant('no_transform.glb', plane, (j) => {
    delete j.materials[0].pbrMetallicRoughness.baseColorTexture.extensions;
    delete j.extensionsUsed;
  });
  const nt = await session.compare(plane, noTransform);
  check(nt.psnr < 20, `the plane without its texture transform: ${nt.psnr.toFixed(2)} dB (three.js applies it)`);

  const bumps = path.join(assetDir, 'normal_map_plane.glb');
  const flat = variant('flat.glb', bumps, (j) => { delete j.materials[0].normalTexture; });
  const nf = await session.compare(bumps, flat);
  check(nf.psnr < 30 && nf.iou === 1, `the plane without its normal map: ${nf.psnr.toFixed(2)} dB (the lights show bumps)`);

  const duck = path.join(sharedDir, 'gltf', 'Duck', 'glTF-Binary', 'Duck.glb');
  const duckGltf = path.join(sharedDir, 'gltf', 'Duck', 'glTF', 'Duck.gltf');
  if (fs.existsSync(duck) && fs.existsSync(duckGltf)) {
    const d = await session.compare(duck, duckGltf);
    check(d.psnr === PSNR_CAP && d.iou === 1, 'Duck.glb against Duck.gltf (buffer and image beside it): identical',
          `${d.psnr} dB, IoU ${d.iou}`);
  } else console.log('note: Duck absent, the .gltf neighbour check is not run');

  const exe = path.join(binaryDir, 'pdemesh');
  if (fs.existsSync(exe)) {
    // The same writer with and without Draco, so only the compression differs.
    const torus = path.join(sourceDir, 'tests', 'data', 'torus.glb');
    const plain = path.join(tmp, 'torus.none.glb'), draco = path.join(tmp, 'torus.draco.glb');
    execFileSync(exe, ['convert', torus, plain, '--compression', 'none']);
    execFileSync(exe, ['convert', torus, draco, '--compression', 'draco']);
    const t = await session.compare(plain, draco);
    check(t.triangles.candidate === t.triangles.original && t.psnr > 35 && t.iou > 0.99,
          `a Draco GLB loads and matches the uncompressed one: ${t.psnr.toFixed(2)} dB, IoU ${t.iou.toFixed(4)}`);
  } else console.log(`note: ${exe} not built, the Draco check is not run`);
} catch (e) {
  ++failures;
  console.error(`FAIL: ${e.stack || e}`);
} finally {
  await session.close();
}
console.log(failures ? `${failures} check(s) failed` : `all render harness checks passed in ${((Date.now() - t0) / 1000).toFixed(1)} s`);
process.exit(failures ? 1 : 0);
