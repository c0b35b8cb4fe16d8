// The job options' one table (proto/job_options.cpp, printed by `pdemesh options --json` and served
// at GET /v1/options) must agree with proto/openapi.yaml: the createJob query parameters and the
// JobOptions schema name the same options, with the same types, defaults, ranges and choices.
// Exit 77 (skip) without web/node_modules (js-yaml); 1 when the CLI binary is missing.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..');
const binaryDir = process.env.PDEMESH_BINARY_DIR || path.join(sourceDir, 'build');
const cli = path.join(binaryDir, 'pdemesh');
const require = createRequire(path.join(sourceDir, 'web', 'package.json'));

let yaml;
try {
  yaml = require('js-yaml');
} catch {
  console.log('SKIP: web/node_modules has no js-yaml (run scripts/setup.sh)');
  process.exit(77);
}
if (!fs.existsSync(cli)) {
  console.error(`FAIL: ${cli} is not built`);
  process.exit(1);
}

const run = spawnSync(cli, ['options', '--json'], { encoding: 'utf8' });
if (run.status !== 0) {
  console.error(`FAIL: pdemesh options --json exited ${run.status}: ${run.stderr}`);
  process.exit(1);
}
const table = JSON.parse(run.stdout).options;
const doc = yaml.load(fs.readFileSync(path.join(sourceDir, 'proto', 'openapi.yaml'), 'utf8'));
const params = doc.paths['/v1/jobs'].post.parameters.filter((p) => p.in === 'query');
const schema = doc.components.schemas.JobOptions;

let failures = 0;
const fail = (msg) => {
  failures += 1;
  console.error(`FAIL: ${msg}`);
};
const same = (a, b) => JSON.stringify(a) === JSON.stringify(b);

// The accepted values of one option as a JSON-schema fragment, as the table says them.
function expectedRange(o) {
  if (o.type === 'string') return { type: 'string', enum: o.choices };
  let range = { type: o.type, minimum: o.minimum, maximum: o.maximum };
  if (o.power_of_two) {
    const powers = [];
    for (let v = 1; v <= o.maximum; v *= 2) if (v >= o.minimum) powers.push(v);
    range = { type: 'integer', enum: powers };
  }
  return o.automatic === null ? range : { anyOf: [{ type: o.type, const: o.automatic }, range] };
}
function rangeOf(s) {
  const { default: _d, description: _x, ...rest } = s;
  return rest;
}

const names = table.map((o) => o.name);
if (!same(params.map((p) => p.name), names)) fail(`createJob query parameters ${params.map((p) => p.name)} != table ${names}`);
if (!same(Object.keys(schema.properties), names)) fail(`JobOptions properties ${Object.keys(schema.properties)} != table ${names}`);
if (!same([...schema.required].sort(), [...names].sort())) fail(`JobOptions.required ${schema.required} != table ${names}`);

for (const o of table) {
  const p = params.find((q) => q.name === o.name);
  if (!p) continue;
  if (!same(p.schema.default, o.default)) fail(`${o.name}: OpenAPI default ${p.schema.default} != table ${o.default}`);
  const want = expectedRange(o);
  if (!same(rangeOf(p.schema), want)) fail(`${o.name}: OpenAPI parameter schema ${JSON.stringify(rangeOf(p.schema))} != table ${JSON.stringify(want)}`);
  if (!same(rangeOf(schema.properties[o.name]), want)) {
    fail(`${o.name}: JobOptions schema ${JSON.stringify(rangeOf(schema.properties[o.name]))} != table ${JSON.stringify(want)}`);
  }
  const description = p.description || '';
  if (!description.startsWith(o.description.replace(/\.$/, ''))) fail(`${o.name}: OpenAPI description "${description}" does not start with the table's "${o.description}"`);
  if (o.only_with_format && !description.includes(`Only with format ${o.only_with_format}`)) {
    fail(`${o.name}: OpenAPI description does not say "Only with format ${o.only_with_format}"`);
  }
  // Every error code of a bad value is listed in the 400 answer's description.
  const bad = doc.paths['/v1/jobs'].post.responses['400'].description;
  if (!bad.includes(o.error_code)) fail(`${o.name}: 400 description does not list ${o.error_code}`);
}

if (failures) process.exit(1);
console.log(`PASS: ${table.length} job options agree between the table and proto/openapi.yaml`);
