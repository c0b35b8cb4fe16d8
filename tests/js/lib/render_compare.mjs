// Render check of issue 16: does a remeshed asset look like the original in a web viewer?
// Both assets are drawn by three.js (GLTFLoader + DRACOLoader, as the project's viewer does; also
// MeshoptDecoder for gltfpack -c output, and bare .drc files with a plain material) in headless
// Debian chromium, from the same cameras, lights and resolution, and compared per view:
//
// - cameras: `views` directions spread evenly over the sphere (Fibonacci lattice), all looking at
//   the centre of the ORIGINAL's bounding box from a distance at which the sphere about that centre
//   through its farthest vertex just fits the field of view; the candidate is seen from the same
//   places (instanced meshes and skinning are not taken into account for the frame);
// - lights: a hemisphere light plus a key light from above-left of each camera ('studio', the kind
//   of light web/viewer uses), or three.js's RoomEnvironment as image-based light plus a weaker key
//   light ('room', for metals); no tone mapping, sRGB output;
// - images: `size` x `size` pixels, each the mean of supersample^2 samples (edges are not aliased
//   noise), on the project viewer's background colour (so a silhouette error costs what it costs a
//   person looking at the viewer);
// - psnr: RGB PSNR in dB (peak 255) over the pixels that either asset covers (region 'union'; a
//   pixel counts if any of its samples is covered) or over the whole image (region 'all'). Over
//   views, `meanPsnr` is the mean of the per-view dB values, `psnr` pools the squared errors of all
//   views (the stricter one, and what ../shared/tools/renderjudge calls psnr; the tests assert it).
//   Identical images give PSNR_CAP;
// - iou: silhouette intersection over union of the coverage masks at sample resolution (geometry
//   only; a coverage pass draws every surface, both sides, ignoring alpha).
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import { encodePng } from './png.mjs';
import { PSNR_CAP, pixelCoverage, psnrOf, summarize, viewFigures } from './render_metrics.mjs';

export { PSNR_CAP, psnrOf, summarize, viewFigures };

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..', '..');
export const VIEWER_BACKGROUND = [0xe9, 0xec, 0xf1];  // web/viewer/viewer.js scene background
export const DEFAULTS = Object.freeze({
  views: 8, size: 256, supersample: 2, fov: 30, lighting: 'studio', region: 'union',
  background: VIEWER_BACKGROUND, timeoutMs: 60000,
  chromium: process.env.PDEMESH_CHROMIUM || '/usr/bin/chromium',
});

const ORIGIN = 'http://render-check.test';
const MIME = { '.html': 'text/html', '.js': 'text/javascript', '.mjs': 'text/javascript', '.wasm': 'application/wasm',
               '.json': 'application/json', '.glb': 'model/gltf-binary', '.gltf': 'model/gltf+json',
               '.png': 'image/png', '.jpg': 'image/jpeg', '.jpeg': 'image/jpeg' };
const PAGE = `<!doctype html><html><head><meta charset="utf-8"><title>render check</title>
<script type="importmap">{"imports":{"three":"/three/build/three.module.js","three/addons/":"/three/examples/jsm/"}}</script>
</head><body style="margin:0"><script type="module" src="/lib/render_page.mjs"></script></body></html>`;

// playwright-core and three come from web/node_modules, like the other browser tests.
function modules() {
  const require = createRequire(path.join(sourceDir, 'web', 'package.json'));
  const { chromium } = require('playwright-core');
  const threeDir = path.resolve(path.dirname(require.resolve('three')), '..');
  return { chromium, threeDir };
}

// Whether the harness can run here; a reason string when it cannot (callers skip with it).
export function unavailable(options = {}) {
  const exe = options.chromium ?? DEFAULTS.chromium;
  try { modules(); } catch { return 'web/node_modules has no playwright-core or three (run scripts/setup.sh)'; }
  if (!fs.existsSync(exe)) return `no chromium at ${exe}`;
  return null;
}

function inside(dir, file) {
  const rel = path.relative(dir, file);
  return rel !== '' && !rel.startsWith('..') && !path.isAbsolute(rel);
}

const fromBase64 = (s) => new Uint8Array(Buffer.from(s, 'base64'));

function diffImage(a, b, ca, cb, size) {
  const out = new Uint8Array(size * size * 3);
  for (let p = 0; p < size * size; p++) {
    const inRegion = ca[p] || cb[p];
    for (let c = 0; c < 3; c++) {
      out[3 * p + c] = inRegion ? Math.min(255, 4 * Math.abs(a[3 * p + c] - b[3 * p + c])) : 24;
    }
  }
  return out;
}

// One row per view: original | candidate | 4 x |difference| (dark grey outside both silhouettes).
function contactSheet(orig, cand, size, ss) {
  const w = 3 * size, h = orig.length * size;
  const sheet = new Uint8Array(w * h * 3);
  orig.forEach((o, k) => {
    const diff = diffImage(o.rgb, cand[k].rgb, pixelCoverage(o.mask, size, ss), pixelCoverage(cand[k].mask, size, ss), size);
    [o.rgb, cand[k].rgb, diff].forEach((img, col) => {
      for (let y = 0; y < size; y++) {
        sheet.set(img.subarray(y * size * 3, (y + 1) * size * 3), ((k * size + y) * w + col * size) * 3);
      }
    });
  });
  return encodePng(w, h, 3, sheet);
}

export class RenderSession {
  static async open(options = {}) {
    const o = { ...DEFAULTS, ...options };
    const { chromium, threeDir } = modules();
    const browser = await chromium.launch({
      executablePath: o.chromium, headless: true,
      args: ['--no-sandbox', '--disable-gpu', '--disable-background-networking', '--use-angle=swiftshader',
             '--enable-unsafe-swiftshader', '--disable-component-update', '--disable-sync', '--no-first-run'],
    });
    try {
      const page = await browser.newPage({ viewport: { width: 256, height: 256 } });
      const s = new RenderSession(browser, page, o, threeDir);
      await page.route(`${ORIGIN}/**`, (route) => s.serve(route));
      await page.goto(`${ORIGIN}/index.html`);
      await page.waitForFunction(() => window.renderCheckReady === true, null, { timeout: o.timeoutMs });
      s.glRenderer = await page.evaluate(() => window.renderCheck.glRenderer());
      return s;
    } catch (e) {
      await browser.close();
      throw e;
    }
  }

  constructor(browser, page, options, threeDir) {
    this.browser = browser;
    this.page = page;
    this.options = options;
    this.threeDir = threeDir;
    this.files = [];                // asset k is served below /asset/k/ from its own folder
    this.originals = new Map();     // path -> { key, info, frame, images } of originals drawn so far
    this.pageErrors = [];
    page.on('pageerror', (e) => this.pageErrors.push(String(e)));
    page.on('console', (m) => { if (m.type() === 'error') this.pageErrors.push(m.text()); });
  }

  async serve(route) {
    const u = decodeURIComponent(new URL(route.request().url()).pathname);
    let file = null;
    if (u === '/index.html') return route.fulfill({ status: 200, contentType: 'text/html', body: PAGE });
    if (u === '/lib/render_page.mjs' || u === '/lib/render_metrics.mjs') file = path.join(here, path.basename(u));
    else if (u === '/viewer/texture_transform.js') file = path.join(here, '..', '..', '..', 'web', 'viewer', 'texture_transform.js');
    else if (u.startsWith('/three/')) {
      const f = path.join(this.threeDir, u.slice('/three/'.length));
      if (inside(this.threeDir, f)) file = f;
    } else {
      const m = /^\/asset\/(\d+)\/(.+)$/.exec(u);
      const asset = m && this.files[Number(m[1])];
      if (asset) {
        // A .gltf may name buffers and images next to it or below it, nothing else.
        const f = path.resolve(path.dirname(asset), m[2]);
        if (inside(path.dirname(asset), f)) file = f;
      }
    }
    if (!file || !fs.existsSync(file) || !fs.statSync(file).isFile()) return route.fulfill({ status: 404, body: '' });
    return route.fulfill({ status: 200, contentType: MIME[path.extname(file).toLowerCase()] || 'application/octet-stream',
                           body: fs.readFileSync(file) });
  }

  async load(file) {
    const abs = path.resolve(file);
    if (!fs.existsSync(abs)) throw new Error(`no such file: ${abs}`);
    this.files.push(abs);
    const key = this.files.length - 1;
    const url = `/asset/${key}/${encodeURIComponent(path.basename(abs))}`;
    this.pageErrors.length = 0;
    try {
      const info = await this.page.evaluate(([k, u]) => window.renderCheck.load(k, u), [key, url]);
      return { key, info };
    } catch (e) {
      const extra = this.pageErrors.length ? ` (page: ${this.pageErrors.join(' | ')})` : '';
      throw new Error(`three.js could not load ${abs}: ${String(e.message || e).split('\n')[0]}${extra}`);
    }
  }

  // Draws asset `key` from the cameras of `frame`; the images stay in the page under `key`.
  async draw(key, frame) {
    const o = this.options;
    await this.page.evaluate(([k, opt]) => window.renderCheck.render(k, opt), [key, {
      center: frame.center, radius: frame.radius, views: o.views, size: o.size, supersample: o.supersample,
      background: o.background, lighting: o.lighting, fov: o.fov,
    }]);
    await this.page.evaluate((k) => window.renderCheck.unload(k), key);
  }

  async images(key) {
    const views = await this.page.evaluate((k) => window.renderCheck.images(k), key);
    return views.map((v) => ({ rgb: fromBase64(v.rgb), mask: fromBase64(v.mask) }));
  }

  async original(file) {
    const abs = path.resolve(file);
    if (!this.originals.has(abs)) {
      const { key, info } = await this.load(abs);
      if (info.empty) throw new Error(`${abs} draws nothing (empty bounding box)`);
      const frame = { center: info.center, radius: info.radius || 1 };
      await this.draw(key, frame);
      this.originals.set(abs, { key, info, frame, images: null });
    }
    return this.originals.get(abs);
  }

  // { views: [{psnr, iou, pixels}], meanPsnr, psnr, minPsnr, iou, triangles: {original, candidate} }
  // options.png: a folder for the images (per view and a contact sheet), options.prefix their names.
  async compare(originalPath, candidatePath, { png = null, prefix = null } = {}) {
    const o = this.options;
    const orig = await this.original(originalPath);
    const { key, info } = await this.load(candidatePath);
    try {
      await this.draw(key, orig.frame);
      const figures = await this.page.evaluate(([a, b, opt]) => window.renderCheck.figures(a, b, opt),
                                               [orig.key, key, { size: o.size, supersample: o.supersample, region: o.region }]);
      const result = {
        views: figures.map(({ psnr, iou, pixels }) => ({ psnr, iou, pixels })),
        ...summarize(figures),
        triangles: { original: orig.info.triangles, candidate: info.triangles },
      };
      if (png) {
        fs.mkdirSync(png, { recursive: true });
        const name = prefix ?? path.basename(candidatePath).replace(/\.(glb|gltf|drc)$/i, '');
        const write = (f, img) => fs.writeFileSync(path.join(png, f), encodePng(o.size, o.size, 3, img));
        if (!orig.images) {
          orig.images = await this.images(orig.key);
          orig.images.forEach((v, k) => write(`original_v${k}.png`, v.rgb));
        }
        const cand = await this.images(key);
        cand.forEach((v, k) => write(`${name}_v${k}.png`, v.rgb));
        fs.writeFileSync(path.join(png, `${name}_sheet.png`), contactSheet(orig.images, cand, o.size, o.supersample));
      }
      return result;
    } finally {
      await this.page.evaluate((k) => { window.renderCheck.unload(k); window.renderCheck.drop(k); }, key);
    }
  }

  settings() {
    const { views, size, supersample, fov, lighting, region, background } = this.options;
    return { views, size, supersample, fov, lighting, region, background, glRenderer: this.glRenderer };
  }

  async close() {
    await this.browser.close().catch(() => {});
  }
}

// One pair, one browser. For several candidates against one original, keep a RenderSession open:
// the original is drawn once.
export async function compare(originalPath, candidatePath, options = {}) {
  const session = await RenderSession.open(options);
  try {
    return await session.compare(originalPath, candidatePath, options);
  } finally {
    await session.close();
  }
}
