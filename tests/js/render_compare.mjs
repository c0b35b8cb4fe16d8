#!/usr/bin/env node
// node tests/js/render_compare.mjs ORIGINAL CANDIDATE [CANDIDATE...] [--views 8] [--size 256]
//      [--supersample 2] [--lighting studio|room] [--region union|all] [--background RRGGBB]
//      [--png OUTDIR] [--json FILE]
// Renders the original and each candidate (glTF/GLB, Draco allowed) with three.js in headless
// chromium from the same fixed cameras and prints per-view PSNR (dB) and silhouette IoU; the
// definitions are in tests/js/lib/render_compare.mjs. --png writes each view of the original and
// the candidates and a contact sheet (original | candidate | 4 x difference) per candidate.
// Exit 0 when every candidate was compared, 1 when one failed to load, 2 on bad usage.
import fs from 'node:fs';
import path from 'node:path';
import { RenderSession, DEFAULTS, unavailable } from './lib/render_compare.mjs';

function usage(message) {
  if (message) console.error(`render_compare: ${message}`);
  console.error('usage: node tests/js/render_compare.mjs ORIGINAL CANDIDATE [CANDIDATE...] [--views N] [--size PX]\n' +
                '       [--supersample K] [--lighting studio|room] [--region union|all] [--background RRGGBB]\n' +
                '       [--png OUTDIR] [--json FILE]');
  process.exit(2);
}

const options = {};
const files = [];
let png = null, jsonOut = null;
const args = process.argv.slice(2);
for (let i = 0; i < args.length; i++) {
  const a = args[i];
  const value = () => { if (i + 1 >= args.length) usage(`${a} needs a value`); return args[++i]; };
  const int = (lo, hi) => {
    const v = value();
    if (!/^\d+$/.test(v) || Number(v) < lo || Number(v) > hi) usage(`${a} must be an integer in [${lo}, ${hi}]`);
    return Number(v);
  };
  if (a === '--views') options.views = int(1, 64);
  else if (a === '--size') options.size = int(16, 2048);
  else if (a === '--supersample') options.supersample = int(1, 4);
  else if (a === '--lighting') { options.lighting = value(); if (!['studio', 'room'].includes(options.lighting)) usage('bad --lighting'); }
  else if (a === '--region') { options.region = value(); if (!['union', 'all'].includes(options.region)) usage('bad --region'); }
  else if (a === '--background') {
    const v = value().replace(/^#/, '');
    if (!/^[0-9a-fA-F]{6}$/.test(v)) usage('--background takes RRGGBB');
    options.background = [0, 2, 4].map((k) => parseInt(v.slice(k, k + 2), 16));
  } else if (a === '--png') png = value();
  else if (a === '--json') jsonOut = value();
  else if (a === '-h' || a === '--help') usage();
  else if (a.startsWith('--')) usage(`unknown option ${a}`);
  else files.push(a);
}
if (files.length < 2) usage('needs an original and at least one candidate');
for (const f of files) if (!fs.existsSync(f)) usage(`no such file: ${f}`);
const why = unavailable(options);
if (why) { console.error(`render_compare: ${why}`); process.exit(2); }

const fmt = (v) => (v === null ? '  n/a' : v.toFixed(2));
const session = await RenderSession.open(options);
const report = { original: path.resolve(files[0]), settings: session.settings(), candidates: [] };
let code = 0;
try {
  const s = report.settings;
  console.log(`${s.views} views, ${s.size}x${s.size} (x${s.supersample}^2 samples), lighting ${s.lighting}, ` +
              `psnr over ${s.region === 'union' ? 'the union of both silhouettes' : 'all pixels'}; ${s.glRenderer}`);
  for (const cand of files.slice(1)) {
    const t0 = Date.now();
    try {
      const r = await session.compare(files[0], cand, { png });
      report.candidates.push({ file: path.resolve(cand), ...r });
      console.log(`${path.basename(cand).padEnd(32)} triangles ${String(r.triangles.candidate).padStart(7)} ` +
                  `(original ${r.triangles.original})  psnr ${fmt(r.psnr)} dB  mean ${fmt(r.meanPsnr)}  ` +
                  `min ${fmt(r.minPsnr)}  IoU ${r.iou.toFixed(4)}  [${((Date.now() - t0) / 1000).toFixed(1)} s]`);
      console.log(`  per view psnr: ${r.views.map((v) => fmt(v.psnr)).join(' ')}`);
      console.log(`  per view IoU:  ${r.views.map((v) => v.iou.toFixed(3)).join(' ')}`);
    } catch (e) {
      code = 1;
      report.candidates.push({ file: path.resolve(cand), error: String(e.message || e) });
      console.log(`${path.basename(cand)}: ERROR ${e.message || e}`);
    }
  }
} finally {
  await session.close();
}
if (jsonOut) fs.writeFileSync(jsonOut, JSON.stringify(report, null, 1));
if (png) console.log(`images in ${path.resolve(png)}`);
process.exit(code);
