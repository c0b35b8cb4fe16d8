#!/usr/bin/env python3
"""Rate-distortion benchmark of the progressive stream (issue 21).

Bytes against two-sided RMS and Hausdorff distance (the referee, meshjudge, in % of the bbox
diagonal) for: our stream's prefixes (levels.pdms up to each level's stream_end, decoded by
`pdemesh decode`), our GLB levels (Draco, one file each), and gltfpack's -cc LOD chain
(`gltfpack -si R -cc`; its error measured on the same simplification written without -c, which
meshjudge reads: the geometry, quantization included, is the same). For each RMS target the
smallest of our prefixes that reaches it is set against the smallest gltfpack LOD that does (R found
by bisection), and the whole stream against our finest GLB.

  python3 bench/stream_rd.py [--models bunny_hr,fandisk,rocker-arm,dragon] [--fits normal,surface]
      [--pdemesh build/pdemesh] [--meshjudge PATH] [--gltfpack PATH] [--data ../shared/data]
      [--work DIR] [--json FILE] [--svg FILE] [--markdown FILE]

meshjudge: --meshjudge or $MESHJUDGE; gltfpack: --gltfpack, $GLTFPACK, or web/node_modules/.bin.
"""
import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
TARGETS = [0.25, 0.075, 0.02]

# name: (input under the shared data, levels, base faces or None for automatic)
MODELS = {
    "bunny_hr": ("original/stanford-bunny/bunny_hr.obj", 5, 200),
    "fandisk": ("original/fandisk/fandisk.obj", 5, None),
    "rocker-arm": ("original/rocker-arm/rocker-arm.obj", 5, None),
    "dragon": ("converted/dragon_vrip.glb", 4, None),
}

SCORE = re.compile(r"score .*?faces=(\d+) hausdorff%=([0-9.eE+-]+) rms%=([0-9.eE+-]+)")


def run(cmd, **kw):
    return subprocess.run(cmd, check=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def judge(meshjudge, reference, candidate):
    out = run([meshjudge, reference, candidate, "--no-unsubdivide"]).stdout
    m = SCORE.search(out)
    if not m:
        raise RuntimeError(f"meshjudge gave no score for {candidate}:\n{out}")
    return {"faces": int(m.group(1)), "hausdorff": float(m.group(2)), "rms": float(m.group(3))}


def input_faces(pdemesh, path):
    info = json.loads(run([pdemesh, "info", path, "--json"]).stdout)
    for key in ("faces", "face_count"):
        if key in info:
            return int(info[key])
    return int(info["cleaned"]["faces"]) if "cleaned" in info else int(info["input"]["faces"])


class Gltfpack:
    def __init__(self, command, source, reference, meshjudge, work):
        self.command, self.source, self.reference, self.meshjudge, self.work = command, source, reference, meshjudge, work
        self.cache = {}

    def point(self, ratio):
        ratio = min(1.0, max(1e-4, ratio))
        key = round(ratio, 6)
        if key in self.cache:
            return self.cache[key]
        cc = os.path.join(self.work, f"gp_{key:.6f}_cc.glb")
        plain = os.path.join(self.work, f"gp_{key:.6f}.glb")
        # gltfpack's points do not depend on our coder: a rerun with the same --work reuses them.
        saved = os.path.join(self.work, f"gp_{key:.6f}.json")
        if os.path.exists(saved):
            self.cache[key] = json.load(open(saved))
            return self.cache[key]
        run(self.command + ["-i", self.source, "-o", cc, "-si", f"{key:.6f}", "-cc"])
        run(self.command + ["-i", self.source, "-o", plain, "-si", f"{key:.6f}"])
        figures = judge(self.meshjudge, self.reference, plain)
        figures.update({"ratio": key, "bytes": os.path.getsize(cc)})
        json.dump(figures, open(saved, "w"))
        self.cache[key] = figures
        return figures

    # The smallest LOD (by -si ratio, bisected on log R) whose RMS is within the target.
    def smallest_reaching(self, target, steps=8):
        lo, hi = 1e-4, 1.0
        if self.point(hi)["rms"] > target:
            return None
        for _ in range(steps):
            mid = math.sqrt(lo * hi)
            if self.point(mid)["rms"] <= target:
                hi = mid
            else:
                lo = mid
        return self.point(hi)


def bench_model(name, args, work):
    rel, levels, base = MODELS[name]
    source = os.path.join(args.data, rel)
    if not os.path.exists(source):
        print(f"{name}: {source} is absent, skipped", file=sys.stderr)
        return None
    reference = source
    result = {"model": name, "input": rel, "levels": levels, "fits": {}}
    faces_in = input_faces(args.pdemesh, source)
    result["input_faces"] = faces_in
    for fit in args.fits:
        out = os.path.join(work, f"{name}_{fit}")
        cmd = [args.pdemesh, "remesh", source, "-o", out, "--levels", str(levels), "--fit", fit, "--quiet"]
        if base:
            cmd += ["--base-faces", str(base)]
        run(cmd)
        manifest = json.load(open(os.path.join(out, "manifest.json")))
        stream = os.path.join(out, manifest["stream"]["file"])
        rows = []
        for level in manifest["levels"]:
            k = level["level"]
            ply = os.path.join(out, f"stream_{k}.ply")
            run([args.pdemesh, "decode", stream, "--level", str(k), "-o", ply])
            prefix = judge(args.meshjudge, reference, ply)
            glb = judge(args.meshjudge, reference, os.path.join(out, level["file"]))
            rows.append({"level": k, "faces": level["faces"], "stream_bytes": level["stream_end"],
                         "stream_rms": prefix["rms"], "stream_hausdorff": prefix["hausdorff"],
                         "glb_bytes": level["bytes"], "glb_rms": glb["rms"], "glb_hausdorff": glb["hausdorff"]})
            print(f"{name} {fit} L{k}: stream {level['stream_end']} B rms {prefix['rms']:.4f} H {prefix['hausdorff']:.3f} | "
                  f"glb {level['bytes']} B rms {glb['rms']:.4f}", file=sys.stderr)
        result["fits"][fit] = rows
    gp_work = os.path.join(work, f"{name}_gltfpack")
    os.makedirs(gp_work, exist_ok=True)
    gp = Gltfpack(args.gltfpack, source, reference, args.meshjudge, gp_work)
    first = result["fits"][args.fits[0]]
    chain = [gp.point(r["faces"] / faces_in) for r in first]
    result["gltfpack_chain"] = chain
    result["targets"] = []
    for t in TARGETS:
        g = gp.smallest_reaching(t)
        entry = {"rms_target": t, "gltfpack": g}
        for fit, rows in result["fits"].items():
            ours = next((r for r in rows if r["stream_rms"] <= t), None)
            entry[fit] = ours
            entry[f"{fit}_pass"] = ours is not None and (g is None or ours["stream_bytes"] <= g["bytes"])
        result["targets"].append(entry)
    for fit, rows in result["fits"].items():
        result.setdefault("stream_vs_glb", {})[fit] = rows[-1]["stream_bytes"] / rows[-1]["glb_bytes"]
    return result


def kb(n):
    return f"{n / 1024:.1f} KB"


def markdown(results, fits):
    lines = []
    for r in results:
        lines.append(f"### {r['model']} ({r['input_faces']:,} faces, levels 0-{r['levels']})\n")
        lines.append("| level | faces | " + " | ".join(f"stream {f}: bytes (prefix), RMS / Hausdorff %" for f in fits)
                     + " | GLB (surface) bytes, RMS / Hausdorff % | gltfpack -cc at the same faces: bytes, RMS / Hausdorff % |")
        lines.append("| --- | --- | " + " | ".join("---" for _ in fits) + " | --- | --- |")
        glb_fit = "surface" if "surface" in r["fits"] else fits[0]
        for i, row in enumerate(r["fits"][fits[0]]):
            cells = []
            for f in fits:
                x = r["fits"][f][i]
                cells.append(f"{kb(x['stream_bytes'])}, {x['stream_rms']:.4f} / {x['stream_hausdorff']:.3f}")
            g = r["fits"][glb_fit][i]
            gp = r["gltfpack_chain"][i]
            lines.append(f"| L{row['level']} | {row['faces']:,} | " + " | ".join(cells)
                         + f" | {kb(g['glb_bytes'])}, {g['glb_rms']:.4f} / {g['glb_hausdorff']:.3f}"
                         + f" | {kb(gp['bytes'])} ({gp['faces']:,} faces), {gp['rms']:.4f} / {gp['hausdorff']:.3f} |")
        lines.append("")
        lines.append("| RMS target | gltfpack -cc smallest LOD reaching it | " + " | ".join(f"our {f} prefix" for f in fits) + " |")
        lines.append("| --- | --- | " + " | ".join("---" for _ in fits) + " |")
        for t in r["targets"]:
            g = t["gltfpack"]
            gtext = f"{kb(g['bytes'])} ({g['faces']:,} faces, RMS {g['rms']:.4f})" if g else "none"
            cells = []
            for f in fits:
                o = t[f]
                mark = "pass" if t[f"{f}_pass"] else "FAIL"
                cells.append(f"{kb(o['stream_bytes'])} (L{o['level']}, {o['stream_rms']:.4f}): {mark}" if o else "not reached: FAIL")
            lines.append(f"| {t['rms_target']} % | {gtext} | " + " | ".join(cells) + " |")
        lines.append("")
        lines.append("Whole stream / finest Draco GLB: " + ", ".join(f"{f} {r['stream_vs_glb'][f]:.2f}x" for f in fits) + "\n")
    return "\n".join(lines)


def svg(results, fits):
    """Bytes (log) against RMS (log), one panel per model."""
    w, h, pad = 360, 280, 48
    colors = {"normal": "#c0392b", "surface": "#e67e22", "glb": "#2980b9", "gltfpack": "#27ae60"}
    panels = []
    for p, r in enumerate(results):
        series = {}
        for f in fits:
            series[f"stream {f}"] = ([x["stream_bytes"] for x in r["fits"][f]], [x["stream_rms"] for x in r["fits"][f]], colors[f])
        glb_fit = "surface" if "surface" in r["fits"] else fits[0]
        cum, total = [], 0
        for x in r["fits"][glb_fit]:
            total += x["glb_bytes"]
            cum.append(total)
        series["GLB levels (cumulative)"] = (cum, [x["glb_rms"] for x in r["fits"][glb_fit]], colors["glb"])
        pts = sorted(list({g["ratio"]: g for g in list(r["gltfpack_chain"]) + [t["gltfpack"] for t in r["targets"] if t["gltfpack"]]}.values()), key=lambda g: g["bytes"])
        series["gltfpack -cc"] = ([g["bytes"] for g in pts], [g["rms"] for g in pts], colors["gltfpack"])
        xs = [v for s in series.values() for v in s[0]]
        ys = [v for s in series.values() for v in s[1] if v > 0]
        x0, x1 = math.log10(min(xs)) - 0.05, math.log10(max(xs)) + 0.05
        y0, y1 = math.log10(min(ys)) - 0.05, math.log10(max(ys)) + 0.05
        ox = (p % 2) * (w + 20)
        oy = (p // 2) * (h + 30)
        X = lambda v: ox + pad + (math.log10(v) - x0) / (x1 - x0) * (w - pad - 10)
        Y = lambda v: oy + h - pad + 10 - (math.log10(v) - y0) / (y1 - y0) * (h - pad - 10)
        g = [f'<text x="{ox + w / 2}" y="{oy + 14}" text-anchor="middle" font-weight="bold">{r["model"]}</text>',
             f'<rect x="{ox + pad}" y="{oy + 10 + 10}" width="{w - pad - 10}" height="{h - pad - 20}" fill="none" stroke="#999"/>']
        for e in range(int(math.floor(x0)), int(math.ceil(x1)) + 1):
            if x0 <= e <= x1:
                g.append(f'<text x="{X(10 ** e)}" y="{oy + h - pad + 24}" text-anchor="middle" font-size="10">{kb(10 ** e)}</text>')
        for e in range(int(math.floor(y0)), int(math.ceil(y1)) + 1):
            if y0 <= e <= y1:
                g.append(f'<text x="{ox + pad - 4}" y="{Y(10 ** e) + 3}" text-anchor="end" font-size="10">{10 ** e:g}%</text>')
        for t in TARGETS:
            if y0 <= math.log10(t) <= y1:
                g.append(f'<line x1="{ox + pad}" x2="{ox + w - 10}" y1="{Y(t)}" y2="{Y(t)}" stroke="#ccc" stroke-dasharray="3,3"/>')
        for label, (bx, by, c) in series.items():
            path = " ".join(f"{X(a):.1f},{Y(b):.1f}" for a, b in zip(bx, by) if b > 0)
            g.append(f'<polyline points="{path}" fill="none" stroke="{c}" stroke-width="1.5"/>')
            for a, b in zip(bx, by):
                if b > 0:
                    g.append(f'<circle cx="{X(a):.1f}" cy="{Y(b):.1f}" r="2.2" fill="{c}"/>')
        g.append(f'<text x="{ox + w / 2}" y="{oy + h - 6}" text-anchor="middle" font-size="10">bytes (log)</text>')
        for i, (label, (_, _, c)) in enumerate(series.items()):
            g.append(f'<text x="{ox + w - 14}" y="{oy + 34 + 12 * i}" text-anchor="end" font-size="10" fill="{c}">{label}</text>')
        panels.append("\n".join(g))
    rows = (len(results) + 1) // 2
    W, H = 2 * w + 20, rows * (h + 30)
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="11">\n'
            f'<rect width="{W}" height="{H}" fill="white"/>\n' + "\n".join(panels) +
            '\n<!-- two-sided RMS distance (meshjudge, % of the bbox diagonal) against bytes; dashed: the RMS targets -->\n</svg>\n')


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", default="bunny_hr,fandisk,rocker-arm")
    ap.add_argument("--fits", default="normal,surface")
    ap.add_argument("--pdemesh", default=os.path.join(ROOT, "build", "pdemesh"))
    ap.add_argument("--meshjudge", default=os.environ.get("MESHJUDGE", ""))
    ap.add_argument("--gltfpack", default=os.environ.get("GLTFPACK", ""))
    ap.add_argument("--data", default=os.environ.get("PDEMESH_SHARED_DATA", os.path.join(ROOT, "..", "shared", "data")))
    ap.add_argument("--work", default="")
    ap.add_argument("--json", default="")
    ap.add_argument("--svg", default="")
    ap.add_argument("--markdown", default="")
    args = ap.parse_args()
    args.fits = args.fits.split(",")
    if not args.meshjudge or not os.path.exists(args.meshjudge):
        sys.exit("meshjudge not found: --meshjudge PATH or $MESHJUDGE")
    if not args.gltfpack:
        local = os.path.join(ROOT, "web", "node_modules", ".bin", "gltfpack")
        args.gltfpack = local if os.path.exists(local) else (shutil.which("gltfpack") or "")
    if not args.gltfpack:
        sys.exit("gltfpack not found: --gltfpack PATH or $GLTFPACK")
    args.gltfpack = [args.gltfpack]
    work = args.work or tempfile.mkdtemp(prefix="pdemesh-stream-rd-")
    os.makedirs(work, exist_ok=True)
    results = [r for r in (bench_model(m, args, work) for m in args.models.split(",")) if r]
    text = markdown(results, args.fits)
    print(text)
    if args.markdown:
        open(args.markdown, "w").write(text)
    if args.json:
        json.dump(results, open(args.json, "w"), indent=1)
    if args.svg:
        open(args.svg, "w").write(svg(results, args.fits))
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
