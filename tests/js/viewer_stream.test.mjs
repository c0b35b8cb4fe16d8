// Browser test of the viewer's stream mode (web/viewer/viewer.js `?stream`, issue 21) against the
// real pdemesh-server: a finished torus job opened with ?stream draws every level from the one
// /stream download (each level refined on the same mesh as its bytes arrive), downloads no level
// file, and the level counts are the manifest's. Exit 77 (skip) without chromium or playwright-core.
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..');
const binaryDir = process.env.PDEMESH_BINARY_DIR || path.join(sourceDir, 'build');
const chromiumPath = process.env.PDEMESH_CHROMIUM || '/usr/bin/chromium';
const serverExe = path.join(binaryDir, 'pdemesh-server');
const sample = path.join(sourceDir, 'tests', 'data', 'torus.glb');

const require = createRequire(path.join(sourceDir, 'web', 'package.json'));
let chromium;
try {
  ({ chromium } = require('playwright-core'));
} catch {
  console.log('SKIP: web/node_modules has no playwright-core');
  process.exit(77);
}
if (!fs.existsSync(chromiumPath)) {
  console.log(`SKIP: no chromium at ${chromiumPath}`);
  process.exit(77);
}
if (!fs.existsSync(serverExe)) {
  console.error(`FAIL: ${serverExe} is missing (build pdemesh-server)`);
  process.exit(1);
}

let failures = 0;
function check(ok, what, detail = '') {
  if (ok) console.log(`ok: ${what}`);
  else {
    ++failures;
    console.error(`FAIL: ${what}${detail ? ` (${detail})` : ''}`);
  }
}

const dataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-viewer-stream-'));
let server = null;
process.on('exit', () => {
  if (server && server.exitCode === null) server.kill('SIGKILL');
  fs.rmSync(dataDir, { recursive: true, force: true });
});
const base = await new Promise((resolve, reject) => {
  server = spawn(serverExe, ['--listen', '127.0.0.1:0', '--data', dataDir, '--workers', '1',
                             '--web-root', path.join(sourceDir, 'web')], { stdio: ['ignore', 'ignore', 'pipe'] });
  let log = '';
  const timer = setTimeout(() => reject(new Error(`server did not start:\n${log}`)), 20000);
  server.stderr.on('data', (chunk) => {
    log += chunk.toString();
    const m = log.match(/pdemesh-server listening on (http:\/\/[^\s]+)/);
    if (m) {
      clearTimeout(timer);
      resolve(m[1].replace(/\/$/, ''));
    }
  });
  server.on('exit', (code, signal) => reject(new Error(`server exited (${code ?? signal}):\n${log}`)));
});

const created = await fetch(`${base}/v1/jobs?levels=3&fit=normal`, {
  method: 'POST', body: fs.readFileSync(sample), headers: { 'Content-Type': 'model/gltf-binary' },
});
const job = await created.json();
let manifest = null;
for (let i = 0; i < 2400 && !manifest; i++) {
  const doc = await (await fetch(`${base}/v1/jobs/${job.id}`)).json();
  if (doc.status === 'succeeded') manifest = doc.manifest;
  else if (doc.status === 'failed' || doc.status === 'canceled') throw new Error(`job ${doc.status}`);
  else await new Promise((r) => setTimeout(r, 100));
}
check(manifest && manifest.stream && manifest.stream.url === `/v1/jobs/${job.id}/stream`, 'the manifest names the stream');

const browser = await chromium.launch({
  executablePath: chromiumPath, headless: true,
  args: ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--no-first-run'],
});
try {
  const page = await browser.newPage({ viewport: { width: 800, height: 600 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  const fetched = [];
  page.on('request', (r) => fetched.push(new URL(r.url()).pathname));
  await page.goto(`${base}/viewer/?job=${job.id}&stream`);
  await page.waitForSelector('body[data-complete="true"]', { timeout: 120000 }).catch(() => {});
  const s = await page.evaluate(() => JSON.parse(JSON.stringify(window.pdemeshViewer)));
  check(s.complete, 'every level drawn', JSON.stringify(s.error));
  check(s.levelsShown.map((l) => l.triangles).join(',') === manifest.levels.map((l) => l.faces).join(','),
        'the levels drawn are the manifest\'s', s.levelsShown.map((l) => l.triangles).join(','));
  check(Object.values(s.levelSources).every((src) => src === 'stream'), 'every level came from the stream');
  check(s.levelsShown.every((l, k) => l.bytes === manifest.levels[k].stream_end),
        'each level was drawn from its stream prefix', s.levelsShown.map((l) => l.bytes).join(','));
  check(s.bytesDownloaded === manifest.stream.bytes, 'one download of the stream', `${s.bytesDownloaded} vs ${manifest.stream.bytes}`);
  check(!fetched.some((p) => p.includes('/levels/')), 'no level file fetched', fetched.filter((p) => p.includes('/levels/')).join(' '));
  check(errors.length === 0, 'no page errors', errors.join('; '));
} finally {
  await browser.close();
}
if (failures) process.exit(1);
console.log('viewer stream: ok');
// The server child and its pipes keep the event loop alive: end explicitly (the exit hook kills it).
process.exit(0);
