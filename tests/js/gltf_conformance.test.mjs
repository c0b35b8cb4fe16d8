// glTF 2.0 conformance against the Khronos validator (issue 17). Two corpora:
//  1. the generated cases of tests/gltf_conformance_test.cpp (one per rule the reader enforces, each
//     a valid triangle GLB changed in one way), written by that binary: for each, the validator
//     reports the rule's issue code, and it finds errors exactly when `pdemesh info` refuses the file
//     (exit 2 and the case's code), except the cases whose manifest entry states why the two differ;
//     those must differ exactly that way.
//  2. every .glb/.gltf of ../shared/data and tests/data: each one the validator passes with no
//     errors must read (`pdemesh info` exit 0).
// Exit 77 (skip) when web/node_modules lacks gltf-validator.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..');
const binaryDir = process.env.PDEMESH_BINARY_DIR || path.join(sourceDir, 'build');
const sharedDir = process.env.PDEMESH_SHARED_DATA || path.resolve(sourceDir, '..', 'shared', 'data');
const exe = path.join(binaryDir, 'pdemesh');
const generator = path.join(binaryDir, 'gltf_conformance_test');

const require = createRequire(path.join(sourceDir, 'web', 'package.json'));
let validator;
try {
  validator = require('gltf-validator');
} catch {
  console.log('SKIP: web/node_modules has no gltf-validator (run scripts/setup.sh)');
  process.exit(77);
}
for (const binary of [exe, generator]) {
  if (!fs.existsSync(binary)) {
    console.error(`FAIL: ${binary} is not built`);
    process.exit(1);
  }
}

let failures = 0;
function check(ok, what) {
  if (!ok) {
    console.log(`FAIL ${what}`);
    failures++;
  }
  return ok;
}

// The validator's report, with external resources (a .gltf's .bin) read from the file's folder.
async function validate(file) {
  const bytes = new Uint8Array(fs.readFileSync(file));
  const options = {
    uri: path.basename(file),
    maxIssues: 0,  // all of them
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        try {
          resolve(new Uint8Array(fs.readFileSync(path.join(path.dirname(file), decodeURIComponent(uri)))));
        } catch (e) {
          reject(e.message);
        }
      }),
  };
  return (await validator.validateBytes(bytes, options)).issues;
}

function info(file) {
  const r = spawnSync(exe, ['info', '--json', file], { encoding: 'utf8', timeout: 300000 });
  return { status: r.status, stderr: r.stderr || '' };
}

// ---- 1. the generated cases ------------------------------------------------------------------------
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'pdemesh-gltf-conformance-'));
const written = spawnSync(generator, ['--gtest_filter=GltfConformance.CorpusIsWritten'], {
  encoding: 'utf8',
  env: { ...process.env, PDEMESH_GLTF_CONFORMANCE_DIR: tmp },
});
if (!check(written.status === 0 && fs.existsSync(path.join(tmp, 'manifest.json')),
           'gltf_conformance_test writes the corpus')) {
  console.log(written.stdout, written.stderr);
  process.exit(1);
}
const manifest = JSON.parse(fs.readFileSync(path.join(tmp, 'manifest.json'), 'utf8'));
check(manifest.length >= 50, `the corpus has ${manifest.length} cases`);

const rows = [];
let agreed = 0, exceptions = 0;
for (const c of manifest) {
  const file = path.join(tmp, c.file);
  const issues = await validate(file);
  const codes = new Set(issues.messages.map((m) => m.code));
  const errors = issues.numErrors;
  const ours = info(file);
  const refused = ours.status !== 0;
  if (c.code) {
    check(ours.status === 2 && ours.stderr.includes(`[${c.code}]`),
          `${c.name}: pdemesh info exits 2 with [${c.code}] (got ${ours.status}: ${ours.stderr.trim()})`);
  } else {
    check(ours.status === 0, `${c.name}: pdemesh info reads it (got ${ours.status}: ${ours.stderr.trim()})`);
  }
  if (c.validator) check(codes.has(c.validator), `${c.name}: the validator reports ${c.validator} (it reports ${[...codes].join(', ') || 'nothing'})`);
  const agree = (errors > 0) === refused;
  if (c.exception) {
    check(!agree, `${c.name}: listed as an exception but the validator now agrees (${errors} errors): drop the exception`);
    exceptions++;
  } else {
    check(agree, `${c.name}: the validator finds ${errors} errors (${[...codes].join(', ')}) but we ${refused ? 'refuse' : 'read'} it`);
    agreed++;
  }
  rows.push([c.name, c.code || (c.warning ? `read, warns ${c.warning}` : 'read'), c.validator || '-',
             `${errors} errors`, c.exception ? `exception: ${c.exception}` : 'agree']);
}
for (const r of rows) console.log(r.join(' | '));
console.log(`${manifest.length} generated cases: ${agreed} agree with the validator, ${exceptions} listed exceptions`);

// ---- 2. the real files ------------------------------------------------------------------------------
function gltfFiles(dir) {
  if (!fs.existsSync(dir)) return [];
  const out = [];
  for (const entry of fs.readdirSync(dir, { withFileTypes: true })) {
    const p = path.join(dir, entry.name);
    if (entry.isDirectory()) out.push(...gltfFiles(p));
    else if (/\.(glb|gltf)$/i.test(entry.name)) out.push(p);
  }
  return out.sort();
}
const real = [...gltfFiles(path.join(sourceDir, 'tests', 'data')), ...gltfFiles(sharedDir)];
if (!fs.existsSync(sharedDir)) console.log(`note: ${sharedDir} absent, only tests/data checked`);
let valid = 0, read = 0;
for (const file of real) {
  const name = path.relative(sourceDir, file).startsWith('..') ? path.relative(sharedDir, file) : path.relative(sourceDir, file);
  const issues = await validate(file);
  if (issues.numErrors > 0) {
    console.log(`note: ${name}: the validator finds ${issues.numErrors} errors; not required to read`);
    continue;
  }
  valid++;
  const ours = info(file);
  if (check(ours.status === 0, `${name}: valid for the validator but pdemesh info exits ${ours.status}: ${ours.stderr.trim()}`)) read++;
}
console.log(`${real.length} real files: ${valid} valid for the validator, ${read} of them read`);

fs.rmSync(tmp, { recursive: true, force: true });
if (failures) {
  console.log(`${failures} failures`);
  process.exit(1);
}
console.log('ok');
