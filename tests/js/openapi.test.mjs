// Lints proto/openapi.yaml with Redocly's recommended rules (proto/redocly.yaml): the contract must
// be a valid OpenAPI 3.1 document with no errors and no warnings. Exit 77 (skip) without
// web/node_modules/@redocly/cli.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const sourceDir = process.env.PDEMESH_SOURCE_DIR || path.resolve(here, '..', '..');
const redocly = path.join(sourceDir, 'web', 'node_modules', '.bin', 'redocly');
if (!fs.existsSync(redocly)) {
  console.log('SKIP: web/node_modules has no @redocly/cli (run scripts/setup.sh)');
  process.exit(77);
}
const run = spawnSync(redocly, ['lint', '--config', path.join(sourceDir, 'proto', 'redocly.yaml'),
                                path.join(sourceDir, 'proto', 'openapi.yaml')],
                      { encoding: 'utf8', env: { ...process.env, REDOCLY_TELEMETRY: 'off',
                                                 REDOCLY_SUPPRESS_UPDATE_NOTICE: 'true' } });
const out = `${run.stdout}\n${run.stderr}`;
const warnings = /You have (\d+) warnings?/.exec(out);
if (run.status !== 0 || warnings) {
  console.error(out);
  console.error(`FAIL: redocly lint exited ${run.status}${warnings ? ` with ${warnings[1]} warning(s)` : ''}`);
  process.exit(1);
}
if (!/valid/i.test(out)) {
  console.error(out);
  console.error('FAIL: redocly lint did not report a valid description');
  process.exit(1);
}
console.log('PASS: proto/openapi.yaml is valid OpenAPI 3.1 with no errors or warnings');
