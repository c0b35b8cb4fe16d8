// The viewer's stream decoder (web/viewer/stream_decoder.js) against the C++ one (`pdemesh
// decode`): on bunny_hr levels 0-5 (the sample model without the shared data) the faces are the
// same and the positions the same doubles (compared as the float32 the PLY files hold); a stream fed
// in chunks hands out each level exactly when its manifest `stream_end` has arrived; damaged bytes
// throw the C++ codes. Then the decode time of the whole stream in headless chromium (target:
// <= 100 ms for bunny_hr level 5), printed and checked.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import { pathToFileURL } from 'node:url';

const binaryDir = process.env.PDEMESH_BINARY_DIR || path.resolve('build');
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve('.');
const shared = process.env.PDEMESH_SHARED_DATA || path.join(sourceDir, '..', 'shared', 'data');
const cli = path.join(binaryDir, 'pdemesh');
const chromiumPath = process.env.PDEMESH_CHROMIUM || '/usr/bin/chromium';
const decoderPath = path.join(sourceDir, 'web', 'viewer', 'stream_decoder.js');
const { StreamDecoder, decodeStream } = await import(pathToFileURL(decoderPath).href);

let failures = 0;
const fail = (m) => {
  failures++;
  console.error(`FAIL: ${m}`);
};
if (!fs.existsSync(cli)) {
  console.error(`FAIL: ${cli} is missing (build pdemesh)`);
  process.exit(1);
}

const bunny = path.join(shared, 'original', 'stanford-bunny', 'bunny_hr.obj');
const haveBunny = fs.existsSync(bunny);
const input = haveBunny ? bunny : path.join(sourceDir, 'tests', 'data', 'torus.glb');
const finest = haveBunny ? 5 : 3;
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-stream-js-'));
try {
  const out = path.join(tmp, 'out');
  const args = ['remesh', input, '-o', out, '--levels', String(finest), '--quiet', '--no-metrics'];
  if (haveBunny) args.push('--base-faces', '200');
  execFileSync(cli, args, { stdio: 'inherit' });
  const manifest = JSON.parse(fs.readFileSync(path.join(out, 'manifest.json'), 'utf8'));
  const bytes = new Uint8Array(fs.readFileSync(path.join(out, manifest.stream.file)));

  // Whole stream: every level against `pdemesh decode --level K`.
  const decoded = decodeStream(bytes);
  if (decoded.levels.length !== finest + 1) fail(`decoded ${decoded.levels.length} levels, expected ${finest + 1}`);
  for (const level of decoded.levels) {
    const ply = path.join(tmp, `l${level.level}.ply`);
    execFileSync(cli, ['decode', path.join(out, manifest.stream.file), '--level', String(level.level), '-o', ply], { stdio: 'ignore' });
    const ref = readPly(fs.readFileSync(ply));
    if (ref.faces.length !== level.indices.length || ref.faces.some((v, i) => v !== level.indices[i]))
      fail(`level ${level.level}: faces differ from the C++ decoder's`);
    let mismatched = 0;
    for (let i = 0; i < ref.positions.length; i++) if (Math.fround(level.positions[i]) !== ref.positions[i]) mismatched++;
    if (ref.positions.length !== level.positions.length || mismatched > 0)
      fail(`level ${level.level}: ${mismatched} of ${ref.positions.length} coordinates differ from the C++ decoder's`);
    if (level.vertices !== manifest.levels[level.level].vertices || level.faces !== manifest.levels[level.level].faces)
      fail(`level ${level.level}: counts differ from the manifest`);
  }
  console.log(`JS decoder matches pdemesh decode on levels 0-${finest} (${bytes.length} bytes)`);

  // Fed in chunks: each level appears once the bytes up to its stream_end are in.
  const d = new StreamDecoder();
  const chunk = 997;
  for (let at = 0; at < bytes.length; at += chunk) {
    const end = Math.min(bytes.length, at + chunk);
    for (const level of d.push(bytes.subarray(at, end))) {
      const want = manifest.levels[level.level].stream_end;
      if (!(want <= end && want > at)) fail(`level ${level.level} appeared after byte ${end}, its stream_end is ${want}`);
    }
  }
  if (!d.complete) fail('chunked decode did not complete');

  // Damage: the C++ decoder's codes.
  const expectCode = (label, b, code) => {
    try {
      decodeStream(b);
      fail(`${label}: decoded`);
    } catch (e) {
      if (e.code !== code) fail(`${label}: ${e.code || e.message}, expected ${code}`);
    }
  };
  const flipped = bytes.slice();
  flipped[manifest.levels[0].stream_end + 10] ^= 4;
  expectCode('flipped bit', flipped, 'stream_checksum_mismatch');
  const magic = bytes.slice();
  magic[1] = 0;
  expectCode('bad magic', magic, 'stream_bad_magic');
  expectCode('header only', bytes.slice(0, 20), 'stream_truncated');
  expectCode('trailing', new Uint8Array([...bytes, 0]), 'stream_trailing_bytes');

  // Decode time in headless chromium.
  let chromium = null;
  try {
    ({ chromium } = createRequire(import.meta.url)('playwright-core'));
  } catch {
    chromium = null;
  }
  if (!chromium || !fs.existsSync(chromiumPath)) {
    console.log('SKIP (timing): no chromium or playwright-core');
  } else {
    const browser = await chromium.launch({ executablePath: chromiumPath, args: ['--no-sandbox'] });
    try {
      const page = await browser.newPage();
      const source = fs.readFileSync(decoderPath, 'utf8').replace(/^export /gm, '');
      await page.addScriptTag({ content: `${source}\nwindow.decodeStream = decodeStream;` });
      const runs = 15;
      const times = await page.evaluate(([b64, n]) => {
        const bin = atob(b64);
        const b = new Uint8Array(bin.length);
        for (let i = 0; i < bin.length; i++) b[i] = bin.charCodeAt(i);
        const t = [];
        for (let run = 0; run < n; run++) {
          const t0 = performance.now();
          window.decodeStream(b);
          t.push(performance.now() - t0);
        }
        return t;
      }, [Buffer.from(bytes).toString('base64'), runs]);
      times.sort((a, b) => a - b);
      const ms = times[0];
      const median = times[runs >> 1];
      console.log(`chromium: decoding ${bytes.length} bytes to level ${finest} (${decoded.levels[finest].vertices} vertices) takes ${ms.toFixed(1)} ms best, ${median.toFixed(1)} ms median of ${runs}`);
      // The target holds on an idle machine; on a loaded one (several builds on the two cores) the
      // check only guards against a regression of several times.
      const load = os.loadavg()[0] / os.cpus().length;
      const limit = load < 1 ? 100 : 300;
      console.log(`load ${os.loadavg()[0].toFixed(2)} (${load.toFixed(2)} per core): limit ${limit} ms`);
      if (haveBunny && ms > limit) fail(`decode took ${ms.toFixed(1)} ms in chromium (target <= 100 ms, limit here ${limit})`);
    } finally {
      await browser.close();
    }
  }
} finally {
  fs.rmSync(tmp, { recursive: true, force: true });
}

// Binary little-endian PLY as pdemesh writes it: float x y z, uchar-count int faces.
function readPly(buf) {
  const head = buf.indexOf('end_header\n');
  const header = buf.subarray(0, head).toString('latin1');
  const nv = Number(/element vertex (\d+)/.exec(header)[1]);
  const nf = Number(/element face (\d+)/.exec(header)[1]);
  let at = head + 'end_header\n'.length;
  const positions = new Float32Array(nv * 3);
  for (let i = 0; i < nv * 3; i++, at += 4) positions[i] = buf.readFloatLE(at);
  const faces = new Uint32Array(nf * 3);
  for (let f = 0; f < nf; f++) {
    at += 1;
    for (let c = 0; c < 3; c++, at += 4) faces[3 * f + c] = buf.readInt32LE(at);
  }
  return { positions, faces };
}

if (failures > 0) process.exit(1);
console.log('stream decoder: ok');
