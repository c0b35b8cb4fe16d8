// What the appearance test and benchmark run: `pdemesh remesh` (its levels from the manifest) and
// gltfpack (npm, meshoptimizer's simplifier that keeps UVs) at a given triangle count.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { hasAttribute, readGltfJson, triangleCount } from './glb.mjs';

// [{ level, faces, file }] of `pdemesh remesh INPUT -o OUTDIR --levels L [extra...]`.
export function remesh(exe, input, outDir, levels, extra = []) {
  execFileSync(exe, ['remesh', input, '-o', outDir, '--levels', String(levels), ...extra],
               { stdio: ['ignore', 'pipe', 'pipe'] });
  const manifest = JSON.parse(fs.readFileSync(path.join(outDir, 'manifest.json'), 'utf8'));
  return manifest.levels.map((l) => ({ level: l.level, faces: l.faces, file: path.join(outDir, l.file) }));
}

// Whether a level file carries texture coordinates: until it does, the appearance floors cannot hold.
export function hasTexcoords(file) {
  return hasAttribute(readGltfJson(file), 'TEXCOORD_0');
}

export function trianglesOf(file) {
  return triangleCount(readGltfJson(file));
}

// The gltfpack command as [program, ...leading args]: `explicit` (a path to cli.js or to a native
// binary), else $GLTFPACK, else the devDependency in web/node_modules; null when there is none.
export function findGltfpack(sourceDir, explicit = null) {
  const asCommand = (p) => (p.endsWith('.js') ? [process.execPath, p] : [p]);
  const given = explicit || process.env.GLTFPACK;
  if (given) return fs.existsSync(given) ? asCommand(given) : null;
  try {
    const require = createRequire(path.join(sourceDir, 'web', 'package.json'));
    return asCommand(path.join(path.dirname(require.resolve('gltfpack/package.json')), 'cli.js'));
  } catch {
    return null;
  }
}

// gltfpack -i INPUT -o OUTPUT -si RATIO [flags]; returns the output's triangle count.
export function gltfpack(command, input, output, ratio, flags = []) {
  const r = Math.min(1, Math.max(0, ratio));
  execFileSync(command[0], [...command.slice(1), '-i', input, '-o', output, '-si', r.toFixed(6), ...flags],
               { stdio: ['ignore', 'pipe', 'pipe'] });
  return trianglesOf(output);
}
