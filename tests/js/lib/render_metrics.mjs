// The figures of the render check, shared by node (tests/js/lib/render_compare.mjs) and the page
// (render_page.mjs computes them where the images are, so only figures cross to node). Pure
// functions of two renderings { rgb, mask }: rgb is size^2 x 3 bytes (rows top down), mask one bit
// per sample, (size * supersample)^2 bits, row-major.

// Identical images (MSE 0) score this, so figures stay finite numbers in JSON.
export const PSNR_CAP = 100;

export function psnrOf(sumSquared, samples) {
  if (samples === 0) return null;
  const mse = sumSquared / samples;
  return mse === 0 ? PSNR_CAP : Math.min(PSNR_CAP, 10 * Math.log10(255 * 255 / mse));
}

function popcount8(v) { v -= (v >> 1) & 0x55; v = (v & 0x33) + ((v >> 2) & 0x33); return (v + (v >> 4)) & 0x0f; }

// Per pixel: 1 when any of its samples is covered.
export function pixelCoverage(mask, size, ss) {
  const full = size * ss;
  const covered = new Uint8Array(size * size);
  for (let y = 0; y < full; y++) {
    for (let x = 0; x < full; x++) {
      const bit = y * full + x;
      if (mask[bit >> 3] & (1 << (bit & 7))) covered[Math.floor(y / ss) * size + Math.floor(x / ss)] = 1;
    }
  }
  return covered;
}

// region 'union': the pixels either asset covers; 'all': every pixel. IoU at sample resolution.
export function viewFigures(a, b, { size, supersample, region }) {
  let inter = 0, union = 0;
  for (let i = 0; i < a.mask.length; i++) {
    inter += popcount8(a.mask[i] & b.mask[i]);
    union += popcount8(a.mask[i] | b.mask[i]);
  }
  const ca = pixelCoverage(a.mask, size, supersample), cb = pixelCoverage(b.mask, size, supersample);
  let se = 0, pixels = 0;
  for (let p = 0; p < size * size; p++) {
    if (region === 'union' && !ca[p] && !cb[p]) continue;
    ++pixels;
    for (let c = 0; c < 3; c++) { const d = a.rgb[3 * p + c] - b.rgb[3 * p + c]; se += d * d; }
  }
  return { psnr: psnrOf(se, 3 * pixels), iou: union ? inter / union : 1, pixels, sumSquared: se,
           intersection: inter, union };
}

// meanPsnr: mean of the per-view dB; psnr: from the squared errors of all views pooled (never above
// meanPsnr); minPsnr: the worst view; iou: pooled over views.
export function summarize(views) {
  const scored = views.filter((v) => v.psnr !== null);
  const sum = (f) => views.reduce((s, v) => s + v[f], 0);
  const union = sum('union');
  return {
    meanPsnr: scored.length ? scored.reduce((s, v) => s + v.psnr, 0) / scored.length : null,
    psnr: psnrOf(sum('sumSquared'), 3 * sum('pixels')),
    minPsnr: scored.length ? Math.min(...scored.map((v) => v.psnr)) : null,
    iou: union ? sum('intersection') / union : 1,
  };
}
