// Contract test: starts the real pdemesh-server and checks its real answers against
// proto/openapi.yaml: every status code is one the document lists for that operation, with a
// listed content type, and every JSON body (and every SSE event's data) validates against the
// document's schema (JSON Schema 2020-12, as OpenAPI 3.1 uses, via ajv).
// Exit 77 (skip) without web/node_modules (ajv, js-yaml); 1 when the server binary is missing.
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..');
const binaryDir = process.env.PDEMESH_BINARY_DIR || path.join(sourceDir, 'build');
const serverExe = path.join(binaryDir, 'pdemesh-server');
const require = createRequire(path.join(sourceDir, 'web', 'package.json'));

let Ajv2020, yaml;
try {
  Ajv2020 = require('ajv/dist/2020').default;
  yaml = require('js-yaml');
} catch {
  console.log('SKIP: web/node_modules has no ajv/js-yaml (run scripts/setup.sh)');
  process.exit(77);
}
if (!fs.existsSync(serverExe)) {
  console.error(`FAIL: ${serverExe} is not built`);
  process.exit(1);
}

const doc = yaml.load(fs.readFileSync(path.join(sourceDir, 'proto', 'openapi.yaml'), 'utf8'));
const ajv = new Ajv2020({ strict: false, allErrors: true });
// Formats are checked where it matters (date-time) by hand; ajv-formats is not a dependency.
ajv.addFormat('date-time', (s) => /^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d+)?Z$/.test(s) && !isNaN(Date.parse(s)));
ajv.addFormat('binary', () => true);
ajv.addSchema({ $id: 'pdemesh', components: { schemas: doc.components.schemas } });
const schema = (name) => ajv.getSchema(`pdemesh#/components/schemas/${name}`);

let failures = 0;
let checks = 0;
function fail(msg) {
  failures += 1;
  console.error(`FAIL: ${msg}`);
}

function resolveRef(obj) {
  if (obj && obj.$ref) {
    const parts = obj.$ref.replace(/^#\//, '').split('/');
    return parts.reduce((o, k) => o[k], doc);
  }
  return obj;
}

// The operation of the document that a concrete method + path is.
function operationFor(method, urlPath) {
  for (const [template, item] of Object.entries(doc.paths)) {
    const re = new RegExp(`^${template.replace(/\{[^}]+\}/g, '[^/]+')}$`);
    if (re.test(urlPath) && item[method.toLowerCase()]) return { template, op: item[method.toLowerCase()] };
  }
  return null;
}

// Checks one real response against the document; returns the parsed JSON body (if any).
async function check(label, method, urlPath, res, bodyText) {
  checks += 1;
  const found = operationFor(method, urlPath.split('?')[0]);
  if (!found) {
    fail(`${label}: ${method} ${urlPath} is not in openapi.yaml`);
    return null;
  }
  const response = resolveRef(found.op.responses[String(res.status)]);
  if (!response) {
    fail(`${label}: ${method} ${found.template} answered ${res.status}, which openapi.yaml does not list`);
    return null;
  }
  const type = (res.headers.get('content-type') || '').split(';')[0].trim();
  if (!response.content) {
    if (bodyText.length) fail(`${label}: ${res.status} has a body but openapi.yaml lists none`);
    return null;
  }
  const media = response.content[type];
  if (!media) {
    fail(`${label}: content type "${type}" is not listed for ${method} ${found.template} ${res.status}`);
    return null;
  }
  for (const [name, h] of Object.entries(response.headers || {})) {
    if (['Location', 'Retry-After', 'ETag', 'Content-Range', 'WWW-Authenticate'].includes(name) && !res.headers.get(name)) {
      fail(`${label}: documented header ${name} is missing`);
    }
    void h;
  }
  if (type !== 'application/json' && type !== 'application/problem+json') return null;
  let body;
  try {
    body = JSON.parse(bodyText);
  } catch {
    fail(`${label}: the ${type} body is not JSON`);
    return null;
  }
  const ref = media.schema && media.schema.$ref;
  if (ref) {
    const validate = ajv.getSchema(`pdemesh${ref}`);
    if (!validate(body)) fail(`${label}: body does not match ${ref}: ${ajv.errorsText(validate.errors)}\n${bodyText.slice(0, 600)}`);
  }
  return body;
}

// ---- start the server -------------------------------------------------------------------------
const dataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-contract-'));
const server = spawn(serverExe, ['--listen', '127.0.0.1:0', '--data', path.join(dataDir, 'data'),
                                 '--workers', '1', '--queue-size', '4', '--enable-test-hooks'],
                     { stdio: ['ignore', 'ignore', 'pipe'] });
let stderr = '';
const port = await new Promise((resolve, reject) => {
  const timer = setTimeout(() => reject(new Error('the server did not start')), 15000);
  server.stderr.on('data', (d) => {
    stderr += d.toString();
    const m = /pdemesh-server listening on http:\/\/127\.0\.0\.1:(\d+)/.exec(stderr);
    if (m) {
      clearTimeout(timer);
      resolve(Number(m[1]));
    }
  });
  server.on('exit', (code) => reject(new Error(`the server exited (${code})`)));
}).catch((e) => {
  console.error(`FAIL: ${e.message}\n${stderr}`);
  process.exit(1);
});
const base = `http://127.0.0.1:${port}`;

async function call(label, method, urlPath, { body, headers } = {}) {
  const res = await fetch(base + urlPath, { method, body, headers });
  const text = Buffer.from(await res.arrayBuffer()).toString('latin1');
  const json = await check(label, method, urlPath, res, res.headers.get('content-type')?.includes('json') ? Buffer.from(text, 'latin1').toString('utf8') : text);
  return { res, text, json };
}

async function waitTerminal(id) {
  for (let i = 0; i < 1200; i += 1) {
    const { json } = await call('poll', 'GET', `/v1/jobs/${id}`);
    if (json && ['succeeded', 'failed', 'canceled'].includes(json.status)) return json;
    await new Promise((r) => setTimeout(r, 100));
  }
  return null;
}

// Reads a whole SSE stream and validates every event against its schema.
async function checkEvents(id) {
  const urlPath = `/v1/jobs/${id}/events`;
  const res = await fetch(base + urlPath);
  await check('events', 'GET', urlPath, res, '');
  const text = await res.text();
  const kinds = { status: 'StatusEvent', progress: 'ProgressEvent', level_ready: 'LevelReadyEvent', done: 'Job', error: 'Problem' };
  const seen = {};
  for (const block of text.split('\n\n')) {
    const ev = /^event: (.+)$/m.exec(block);
    const data = /^data: (.+)$/m.exec(block);
    if (!ev || !data) continue;
    const kind = ev[1];
    seen[kind] = (seen[kind] || 0) + 1;
    if (!kinds[kind]) {
      fail(`events: undocumented event "${kind}"`);
      continue;
    }
    const validate = schema(kinds[kind]);
    const payload = JSON.parse(data[1]);
    checks += 1;
    if (!validate(payload)) fail(`events: ${kind} data does not match ${kinds[kind]}: ${ajv.errorsText(validate.errors)}`);
  }
  return seen;
}

const torus = fs.readFileSync(path.join(sourceDir, 'tests', 'data', 'torus.glb'));
const glb = { 'Content-Type': 'model/gltf-binary' };
try {
  await call('healthz', 'GET', '/healthz');
  await call('readyz', 'GET', '/readyz');
  const metrics = await call('metrics', 'GET', '/metrics');
  if (!metrics.text.includes('pdemesh_jobs{status="queued"}')) fail('metrics: no pdemesh_jobs gauge');

  // A real job, followed through SSE to the end.
  const created = await call('create', 'POST', '/v1/jobs?levels=1', { body: torus, headers: glb });
  if (created.res.status !== 202) throw new Error(`upload answered ${created.res.status}: ${created.text}`);
  const id = created.json.id;
  const seen = await checkEvents(id);
  if (!seen.done || !seen.level_ready) fail(`events: expected level_ready and done, saw ${JSON.stringify(seen)}`);
  const done = await waitTerminal(id);
  if (!done || done.status !== 'succeeded') fail(`job ended ${done && done.status}: ${JSON.stringify(done && done.error)}`);
  await call('job', 'GET', `/v1/jobs/${id}`);
  const manifest = await call('manifest', 'GET', `/v1/jobs/${id}/manifest`);
  await call('report', 'GET', `/v1/jobs/${id}/report`);
  const level = await call('level', 'GET', manifest.json.levels[0].url);
  const etag = level.res.headers.get('etag');
  await call('level 304', 'GET', manifest.json.levels[0].url, { headers: { 'If-None-Match': etag } });
  await call('level range', 'GET', manifest.json.levels[0].url, { headers: { Range: 'bytes=0-15' } });
  await call('level range 416', 'GET', manifest.json.levels[0].url, { headers: { Range: 'bytes=99999999-' } });
  await call('level missing', 'GET', `/v1/jobs/${id}/levels/5`);
  await call('level by file name', 'GET', `/v1/jobs/${id}/levels/level_0.glb`);
  await call('texture missing', 'GET', `/v1/jobs/${id}/levels/texture_base_color.jpg`);
  await call('neither level nor texture', 'GET', `/v1/jobs/${id}/levels/%2e%2e`);
  if (!manifest.json.stream || manifest.json.stream.url !== `/v1/jobs/${id}/stream`) fail(`manifest: no stream (${JSON.stringify(manifest.json.stream)})`);
  const stream = await call('stream', 'GET', `/v1/jobs/${id}/stream`);
  if (manifest.json.stream && stream.text.length !== manifest.json.stream.bytes) fail(`stream: ${stream.text.length} bytes, the manifest says ${manifest.json.stream.bytes}`);
  if (!stream.text.startsWith('PDMS')) fail('stream: no PDMS magic');
  await call('stream range', 'GET', `/v1/jobs/${id}/stream`, { headers: { Range: `bytes=0-${manifest.json.levels[0].stream_end - 1}` } });
  await call('stream 304', 'GET', `/v1/jobs/${id}/stream`, { headers: { 'If-None-Match': stream.res.headers.get('etag') } });
  const input = await call('input', 'GET', `/v1/jobs/${id}/input`);
  if (Buffer.from(input.text, 'latin1').compare(torus) !== 0) fail('input: the upload did not come back byte for byte');
  await call('input range', 'GET', `/v1/jobs/${id}/input`, { headers: { Range: 'bytes=0-3' } });
  await call('input 304', 'GET', `/v1/jobs/${id}/input`, { headers: { 'If-None-Match': input.res.headers.get('etag') } });
  await call('input of an unknown job', 'GET', '/v1/jobs/0123456789abcdef0123456789abcdef/input');

  // A job with a texture (the worker's fake_texture hook stores one as a baking run would).
  const textured = await call('create textured', 'POST', '/v1/jobs?levels=1', { body: torus, headers: { ...glb, 'X-Pdemesh-Test-Hook': 'fake_texture' } });
  const texturedDone = await waitTerminal(textured.json.id);
  if (!texturedDone || texturedDone.status !== 'succeeded') fail(`textured job ended ${texturedDone && texturedDone.status}`);
  const tm = await call('textured manifest', 'GET', `/v1/jobs/${textured.json.id}/manifest`);
  if (!tm.json || tm.json.textures.length !== 1) fail(`textured manifest lists ${tm.json && tm.json.textures.length} texture(s)`);
  else {
    const tex = await call('texture', 'GET', tm.json.textures[0].url);
    await call('texture 304', 'GET', tm.json.textures[0].url, { headers: { 'If-None-Match': tex.res.headers.get('etag') } });
  }
  await call('textured job', 'GET', `/v1/jobs/${textured.json.id}`);
  await call('delete textured', 'DELETE', `/v1/jobs/${textured.json.id}`);
  const replay1 = await call('idempotent 1', 'POST', '/v1/jobs?levels=1', { body: torus, headers: { ...glb, 'Idempotency-Key': 'k1', 'X-Pdemesh-Test-Hook': 'sleep=30000' } });
  const replay2 = await call('idempotent 2', 'POST', '/v1/jobs?levels=1', { body: torus, headers: { ...glb, 'Idempotency-Key': 'k1', 'X-Pdemesh-Test-Hook': 'sleep=30000' } });
  if (replay2.res.status !== 200 || replay2.json.id !== replay1.json.id) fail('idempotent replay did not return the first job');
  await call('level not ready', 'GET', `/v1/jobs/${replay1.json.id}/levels/0`);
  await call('report not ready', 'GET', `/v1/jobs/${replay1.json.id}/report`);
  await call('stream not ready', 'GET', `/v1/jobs/${replay1.json.id}/stream`);
  await call('manifest while running', 'GET', `/v1/jobs/${replay1.json.id}/manifest`);
  await call('cancel', 'DELETE', `/v1/jobs/${replay1.json.id}`);
  await call('delete', 'DELETE', `/v1/jobs/${replay1.json.id}`);

  // A failed job carries a problem object.
  const crash = await call('crash', 'POST', '/v1/jobs?levels=1', { body: torus, headers: { ...glb, 'X-Pdemesh-Test-Hook': 'crash' } });
  const crashed = await waitTerminal(crash.json.id);
  if (!crashed || crashed.status !== 'failed' || !crashed.error) fail('the crashing job did not fail with an error');
  const crashEvents = await checkEvents(crash.json.id);
  if (!crashEvents.error) fail('events of a failed job end without an error event');

  // Errors.
  await call('empty', 'POST', '/v1/jobs', { body: Buffer.alloc(0), headers: glb });
  await call('random', 'POST', '/v1/jobs', { body: Buffer.from('not a mesh at all, not at all'), headers: { 'Content-Type': 'application/octet-stream' } });
  await call('bad levels', 'POST', '/v1/jobs?levels=42', { body: torus, headers: glb });
  await call('options', 'GET', '/v1/options');
  await call('glb-only option with obj', 'POST', '/v1/jobs?format=obj&compression=draco', { body: torus, headers: glb });
  await call('repeated parameter', 'POST', '/v1/jobs?levels=1&levels=2', { body: torus, headers: glb });
  await call('base faces below a tetrahedron', 'POST', '/v1/jobs?base_faces=2', { body: torus, headers: glb });
  await call('bad type', 'POST', '/v1/jobs', { body: torus, headers: { 'Content-Type': 'text/plain' } });
  await call('encoded', 'POST', '/v1/jobs', { body: torus, headers: { ...glb, 'Content-Encoding': 'gzip' } });
  await call('unknown job', 'GET', '/v1/jobs/0123456789abcdef0123456789abcdef');
  await call('unknown job delete', 'DELETE', '/v1/jobs/0123456789abcdef0123456789abcdef');
  await call('not an id', 'GET', '/v1/jobs/xyz/manifest');
  const full = [];
  for (let i = 0; i < 7; i += 1) {
    full.push(await call(`fill ${i}`, 'POST', '/v1/jobs?levels=1', { body: torus, headers: { ...glb, 'X-Pdemesh-Test-Hook': 'sleep=30000' } }));
  }
  if (!full.some((r) => r.res.status === 503)) fail('a full queue never answered 503');
  await call('readyz full', 'GET', '/readyz');
  for (const r of full) if (r.json && r.json.id) await call('cleanup', 'DELETE', `/v1/jobs/${r.json.id}`);
} catch (e) {
  fail(e.stack || String(e));
} finally {
  server.kill('SIGTERM');
  await new Promise((r) => setTimeout(r, 300));
  fs.rmSync(dataDir, { recursive: true, force: true });
}
if (failures) {
  console.error(`${failures} contract violation(s) in ${checks} checks`);
  process.exit(1);
}
console.log(`PASS: ${checks} responses and events match proto/openapi.yaml`);
