#!/usr/bin/env node
// Appearance benchmark of issue 16: how our levels look next to gltfpack's simplification at the
// same triangle count, both rendered against the original by tests/js/lib/render_compare.mjs.
//   node bench/appearance_vs_gltfpack.mjs [INPUT.glb|.gltf ...] [--synthetic] [--levels 3]
//        [--pdemesh build/pdemesh] [--gltfpack PATH] [--views 8] [--size 256] [--json FILE] [--png DIR]
// Inputs default to Duck (GLB) and BoxTextured from the shared data folder ($PDEMESH_SHARED_DATA,
// else ../shared/data); --synthetic adds tests/data/appearance/*.glb. For every level of
// `pdemesh remesh --levels L` it runs `gltfpack -si R` with R = level triangles / input triangles
// (capped at 1: gltfpack cannot add triangles, so a level finer than the input is shown next to the
// input as gltfpack writes it, quantized, and the target does not apply to it),
// the same with -cc (meshopt compression), and, when plain -si stops short of the count (its error
// limit, -se 0.01 by default, does that on coarse targets; -sa alone stops at UV seams), with -sa
// and the smallest error limit of SE_STEPS that reaches it. gltfpack: --gltfpack, $GLTFPACK,
// or web/node_modules (a devDependency). The last column is the issue's target: a level with at
// least a quarter of the input's triangles must score >= gltfpack -si - 1 dB ("ours-gp" is against
// gltfpack at the level's count: -si when it reaches it, else -sa).
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { RenderSession, unavailable } from '../tests/js/lib/render_compare.mjs';
import { findGltfpack, gltfpack, remesh, trianglesOf } from '../tests/js/lib/levels.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = path.resolve(here, '..');
const sharedDir = process.env.PDEMESH_SHARED_DATA || path.resolve(sourceDir, '..', 'shared', 'data');
const MARGIN_DB = 1;            // issue 16 Targets: no worse than gltfpack -si minus 1 dB
const QUARTER = 0.25;           // ... for levels with at least a quarter of the input's triangles
const COUNT_TOLERANCE = 0.05;   // gltfpack "reached" the count when within 5 %
const SE_STEPS = [0.02, 0.05, 0.1, 0.2, 0.5];  // -se 1 made gltfpack 1.3 drop the whole Duck

const usage = (m) => {
  if (m) console.error(`appearance_vs_gltfpack: ${m}`);
  console.error('usage: node bench/appearance_vs_gltfpack.mjs [INPUT ...] [--synthetic] [--levels L] [--pdemesh EXE]\n' +
                '       [--gltfpack PATH] [--views N] [--size PX] [--json FILE] [--png DIR]');
  process.exit(2);
};
const opt = { levels: 3, pdemesh: path.join(process.env.PDEMESH_BINARY_DIR || path.join(sourceDir, 'build'), 'pdemesh'),
              gltfpack: null, json: null, png: null, synthetic: false, render: {} };
const inputs = [];
const args = process.argv.slice(2);
for (let i = 0; i < args.length; i++) {
  const a = args[i];
  const value = () => (i + 1 < args.length ? args[++i] : usage(`${a} needs a value`));
  if (a === '--levels') opt.levels = Number(value());
  else if (a === '--pdemesh') opt.pdemesh = value();
  else if (a === '--gltfpack') opt.gltfpack = value();
  else if (a === '--views') opt.render.views = Number(value());
  else if (a === '--size') opt.render.size = Number(value());
  else if (a === '--json') opt.json = value();
  else if (a === '--png') opt.png = value();
  else if (a === '--synthetic') opt.synthetic = true;
  else if (a === '-h' || a === '--help') usage();
  else if (a.startsWith('--')) usage(`unknown option ${a}`);
  else inputs.push(path.resolve(a));
}
if (!inputs.length) {
  inputs.push(path.join(sharedDir, 'gltf', 'Duck', 'glTF-Binary', 'Duck.glb'),
              path.join(sharedDir, 'gltf', 'BoxTextured', 'glTF-Embedded', 'BoxTextured.gltf'));
}
if (opt.synthetic) {
  const dir = path.join(sourceDir, 'tests', 'data', 'appearance');
  for (const f of fs.readdirSync(dir).filter((f) => f.endsWith('.glb')).sort()) inputs.push(path.join(dir, f));
}
for (const f of inputs) {
  if (!fs.existsSync(f)) usage(`no such input: ${f}`);
  if (!/\.(glb|gltf)$/i.test(f)) usage(`${f}: gltfpack reads glTF only (.glb, .gltf)`);
}
if (!fs.existsSync(opt.pdemesh)) usage(`${opt.pdemesh} is not built (cmake --build build --target pdemesh)`);
const gp = findGltfpack(sourceDir, opt.gltfpack);
if (!gp) usage('no gltfpack: pass --gltfpack PATH, set GLTFPACK, or install web/ devDependencies');
const why = unavailable(opt.render);
if (why) usage(why);

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-appearance-bench-'));
const fmt = (v) => (v === null || v === undefined ? '-' : v.toFixed(2));
const session = await RenderSession.open(opt.render);
const rows = [];
try {
  const s = session.settings();
  console.log(`render: ${s.views} views, ${s.size}^2 px, lighting ${s.lighting}, PSNR (dB) over the union of ` +
              `silhouettes, pooled over views; pdemesh remesh --levels ${opt.levels}; gltfpack ${gp.join(' ')}`);
  for (const input of inputs) {
    const name = path.basename(input).replace(/\.(glb|gltf)$/i, '');
    const work = path.join(tmp, name);
    fs.mkdirSync(work, { recursive: true });
    const inputTris = trianglesOf(input);
    const t0 = Date.now();
    const levels = remesh(opt.pdemesh, input, path.join(work, 'ours'), opt.levels);
    const remeshSeconds = (Date.now() - t0) / 1000;
    const pngDir = opt.png ? path.join(opt.png, name) : null;
    const score = (file, prefix) => session.compare(input, file, { png: pngDir, prefix });
    const packed = new Map();
    const pack = (ratio, flags, tag) => {   // runs once per setting; scored only when used
      const key = `${ratio.toFixed(6)} ${flags.join(' ')}`;
      if (!packed.has(key)) {
        const file = path.join(work, `gltfpack_${tag}_${ratio.toFixed(4)}.glb`);
        packed.set(key, { file, tris: gltfpack(gp, input, file, ratio, flags), figures: null });
      }
      return packed.get(key);
    };
    const scored = async (p) => {
      p.figures ??= await score(p.file, path.basename(p.file, '.glb'));
      return { tris: p.tris, ...p.figures };
    };
    console.log(`\n${name}: ${inputTris} triangles; remesh ${remeshSeconds.toFixed(1)} s`);
    console.log('level  triangles   ours dB   IoU   | gltfpack -si: tris    dB    IoU  | -si -cc dB | -sa -se E: tris   dB  | ours-gp  target');
    for (const l of levels) {
      const ours = await score(l.file, `ours_level_${l.level}`);
      const ratio = Math.min(1, l.faces / inputTris);
      const plain = await scored(pack(ratio, [], 'si'));
      const cc = await scored(pack(ratio, ['-cc'], 'si_cc'));
      const target = Math.min(l.faces, inputTris);
      const reached = Math.abs(plain.tris - target) <= COUNT_TOLERANCE * target;
      let aggressive = null;
      for (const se of reached ? [] : SE_STEPS) {
        const a = pack(ratio, ['-sa', '-se', String(se)], `si_sa_se${se}`);
        if (a.tris > 0 && a.tris <= (1 + COUNT_TOLERANCE) * target) { aggressive = { ...(await scored(a)), se }; break; }
      }
      const equal = reached ? plain : aggressive;
      const applies = l.faces >= QUARTER * inputTris;
      const delta = equal ? ours.psnr - equal.psnr : null;
      // gltfpack only removes triangles: for a level finer than the input there is nothing at its count.
      const finer = l.faces > (1 + COUNT_TOLERANCE) * inputTris;
      const verdict = !applies ? 'n/a' : finer ? 'n/a (finer than input)' : !equal ? 'gp short'
        : `${delta >= -MARGIN_DB ? 'met' : 'MISSED'}${reached ? '' : ' (vs -sa)'}`;
      rows.push({ input: name, inputTriangles: inputTris, level: l.level, triangles: l.faces,
                  ours: { psnr: ours.psnr, meanPsnr: ours.meanPsnr, iou: ours.iou },
                  gltfpack: { triangles: plain.tris, psnr: plain.psnr, iou: plain.iou },
                  gltfpackCc: { triangles: cc.tris, psnr: cc.psnr },
                  gltfpackSa: aggressive && { triangles: aggressive.tris, psnr: aggressive.psnr, se: aggressive.se },
                  oursMinusGltfpack: delta, targetApplies: applies, target: verdict });
      console.log(`${String(l.level).padStart(5)}  ${String(l.faces).padStart(9)}  ${fmt(ours.psnr).padStart(8)}  ` +
                  `${ours.iou.toFixed(3)} | ${String(plain.tris).padStart(17)}  ${fmt(plain.psnr).padStart(5)}  ` +
                  `${plain.iou.toFixed(3)} | ${fmt(cc.psnr).padStart(10)} | ` +
                  `${aggressive ? `${aggressive.se} ${String(aggressive.tris).padStart(5)}`.padStart(15) : '              -'}  ` +
                  `${aggressive ? fmt(aggressive.psnr).padStart(5) : '    -'} | ${fmt(delta).padStart(7)}  ${verdict}`);
    }
  }
} finally {
  await session.close();
  fs.rmSync(tmp, { recursive: true, force: true });
}
if (opt.json) fs.writeFileSync(opt.json, JSON.stringify({ settings: session.settings(), rows }, null, 1));
if (opt.png) console.log(`\nimages in ${path.resolve(opt.png)}`);
