// Browser test of the progressive viewer (web/viewer) against the real pdemesh-server: headless
// Debian chromium driven by playwright-core uploads the bundled torus through the page's form,
// waits for the page's own signal that each level was drawn, checks the counts it reports against
// the server's manifest, that pixels were drawn, that the wireframe shows the 1-to-4 split, and the
// error paths (unknown job, failed job, refused upload). Screenshots go to the build folder.
// Exit 77 (skip) without chromium or playwright-core. Set PDEMESH_VIEWER_DOCS_SCREENSHOT=FILE to
// also write the wireframe screenshot used by the README.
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
const shotDir = path.join(binaryDir, 'viewer-screenshots');
const LEVELS = 3;
// The pipeline on the torus takes seconds; this bounds a stuck page, not a slow machine.
const JOB_TIMEOUT_MS = 240000;
const BACKGROUND = [0xe9, 0xec, 0xf1];  // scene background of viewer.js
const NEW_EDGE = [0xe0, 0x79, 0x2a];    // colour of the edges the 1-to-4 split adds

const require = createRequire(path.join(sourceDir, 'web', 'package.json'));
let chromium;
try {
  ({ chromium } = require('playwright-core'));
} catch {
  console.log('SKIP: web/node_modules has no playwright-core (run scripts/setup.sh)');
  process.exit(77);
}
if (!fs.existsSync(chromiumPath)) {
  console.log(`SKIP: no chromium at ${chromiumPath}`);
  process.exit(77);
}
for (const f of [serverExe, sample]) {
  if (!fs.existsSync(f)) {
    console.error(`FAIL: ${f} is missing (build pdemesh-server)`);
    process.exit(1);
  }
}

let failures = 0;
const t0 = Date.now();
const elapsed = () => `${((Date.now() - t0) / 1000).toFixed(1)} s`;
function check(ok, what, detail = '') {
  if (ok) console.log(`ok: ${what} [${elapsed()}]`);
  else {
    ++failures;
    console.error(`FAIL: ${what}${detail ? ` (${detail})` : ''}`);
  }
  return ok;
}

// ---- the server ------------------------------------------------------------------------------

const dataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-viewer-'));
let server = null;
function stopServer() {
  if (server && server.exitCode === null && server.signalCode === null) server.kill('SIGKILL');
}
process.on('exit', () => {
  stopServer();
  fs.rmSync(dataDir, { recursive: true, force: true });
});

function startServer() {
  return new Promise((resolve, reject) => {
    server = spawn(serverExe, ['--listen', '127.0.0.1:0', '--data', dataDir, '--workers', '1',
                               '--web-root', path.join(sourceDir, 'web'), '--enable-test-hooks'],
                   { stdio: ['ignore', 'ignore', 'pipe'] });
    let log = '';
    const timer = setTimeout(() => reject(new Error(`server did not start:\n${log}`)), 20000);
    server.stderr.on('data', (chunk) => {
      log += chunk.toString();
      const m = log.match(/pdemesh-server listening on (http:\/\/[^\s]+)/);
      if (m) {
        clearTimeout(timer);
        resolve(m[1].replace(/\/$/, ''));
      }
      if (log.length > 1 << 20) log = log.slice(-4096);
    });
    server.on('exit', (code, signal) => {
      clearTimeout(timer);
      reject(new Error(`server exited (${code ?? signal}):\n${log}`));
    });
  });
}

// ---- pixels ----------------------------------------------------------------------------------

// Decodes a PNG with the browser's image decoder and counts pixels that differ from the
// background, and pixels close to the split-edge colour.
async function countPixels(page, png) {
  return page.evaluate(async ({ b64, bg, edge }) => {
    const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
    const bitmap = await createImageBitmap(new Blob([bytes], { type: 'image/png' }));
    const c = new OffscreenCanvas(bitmap.width, bitmap.height);
    const ctx = c.getContext('2d');
    ctx.drawImage(bitmap, 0, 0);
    const d = ctx.getImageData(0, 0, bitmap.width, bitmap.height).data;
    let drawn = 0;
    let edgeColoured = 0;
    const near = (i, rgb, tol) => Math.abs(d[i] - rgb[0]) <= tol && Math.abs(d[i + 1] - rgb[1]) <= tol &&
                                  Math.abs(d[i + 2] - rgb[2]) <= tol;
    for (let i = 0; i < d.length; i += 4) {
      if (!near(i, bg, 12)) ++drawn;
      if (near(i, edge, 40)) ++edgeColoured;
    }
    return { total: bitmap.width * bitmap.height, drawn, edgeColoured };
  }, { b64: png.toString('base64'), bg: BACKGROUND, edge: NEW_EDGE });
}

async function canvasShot(page, name) {
  // Two animation frames: the render requested by the last change is on screen.
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  const png = await page.locator('#canvas').screenshot();
  fs.writeFileSync(path.join(shotDir, name), png);
  return png;
}

// ---- the test --------------------------------------------------------------------------------

let browser = null;
try {
  fs.mkdirSync(shotDir, { recursive: true });
  const base = await startServer();
  console.log(`server at ${base}`);

  // What the mount exposes: the page and three.js, not the rest of node_modules.
  const get = async (p) => (await fetch(base + p)).status;
  check(await get('/viewer/') === 200, 'GET /viewer/ serves the page');
  check(await get('/viewer/vendor/three/build/three.module.js') === 200, 'three.js is served');
  check(await get('/viewer/vendor/three/examples/jsm/libs/draco/gltf/draco_decoder.wasm') === 200,
        'the Draco decoder is served');
  // cpp-httplib's brotli (quality 11) took seconds per load of three.js; gzip is offered instead.
  const enc = (await fetch(`${base}/viewer/vendor/three/build/three.module.js`,
                           { headers: { 'Accept-Encoding': 'br, gzip' } })).headers.get('content-encoding');
  check(enc !== 'br', 'three.js is not brotli-compressed on the fly', String(enc));
  check(await get('/viewer/node_modules/playwright-core/package.json') === 404 &&
        await get('/viewer/vendor/playwright-core/package.json') === 404 &&
        await get('/viewer/package.json') === 404,
        'the rest of web/ (node_modules, package.json) is not served');

  browser = await chromium.launch({
    executablePath: chromiumPath,
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking', '--use-angle=swiftshader',
           '--enable-unsafe-swiftshader', '--disable-component-update', '--disable-sync', '--no-first-run'],
  });
  const page = await browser.newPage({ viewport: { width: 1100, height: 720 } });
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') pageErrors.push(m.text()); });

  // Upload through the form.
  await page.goto(`${base}/viewer/`);
  await page.waitForSelector('body[data-state="upload"]', { timeout: 30000 });
  await page.setInputFiles('#file', sample);
  await page.selectOption('#levels', String(LEVELS));
  await page.click('#submit');
  await page.waitForFunction(() => window.pdemeshViewer.job !== null, null, { timeout: 30000 });
  const jobId = await page.evaluate(() => window.pdemeshViewer.job);
  check(/^[0-9a-f]{32}$/.test(jobId), 'the upload created a job', jobId);
  check(new URL(page.url()).searchParams.get('job') === jobId, 'the address now names the job');

  // Which levels the page had drawn while the job still ran: the coarse one must come first.
  const timeline = [];
  const sampler = setInterval(async () => {
    try {
      timeline.push(await page.evaluate(() => ({
        status: window.pdemeshViewer.status, shown: window.pdemeshViewer.levelsShown.map((s) => s.level),
      })));
    } catch { /* page busy or navigating */ }
  }, 150);
  await page.waitForSelector('body[data-complete="true"]', { timeout: JOB_TIMEOUT_MS }).catch(() => {});
  clearInterval(sampler);
  const signals = await page.evaluate(() => JSON.parse(JSON.stringify(window.pdemeshViewer)));
  if (!check(signals.complete === true, 'the page signals that every level was drawn',
             `state ${signals.state}, error ${JSON.stringify(signals.error)}`)) {
    throw new Error('the happy path did not finish');
  }
  check(signals.levelsShown.map((s) => s.level).join(',') === [...Array(LEVELS + 1).keys()].join(','),
        'levels were drawn coarse to fine, each once', JSON.stringify(signals.levelsShown.map((s) => s.level)));
  check(Object.values(signals.levelSources).every((src) => src === 'event'),
        'the uploading page learned of every level from the SSE level_ready events',
        JSON.stringify(signals.levelSources));
  const earlyDraw = timeline.some((t) => t.shown.length > 0 && t.status !== 'succeeded');
  console.log(`note: a level was drawn before the job finished: ${earlyDraw}` +
              ` (${timeline.length} samples; a fast job can finish before the first download)`);

  // The page's counts against the server's manifest.
  const manifest = await (await fetch(`${base}/v1/jobs/${jobId}/manifest`)).json();
  check(manifest.complete === true && manifest.levels.length === LEVELS + 1, 'the manifest lists every level');
  let bytesSum = 0;
  for (const m of manifest.levels) {
    const s = signals.levelsShown.find((x) => x.level === m.level);
    if (!check(!!s, `level ${m.level} was shown`)) continue;
    check(s.triangles === m.faces, `level ${m.level}: the page drew the manifest's ${m.faces} triangles`,
          `page ${s.triangles}`);
    check(s.vertices === m.vertices, `level ${m.level}: the page has the manifest's ${m.vertices} vertices`,
          `page ${s.vertices}`);
    check(s.bytes === m.bytes, `level ${m.level}: ${m.bytes} bytes downloaded`, `page ${s.bytes}`);
    if (m.level > 0) {
      const prev = manifest.levels.find((x) => x.level === m.level - 1);
      check(prev && m.faces === 4 * prev.faces, `level ${m.level} has 4x the faces of level ${m.level - 1}`);
    }
    bytesSum += m.bytes;
  }
  check(signals.bytesDownloaded === bytesSum, 'the page counts every downloaded byte',
        `${signals.bytesDownloaded} vs ${bytesSum}`);
  const finest = manifest.levels[manifest.levels.length - 1];
  const panel = await page.evaluate(() => ({
    level: document.getElementById('s-level').textContent,
    triangles: document.getElementById('s-triangles').textContent,
    hausdorff: document.getElementById('s-hausdorff').textContent,
  }));
  check(panel.level === String(finest.level) &&
        panel.triangles.replace(/,/g, '') === String(finest.faces), 'the panel shows the finest level',
        JSON.stringify(panel));
  check(finest.hausdorff_percent == null ? panel.hausdorff === 'not measured'
                                         : panel.hausdorff.startsWith(finest.hausdorff_percent.toPrecision(3)),
        'the panel shows the manifest\'s Hausdorff figure', `${panel.hausdorff} vs ${finest.hausdorff_percent}`);

  // Pixels: the torus covers part of the canvas; with the wireframe on, split edges appear.
  const plain = await countPixels(page, await canvasShot(page, 'viewer-level3.png'));
  check(plain.drawn > 0.03 * plain.total && plain.drawn < 0.97 * plain.total,
        'the shaded level covers part of the canvas', `${plain.drawn} of ${plain.total} pixels`);
  await page.click('#wireframe');
  await page.waitForSelector('body[data-wireframe="on"]', { timeout: 10000 });
  const wirePng = await canvasShot(page, 'viewer-level3-wireframe.png');
  const wire = await countPixels(page, wirePng);
  const classes = await page.evaluate(() => window.pdemeshViewer.wireframeClasses);
  check(classes[LEVELS] === 'split', 'level 3 vertices were matched to level 2 (1-to-4 classes)',
        JSON.stringify(classes));
  check(wire.edgeColoured > plain.edgeColoured + 200, 'the wireframe draws the split edges',
        `${plain.edgeColoured} -> ${wire.edgeColoured} pixels of the split colour`);

  // The slider steps back; the panel follows.
  await page.$eval('#level-slider', (el) => { el.value = '1'; el.dispatchEvent(new Event('input')); });
  await page.waitForSelector('body[data-level-drawn="1"]', { timeout: 10000 });
  const level1 = manifest.levels.find((x) => x.level === 1);
  const tri1 = await page.evaluate(() => document.getElementById('s-triangles').textContent.replace(/,/g, ''));
  check(tri1 === String(level1.faces), 'the slider shows level 1 with its triangle count', tri1);
  const wire1 = await countPixels(page, await canvasShot(page, 'viewer-level1-wireframe.png'));
  check(wire1.edgeColoured > 50 && wire1.drawn > 0.03 * wire1.total, 'level 1 drawn with its split edges',
        JSON.stringify(wire1));
  // The "original" toggle: the upload (GET /v1/jobs/{id}/input) instead of the level, same camera.
  const jobDoc = await (await fetch(`${base}/v1/jobs/${jobId}`)).json();
  const cameraOf = () => page.evaluate(() => window.pdemeshViewerCamera && window.pdemeshViewerCamera());
  const cameraBefore = await cameraOf();
  const inputRequests = [];
  page.on('request', (r) => { if (r.url().endsWith(`/v1/jobs/${jobId}/input`)) inputRequests.push(r.url()); });
  await page.click('#original');
  await page.waitForSelector('body[data-original="shown"]', { timeout: 30000 }).catch(() => {});
  const original = await page.evaluate(() => window.pdemeshViewer.original);
  check(original && original.state === 'shown', 'the original toggle shows the upload', JSON.stringify(original));
  check(inputRequests.length === 1, 'the page fetched the job\'s /input once', JSON.stringify(inputRequests));
  check(original && original.bytes === jobDoc.input.bytes && original.triangles === jobDoc.input.faces,
        `the original drawn is the upload (${jobDoc.input.faces} triangles, ${jobDoc.input.bytes} bytes)`,
        JSON.stringify(original));
  check(JSON.stringify(await cameraOf()) === JSON.stringify(cameraBefore), 'from the same camera');
  const originalPixels = await countPixels(page, await canvasShot(page, 'viewer-original.png'));
  check(originalPixels.drawn > 0.03 * originalPixels.total && originalPixels.edgeColoured < 50,
        'the original covers part of the canvas, without the level\'s wireframe', JSON.stringify(originalPixels));
  await page.click('#original');
  await page.waitForSelector('body[data-original="hidden"]', { timeout: 10000 }).catch(() => {});
  check(await page.evaluate(() => document.body.dataset.original === 'hidden' && window.pdemeshViewer.levelDrawn === 1),
        'toggled off, the level is back');
  await page.click('#original');
  await page.waitForSelector('body[data-original="shown"]', { timeout: 10000 }).catch(() => {});
  check(inputRequests.length === 1, 'showing the original again downloads nothing', JSON.stringify(inputRequests));
  await page.click('#original');
  await page.waitForSelector('body[data-original="hidden"]', { timeout: 10000 }).catch(() => {});
  if (process.env.PDEMESH_VIEWER_DOCS_SCREENSHOT) {
    await page.$eval('#level-slider', (el) => { el.value = '2'; el.dispatchEvent(new Event('input')); });
    await page.waitForSelector('body[data-level-drawn="2"]', { timeout: 10000 });
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    await page.screenshot({ path: process.env.PDEMESH_VIEWER_DOCS_SCREENSHOT });
  }
  check(pageErrors.length === 0, 'no script errors on the page', pageErrors.join(' | '));

  // The same job opened by its address (finished: levels come from the manifest).
  const again = await browser.newPage({ viewport: { width: 900, height: 600 } });
  await again.goto(`${base}/viewer/?job=${jobId}`);
  await again.waitForSelector('body[data-complete="true"]', { timeout: 60000 }).catch(() => {});
  const againSignals = await again.evaluate(() => JSON.parse(JSON.stringify(window.pdemeshViewer)));
  const shownAgain = againSignals.levelsShown.map((s) => s.triangles);
  check(shownAgain.join(',') === manifest.levels.map((l) => l.faces).join(',') &&
        Object.values(againSignals.levelSources).every((src) => src === 'manifest'),
        'a finished job opened by its address shows every level from the manifest',
        `${shownAgain.join(',')} ${JSON.stringify(againSignals.levelSources)}`);
  await again.close();

  // A textured job (issue 16): every level drawn with its baked material, each texture file fetched
  // once for all levels, the checkerboard visible. Noted, not failed, when the pipeline did not bake.
  const checker = path.join(sourceDir, 'tests', 'data', 'appearance', 'checker_sphere.glb');
  const texRes = await fetch(`${base}/v1/jobs?levels=2`, {
    method: 'POST', body: fs.readFileSync(checker), headers: { 'Content-Type': 'model/gltf-binary' },
  });
  const texJob = await texRes.json();
  check(texRes.status === 202, 'the textured asset was accepted', String(texRes.status));
  const tex = await browser.newPage({ viewport: { width: 900, height: 600 } });
  tex.on('pageerror', (e) => pageErrors.push(String(e)));
  tex.on('console', (m) => { if (m.type() === 'error') pageErrors.push(m.text()); });
  await tex.goto(`${base}/viewer/?job=${texJob.id}`);
  await tex.waitForSelector('body[data-complete="true"]', { timeout: JOB_TIMEOUT_MS }).catch(() => {});
  const texManifest = await (await fetch(`${base}/v1/jobs/${texJob.id}/manifest`)).json();
  const texSignals = await tex.evaluate(() => JSON.parse(JSON.stringify(window.pdemeshViewer)));
  check(texSignals.complete === true, 'the textured job\'s levels were all drawn', `state ${texSignals.state}`);
  if (texManifest.textures && texManifest.textures.length) {
    check(texSignals.levelsShown.every((l) => l.textured && l.maps.includes('map')),
          'every level is drawn with its base-colour texture', JSON.stringify(texSignals.levelsShown.map((l) => l.maps)));
    const named = new Set(texManifest.textures.map((t) => t.file));
    const fetched = Object.entries(texSignals.textureFetches);
    check(fetched.length > 0 && fetched.every(([f, n]) => named.has(f) && n === 1),
          'each texture file the levels name was fetched once, for all levels', JSON.stringify(texSignals.textureFetches));
    const levelBytes = texManifest.levels.reduce((a, l) => a + l.bytes, 0);
    const textureBytes = texManifest.textures.filter((t) => texSignals.textureFetches[t.file])
      .reduce((a, t) => a + t.bytes, 0);
    check(texSignals.bytesDownloaded === levelBytes + textureBytes,
          `downloaded: levels ${levelBytes} + textures ${textureBytes} bytes`, String(texSignals.bytesDownloaded));
    for (const l of texManifest.levels) {
      const s = texSignals.levelsShown.find((x) => x.level === l.level);
      check(s && s.vertices === l.vertices && s.triangles === l.faces,
            `textured level ${l.level}: the manifest's ${l.vertices} vertices (welded at chart seams) and ${l.faces} triangles`,
            JSON.stringify(s));
    }
    // The checkerboard: many dark and many light pixels on the sphere, not a flat grey.
    await tex.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    const shot = await tex.locator('#canvas').screenshot();
    fs.writeFileSync(path.join(shotDir, 'viewer-textured.png'), shot);
    const tones = await tex.evaluate(async (b64) => {
      const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
      const bitmap = await createImageBitmap(new Blob([bytes], { type: 'image/png' }));
      const c = new OffscreenCanvas(bitmap.width, bitmap.height);
      const ctx = c.getContext('2d');
      ctx.drawImage(bitmap, 0, 0);
      const d = ctx.getImageData(0, 0, bitmap.width, bitmap.height).data;
      let dark = 0, light = 0;
      for (let i = 0; i < d.length; i += 4) {
        const y = 0.3 * d[i] + 0.59 * d[i + 1] + 0.11 * d[i + 2];
        if (y < 60) ++dark;
        else if (y > 150 && !(d[i] === 0xe9 && d[i + 1] === 0xec)) ++light;
      }
      return { dark, light, total: bitmap.width * bitmap.height };
    }, shot.toString('base64'));
    check(tones.dark > 0.02 * tones.total && tones.light > 0.02 * tones.total,
          'the textured level shows the checkerboard (dark and light texels)', JSON.stringify(tones));
  } else {
    console.log('note: the pipeline did not bake checker_sphere.glb (no textures): textured drawing not checked');
  }
  await tex.close();

  // Error paths.
  const errorOf = async (url) => {
    const p = await browser.newPage();
    await p.goto(url);
    await p.waitForSelector('body[data-state="error"]', { timeout: 60000 }).catch(() => {});
    const out = await p.evaluate(() => ({
      state: window.pdemeshViewer.state, error: window.pdemeshViewer.error,
      text: document.getElementById('message').textContent,
      visible: !document.getElementById('message').hidden,
    }));
    return { page: p, ...out };
  };
  const unknown = await errorOf(`${base}/viewer/?job=0123456789abcdef0123456789abcdef`);
  check(unknown.state === 'error' && unknown.visible && /Unknown job/.test(unknown.text) &&
        /no job/i.test(unknown.text), 'an unknown job id gets an understandable message', unknown.text);
  console.log(`  page says: ${unknown.text.replace(/\n/g, ' / ')}`);
  await unknown.page.close();
  const malformed = await errorOf(`${base}/viewer/?job=not-a-job`);
  check(malformed.state === 'error' && /Unknown job/.test(malformed.text), 'a malformed job id too', malformed.text);
  await malformed.page.close();

  // A job whose worker crashes (test hook): the page shows the job's own problem detail.
  const crashRes = await fetch(`${base}/v1/jobs?levels=1`, {
    method: 'POST', body: fs.readFileSync(sample),
    headers: { 'Content-Type': 'model/gltf-binary', 'X-Pdemesh-Test-Hook': 'crash' },
  });
  const crashJob = await crashRes.json();
  check(crashRes.status === 202, 'the crashing job was accepted', String(crashRes.status));
  const failed = await errorOf(`${base}/viewer/?job=${crashJob.id}`);
  const failedDoc = await (await fetch(`${base}/v1/jobs/${crashJob.id}`)).json();
  check(failedDoc.status === 'failed' && failedDoc.error && failedDoc.error.detail, 'the server failed that job',
        failedDoc.status);
  check(failed.state === 'error' && /The job failed/.test(failed.text) &&
        failed.text.includes(failedDoc.error?.detail ?? '\u0000'),
        'a failed job shows its problem detail', failed.text);
  console.log(`  page says: ${failed.text.replace(/\n/g, ' / ')}`);
  await failed.page.close();

  // A refused upload: the server's reason, as the server gives it to any client.
  const junk = path.join(dataDir, 'not-a-model.glb');
  fs.writeFileSync(junk, Buffer.from('this is not a glTF binary file, just text'.repeat(8)));
  const refusedRes = await fetch(`${base}/v1/jobs?levels=1`, {
    method: 'POST', body: fs.readFileSync(junk), headers: { 'Content-Type': 'model/gltf-binary' },
  });
  const refusedDoc = await refusedRes.json();
  check(refusedRes.status >= 400 && refusedRes.status < 500 && refusedDoc.detail, 'the server refuses junk',
        String(refusedRes.status));
  const up = await browser.newPage();
  await up.goto(`${base}/viewer/`);
  await up.waitForSelector('body[data-state="upload"]', { timeout: 30000 });
  // This one arrives by drag and drop onto the form.
  const dropped = await up.evaluateHandle((bytes) => {
    const dt = new DataTransfer();
    dt.items.add(new File([new Uint8Array(bytes)], 'not-a-model.glb', { type: 'model/gltf-binary' }));
    return dt;
  }, [...fs.readFileSync(junk)]);
  await up.dispatchEvent('#drop', 'drop', { dataTransfer: dropped });
  check(await up.evaluate(() => !document.getElementById('submit').disabled &&
                                document.getElementById('drop-text').textContent.includes('not-a-model.glb')),
        'a dropped file is taken by the form');
  await up.click('#submit');
  await up.waitForSelector('body[data-state="error"]', { timeout: 30000 }).catch(() => {});
  const refusedText = await up.evaluate(() => document.getElementById('message').textContent);
  check(/refused the upload/.test(refusedText) && refusedText.includes(refusedDoc.detail),
        'a refused upload shows the server\'s reason', refusedText);
  console.log(`  page says: ${refusedText.replace(/\n/g, ' / ')}`);
  await up.close();
} catch (err) {
  ++failures;
  console.error(`FAIL: ${err.stack || err}`);
} finally {
  if (browser) await browser.close().catch(() => {});
  stopServer();
}
console.log(failures ? `${failures} check(s) failed` : 'all viewer checks passed');
console.log(`screenshots in ${shotDir}`);
process.exit(failures ? 1 : 0);
