// The progressive stream's decoder (format: proto/stream_format.md), the JavaScript twin of
// core/stream.cpp: the same range coder, context models, nested numbering (core/resample.h) and
// butterfly prediction (core/stream_refine.h), with the arithmetic in the same order so the
// positions are those of `pdemesh decode`, bit for bit. Runs in the browser and in node.
//
//   const d = new StreamDecoder();
//   for each chunk: for (const level of d.push(chunk)) draw(level.positions, level.indices);
//
// A level is handed out as soon as its section has arrived whole; a damaged stream throws a
// StreamError whose `code` is the C++ decoder's.

const HEADER_BYTES = 56;
const VERSION = 2;
const MAX_BASE = 1 << 26;
const MAX_LEVELS = 10;
const INT_MODEL = 58; // zero, sign, 24 length bits, 32 mantissa bits
const CLASSES = 8;
const REFINE_CLASSES = 2; // the coarse value is 0 or not
const MAX_COARSE_SHIFT = 16;
const NONE = 0xffffffff;

export class StreamError extends Error {
  constructor(code, message) {
    super(`${message} [${code}]`);
    this.code = code;
  }
}

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let i = 0; i < 256; i++) {
    let c = i;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[i] = c >>> 0;
  }
  return t;
})();

function crc32(bytes, begin, end) {
  let c = 0xffffffff;
  for (let i = begin; i < end; i++) c = CRC_TABLE[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

function u32(b, at) {
  return (b[at] | (b[at + 1] << 8) | (b[at + 2] << 16) | (b[at + 3] << 24)) >>> 0;
}

// The state is kept as uint32 values (>>> 0) so the optimiser keeps it in registers. After any
// bit, range >= 2^13 * 31 (a probability never falls below 31), so one byte renormalises it.
class RangeDecoder {
  constructor(bytes, begin, end) {
    this.b = bytes;
    this.pos = begin;
    this.end = end;
    this.code = 0;
    this.range = 0xffffffff;
    for (let i = 0; i < 5; i++) this.code = ((this.code << 8) | this.next()) >>> 0;
  }
  next() {
    const v = this.pos < this.end ? this.b[this.pos] : 0;
    this.pos++;
    return v;
  }
  bit(probs, i) {
    const p = probs[i];
    const bound = (this.range >>> 11) * p;
    let bit;
    if (this.code < bound) {
      this.range = bound;
      probs[i] = p + ((2048 - p) >> 5);
      bit = 0;
    } else {
      this.code -= bound;
      this.range -= bound;
      probs[i] = p - (p >> 5);
      bit = 1;
    }
    if (this.range < 16777216) {
      this.range = (this.range << 8) >>> 0;
      this.code = ((this.code << 8) | this.next()) >>> 0;
    }
    return bit;
  }
  direct(bits) {
    let v = 0;
    let range = this.range, code = this.code;
    for (let i = 0; i < bits; i++) {
      range >>>= 1;
      let bit = 0;
      if (code >= range) {
        code -= range;
        bit = 1;
      }
      v = v * 2 + bit;
      if (range < 16777216) {
        range = (range << 8) >>> 0;
        code = ((code << 8) | this.next()) >>> 0;
      }
    }
    this.range = range;
    this.code = code;
    return v;
  }
  // A signed integer under the model at probs[o..o + 58): zero, sign, 24 length bits, 32 mantissa bits.
  int(probs, o) {
    if (!this.bit(probs, o)) return 0;
    const negative = this.bit(probs, o + 1);
    let nb = 1;
    while (this.bit(probs, o + 1 + (nb < 24 ? nb : 24))) {
      if (++nb > 31) throw corrupt();
    }
    let mag = 1;
    if (nb >= 2) mag = 2 + this.bit(probs, o + 26 + nb);
    if (nb >= 3) mag = mag * (1 << (nb - 2)) + this.direct(nb - 2);
    return negative ? -mag : mag;
  }
  // The encoder's flush leaves at most 4 bytes the decoder does not read.
  clean() {
    return this.pos <= this.end && this.pos + 4 >= this.end;
  }
}

function corrupt(what) {
  return new StreamError('stream_corrupt', what || 'a stream section does not decode');
}

function newModels(count) {
  return new Uint16Array(count * INT_MODEL).fill(1024);
}

function ctz(v) {
  return 31 - Math.clz32(v & -v);
}

function gridIndex(g, w0, w1) {
  return w0 * (g + 1) - (w0 * (w0 - 1)) / 2 + w1;
}

// The nested numbering of core/resample.h: for level k, faces (3 ids each) from the base faces.
class NestedTopology {
  constructor(nBase, baseFaces) {
    this.n = nBase;
    this.faces = baseFaces;
    const F = baseFaces.length / 3;
    this.F = F;
    const edgeOf = new Map();
    const edges = [];
    const uses = [];
    const forward = [];
    this.faceEdges = new Uint32Array(F * 3);
    for (let f = 0; f < F; f++) {
      for (let s = 0; s < 3; s++) {
        const a = baseFaces[3 * f + s];
        const b = baseFaces[3 * f + ((s + 1) % 3)];
        if (a >= nBase || b >= nBase || a === b) throw corrupt('the base mesh is not a valid base');
        const lo = Math.min(a, b);
        const hi = Math.max(a, b);
        const key = lo * 67108864 + hi;
        let e = edgeOf.get(key);
        if (e === undefined) {
          e = uses.length;
          edgeOf.set(key, e);
          edges.push(lo, hi);
          uses.push(0);
          forward.push(a < b);
        }
        if (uses[e] >= 2 || (uses[e] === 1 && forward[e] === a < b)) throw corrupt('the base mesh is not a valid base');
        uses[e]++;
        this.faceEdges[3 * f + s] = e;
      }
    }
    this.E = edges.length / 2;
    this.newInterior = [null];
    this.interiorCount = [0];
    this.edgeBlock = [0];
    this.interiorBlock = [0];
    this.offset = nBase;
  }
  // Extends the per-level tables to level k (they only depend on k, never on the finest level).
  prepare(k) {
    while (this.newInterior.length <= k) {
      const j = this.newInterior.length;
      const gj = 1 << j;
      const table = new Int32Array(((gj + 1) * (gj + 2)) / 2).fill(-1);
      let count = 0;
      for (let i = 0; i <= gj; i++)
        for (let jj = 0; i + jj <= gj; jj++) {
          const l = gj - i - jj;
          if (i > 0 && jj > 0 && l > 0 && (i | jj | l) & 1) table[gridIndex(gj, i, jj)] = count++;
        }
      this.newInterior.push(table);
      this.interiorCount.push(count);
      this.edgeBlock.push(this.offset);
      this.offset += this.E * 2 ** (j - 1);
      this.interiorBlock.push(this.offset);
      this.offset += this.F * count;
    }
  }
  vertexCount(k) {
    this.prepare(k + 1);
    return k === 0 ? this.n : this.edgeBlock[k + 1];
  }
  levelFaces(k) {
    this.prepare(k);
    const g = 1 << k;
    const F = this.F;
    const per = ((g + 1) * (g + 2)) / 2;
    const ids = new Uint32Array(per);
    // The mask: children of triangle t of level j are 4t..4t+3 of level j + 1.
    let mask = [g, 0, 0, g, 0, 0];
    for (let j = 1; j <= k; j++) {
      const next = new Array(mask.length * 4);
      let o = 0;
      for (let t = 0; t < mask.length; t += 6) {
        const a0 = mask[t], a1 = mask[t + 1], b0 = mask[t + 2], b1 = mask[t + 3], c0 = mask[t + 4], c1 = mask[t + 5];
        const ab0 = (a0 + b0) / 2, ab1 = (a1 + b1) / 2, bc0 = (b0 + c0) / 2, bc1 = (b1 + c1) / 2;
        const ca0 = (c0 + a0) / 2, ca1 = (c1 + a1) / 2;
        for (const v of [a0, a1, ab0, ab1, ca0, ca1, ab0, ab1, b0, b1, bc0, bc1, ca0, ca1, bc0, bc1, c0, c1, ab0, ab1, bc0, bc1, ca0, ca1])
          next[o++] = v;
      }
      mask = next;
    }
    // What each grid point is, the same for every face: a corner, a side point (side, fraction
    // toward the side's end) or an interior point (its level's block and local index).
    const per2 = per;
    const kind = new Int8Array(per2), argA = new Int32Array(per2), argB = new Int32Array(per2);
    for (let w0 = 0; w0 <= g; w0++)
      for (let w1 = 0; w0 + w1 <= g; w1++) {
        const w2 = g - w0 - w1;
        const gi = gridIndex(g, w0, w1);
        const zeros = (w0 === 0) + (w1 === 0) + (w2 === 0);
        if (zeros === 2) {
          kind[gi] = 0;
          argA[gi] = w0 === g ? 0 : w1 === g ? 1 : 2;
        } else if (zeros === 1) {
          const side = w2 === 0 ? 0 : w0 === 0 ? 1 : 2;
          kind[gi] = 1;
          argA[gi] = side;
          argB[gi] = side === 0 ? w1 : side === 1 ? w2 : w0;
        } else {
          const tz = Math.min(ctz(w0), ctz(w1), ctz(w2));
          const j = k - tz;
          kind[gi] = 2;
          argA[gi] = j;
          argB[gi] = this.newInterior[j][gridIndex(1 << j, w0 >> tz, w1 >> tz)];
        }
      }
    const maskIndex = new Int32Array(mask.length / 2);
    for (let t = 0; t < mask.length; t += 2) maskIndex[t / 2] = gridIndex(g, mask[t], mask[t + 1]);
    const out = new Uint32Array(F * maskIndex.length);
    const corner = [0, 0, 0];
    let o = 0;
    for (let f = 0; f < F; f++) {
      corner[0] = this.faces[3 * f];
      corner[1] = this.faces[3 * f + 1];
      corner[2] = this.faces[3 * f + 2];
      for (let gi = 0; gi < per2; gi++) {
        const kd = kind[gi];
        if (kd === 0) {
          ids[gi] = corner[argA[gi]];
        } else if (kd === 1) {
          const side = argA[gi];
          const a = corner[side], b = corner[NEXT[side]];
          const p = a < b ? argB[gi] : g - argB[gi];
          const tz = ctz(p);
          const j = k - tz;
          ids[gi] = this.edgeBlock[j] + this.faceEdges[3 * f + side] * (1 << (j - 1)) + ((p >> tz) >> 1);
        } else {
          const j = argA[gi];
          ids[gi] = this.interiorBlock[j] + f * this.interiorCount[j] + argB[gi];
        }
      }
      for (let t = 0; t < maskIndex.length; t++) out[o++] = ids[maskIndex[t]];
    }
    return out;
  }
}

const NEXT = [1, 2, 0];
const PREV = [2, 0, 1];

// What the stencils of the vertices new at the finer level (core/stream_refine.cpp) are read
// from: per new vertex its first and second use as a side midpoint (coarse face x 4 + side, -1:
// none), per coarse face side the corner opposite it in the face across (NONE: a boundary).
// The stencils themselves are assembled vertex by vertex (stencilOf): 32 bytes a vertex held
// for the whole level cost more in memory traffic than their few lookups.
function edgeUses(coarse, nc, fine, nf) {
  const F = coarse.length / 3;
  const added = nf - nc;
  const use = new Int32Array(added * 2);
  const count = new Uint8Array(added);
  for (let t = 0; t < F; t++) {
    const k0 = 12 * t;
    const m0 = fine[k0 + 1] - nc, m1 = fine[k0 + 5] - nc, m2 = fine[k0 + 2] - nc;
    use[2 * m0 + count[m0]++] = 4 * t;
    use[2 * m1 + count[m1]++] = 4 * t + 1;
    use[2 * m2 + count[m2]++] = 4 * t + 2;
  }
  // Every slot is written (no fill: TypedArray fill with a non-small integer is a slow path in V8).
  const opposite = new Uint32Array(F * 3);
  for (let i = 0; i < added; i++) {
    const u0 = use[2 * i];
    const t = u0 >> 2, j = u0 & 3;
    if (count[i] < 2) {
      use[2 * i + 1] = -1;
      opposite[3 * t + j] = NONE;
      continue;
    }
    const u1 = use[2 * i + 1];
    const u = u1 >> 2, jj = u1 & 3;
    opposite[3 * t + j] = coarse[3 * u + PREV[jj]];
    opposite[3 * u + jj] = coarse[3 * t + PREV[j]];
  }
  return { use, opposite };
}

// New vertex i's 8 stencil ids into st[0..8).
function stencilOf(st, coarse, use, opposite, i) {
  const u0 = use[2 * i], u1 = use[2 * i + 1];
  const f = 3 * (u0 >> 2), j = u0 & 3;
  st[0] = coarse[f + j];
  st[1] = coarse[f + NEXT[j]];
  st[2] = coarse[f + PREV[j]];
  st[4] = opposite[f + NEXT[j]];
  st[5] = opposite[f + PREV[j]];
  if (u1 >= 0) {
    const g = 3 * (u1 >> 2), jj = u1 & 3;
    st[3] = coarse[g + PREV[jj]];
    st[6] = opposite[g + NEXT[jj]];
    st[7] = opposite[g + PREV[jj]];
  } else {
    st[3] = NONE;
    st[6] = NONE;
    st[7] = NONE;
  }
}


// Level k's details (proto/stream_format.md, section k), vertex by vertex: the context class of
// each component (core/stream.cpp, detail_class) from the edge's end points, the three
// integers, then the position from the prediction.
// The level before's details to the full step (their bits below its coarse step), and its
// vertices placed again from them (core/stream.cpp, decode_stream).
function refineLevel(rc, probs, q, P, previous, step) {
  const st = new Uint32Array(8);
  const { use, opposite } = previous.uses;
  const scales = [2 ** previous.coarse, 2 ** previous.coarseT, 2 ** previous.coarseT];
  const o = 3 * CLASSES * INT_MODEL;
  for (let v = previous.first; v < previous.end; v++) {
    for (let c = 0; c < 3; c++) {
      const cq = q[3 * v + c];
      const full = cq * scales[c] + rc.int(probs, o + (2 * c + (cq === 0 ? 0 : 1)) * INT_MODEL);
      if (full >= 1073741824 || full <= -1073741824) throw corrupt();
      q[3 * v + c] = full;
    }
    stencilOf(st, previous.faces, use, opposite, v - previous.first);
    predictAndPlace(P, st, 0, v, q[3 * v] * step, q[3 * v + 1] * previous.tstep, q[3 * v + 2] * previous.tstep);
  }
}

// step, tstep: the level's coarse steps; classes take the end points' magnitudes in their units.
function decodeDetails(rc, probs, q, P, coarse, uses, nc, nf, nBase, step, tstep, coarseShift, coarseShiftT) {
  const st = new Uint32Array(8);
  const { use, opposite } = uses;
  // The range decoder's state in locals (RangeDecoder.bit and .int, unrolled): this loop is
  // nearly all of a stream's decode time.
  const buf = rc.b, end = rc.end;
  let pos = rc.pos, code = rc.code, range = rc.range;
  for (let v = nc; v < nf; v++) {
    stencilOf(st, coarse, use, opposite, v - nc);
    const a = st[0], b = st[1];
    const aKnown = a >= nBase, bKnown = b >= nBase;
    for (let c = 0; c < 3; c++) {
      let cls = 0;
      if (aKnown || bKnown) {
        let m = 0;
        if (aKnown) m = Math.abs(q[3 * a + c]);
        if (bKnown) m = Math.max(m, Math.abs(q[3 * b + c]));
        const len = 32 - Math.clz32(m >>> (c === 0 ? coarseShift : coarseShiftT));
        cls = 1 + (len < 6 ? len : 6);
      }
      const o = (c * CLASSES + cls) * INT_MODEL;
      // zero flag, then sign, then the length's unary bits, then the mantissa's first bit
      let value = 0;
      let i = o;
      let p = probs[i];
      let bound = (range >>> 11) * p;
      if (code < bound) {
        range = bound;
        probs[i] = p + ((2048 - p) >> 5);
      } else {
        code -= bound;
        range -= bound;
        probs[i] = p - (p >> 5);
        value = 1;
      }
      if (range < 16777216) {
        range = (range << 8) >>> 0;
        code = ((code << 8) | (pos < end ? buf[pos] : 0)) >>> 0;
        pos++;
      }
      if (value !== 0) {
        let negative = 0;
        i = o + 1;
        p = probs[i];
        bound = (range >>> 11) * p;
        if (code < bound) {
          range = bound;
          probs[i] = p + ((2048 - p) >> 5);
        } else {
          code -= bound;
          range -= bound;
          probs[i] = p - (p >> 5);
          negative = 1;
        }
        if (range < 16777216) {
          range = (range << 8) >>> 0;
          code = ((code << 8) | (pos < end ? buf[pos] : 0)) >>> 0;
          pos++;
        }
        let nb = 1;
        for (;;) {
          i = o + 1 + (nb < 24 ? nb : 24);
          p = probs[i];
          bound = (range >>> 11) * p;
          let more = 0;
          if (code < bound) {
            range = bound;
            probs[i] = p + ((2048 - p) >> 5);
          } else {
            code -= bound;
            range -= bound;
            probs[i] = p - (p >> 5);
            more = 1;
          }
          if (range < 16777216) {
            range = (range << 8) >>> 0;
            code = ((code << 8) | (pos < end ? buf[pos] : 0)) >>> 0;
            pos++;
          }
          if (!more) break;
          if (++nb > 31) throw corrupt();
        }
        let mag = 1;
        if (nb >= 2) {
          i = o + 26 + nb;
          p = probs[i];
          bound = (range >>> 11) * p;
          if (code < bound) {
            range = bound;
            probs[i] = p + ((2048 - p) >> 5);
            mag = 2;
          } else {
            code -= bound;
            range -= bound;
            probs[i] = p - (p >> 5);
            mag = 3;
          }
          if (range < 16777216) {
            range = (range << 8) >>> 0;
            code = ((code << 8) | (pos < end ? buf[pos] : 0)) >>> 0;
            pos++;
          }
          for (let r = nb - 2; r > 0; r--) {
            range >>>= 1;
            let bit = 0;
            if (code >= range) {
              code -= range;
              bit = 1;
            }
            mag = mag * 2 + bit;
            if (range < 16777216) {
              range = (range << 8) >>> 0;
              code = ((code << 8) | (pos < end ? buf[pos] : 0)) >>> 0;
              pos++;
            }
          }
        }
        if (mag >= 1073741824) throw corrupt();
        value = negative ? -mag : mag;
      }
      q[3 * v + c] = value;
    }
    predictAndPlace(P, st, 0, v, q[3 * v] * step, q[3 * v + 1] * tstep, q[3 * v + 2] * tstep);
  }
  rc.pos = pos;
  rc.code = code;
  rc.range = range;
}

export class StreamDecoder {
  constructor() {
    this.buf = new Uint8Array(0);
    this.size = 0;
    this.info = null;
    this.at = HEADER_BYTES; // start of the next section
    this.level = -1; // last level decoded
    this.levelEnd = [];
    this.previous = null;
  }

  // Appends bytes; returns the levels they completed: {level, vertices, faces, positions
  // (Float64Array, xyz), indices (Uint32Array)}.
  push(chunk) {
    if (this.size + chunk.length > this.buf.length) {
      const grown = new Uint8Array(Math.max(this.size + chunk.length, this.buf.length * 2, 1 << 16));
      grown.set(this.buf.subarray(0, this.size));
      this.buf = grown;
    }
    this.buf.set(chunk, this.size);
    this.size += chunk.length;
    const out = [];
    if (!this.info) {
      if (this.size >= 4 && !(this.buf[0] === 0x50 && this.buf[1] === 0x44 && this.buf[2] === 0x4d && this.buf[3] === 0x53))
        throw new StreamError('stream_bad_magic', 'not a pdemesh stream (no PDMS magic)');
      if (this.size < HEADER_BYTES) return out;
      this.readHeader();
    }
    while (this.level < this.info.levels) {
      const at = this.at;
      if (this.size - at < 4) break;
      const n = u32(this.buf, at);
      if (this.size - at - 4 < n + 4) break;
      if (u32(this.buf, at + 4 + n) !== crc32(this.buf, at + 4, at + 4 + n))
        throw new StreamError('stream_checksum_mismatch', `section ${this.level + 1} has a wrong CRC-32`);
      out.push(this.decodeSection(at + 4, at + 4 + n));
      this.at = at + 8 + n;
      this.levelEnd.push(this.at);
    }
    if (this.level === this.info.levels && this.size > this.at)
      throw new StreamError('stream_trailing_bytes', "bytes follow the stream's last level");
    return out;
  }

  // Whether the whole stream has been decoded.
  get complete() {
    return this.info !== null && this.level === this.info.levels;
  }

  readHeader() {
    const b = this.buf;
    const version = b[4] | (b[5] << 8);
    if (version !== VERSION)
      throw new StreamError('stream_unsupported_version', `stream format version ${version} (this reader knows ${VERSION})`);
    if (u32(b, 52) !== crc32(b, 0, 52)) throw new StreamError('stream_checksum_mismatch', "the header's CRC-32 is wrong");
    const view = new DataView(b.buffer, b.byteOffset, HEADER_BYTES);
    const info = {
      version,
      levels: b[8],
      positionBits: b[9],
      tangentShift: b[10],
      baseVertices: u32(b, 12),
      baseFaces: u32(b, 16),
      origin: [view.getFloat64(20, true), view.getFloat64(28, true), view.getFloat64(36, true)],
      step: view.getFloat64(44, true),
    };
    if (b[6] || b[7] || b[11] || info.levels > MAX_LEVELS || info.positionBits < 8 || info.positionBits > 24 ||
        info.tangentShift > 8 || info.baseVertices === 0 || info.baseVertices >= MAX_BASE || info.baseFaces === 0 ||
        info.baseFaces >= MAX_BASE || !(info.step > 0) || !Number.isFinite(info.step) || !info.origin.every(Number.isFinite))
      throw new StreamError('stream_bad_header', "the stream header's counts or parameters are out of range");
    if (info.baseFaces * 4 ** info.levels >= 2 ** 31) throw new StreamError('stream_too_large', "the stream's levels exceed 2^31 faces");
    this.info = info;
  }

  decodeSection(begin, end) {
    const info = this.info;
    const k = this.level + 1;
    // Level sections start with their tangential step's shift over the step and their normal and
    // tangential coarse shifts (0 for the finest level: nothing would refine it).
    const shift = k === 0 ? 0 : this.buf[begin];
    const coarse = k === 0 ? 0 : this.buf[begin + 1];
    const coarseT = k === 0 ? 0 : this.buf[begin + 2];
    if (k > 0 && (end - begin < 3 || shift + coarseT > 24 || coarse > MAX_COARSE_SHIFT || coarseT > MAX_COARSE_SHIFT ||
        (k === info.levels && (coarse !== 0 || coarseT !== 0))))
      throw corrupt();
    const rc = new RangeDecoder(this.buf, k === 0 ? begin : begin + 3, end);
    if (k === 0) {
      const n = info.baseVertices;
      const F = info.baseFaces;
      const probs = newModels(3 + 6);
      const faces = new Uint32Array(F * 3);
      let previous = 0;
      for (let f = 0; f < F; f++) {
        const v0 = previous + rc.int(probs, 0);
        const v1 = v0 + rc.int(probs, INT_MODEL);
        const v2 = v0 + rc.int(probs, 2 * INT_MODEL);
        if (v0 < 0 || v0 >= n || v1 < 0 || v1 >= n || v2 < 0 || v2 >= n) throw corrupt('a base face names a vertex out of range');
        faces[3 * f] = v0;
        faces[3 * f + 1] = v1;
        faces[3 * f + 2] = v2;
        previous = v0;
      }
      const earlier = Array.from({ length: n }, () => []);
      for (let f = 0; f < F; f++)
        for (let s = 0; s < 3; s++) {
          const a = faces[3 * f + s], b = faces[3 * f + ((s + 1) % 3)];
          const lo = Math.min(a, b), hi = Math.max(a, b);
          if (!earlier[hi].includes(lo)) earlier[hi].push(lo);
        }
      const grid = new Float64Array(n * 3);
      for (let v = 0; v < n; v++)
        for (let c = 0; c < 3; c++) {
          const e = earlier[v];
          let pred;
          if (e.length === 0) pred = v === 0 ? 0 : grid[3 * (v - 1) + c];
          else {
            let sum = 0;
            for (const u of e) sum += grid[3 * u + c];
            pred = Math.trunc((sum + Math.floor(e.length / 2)) / e.length);
          }
          grid[3 * v + c] = pred + rc.int(probs, (3 + 2 * c + (e.length === 0 ? 1 : 0)) * INT_MODEL);
          if (Math.abs(grid[3 * v + c]) > 2 ** 40) throw corrupt();
        }
      if (!rc.clean()) throw corrupt();
      this.topology = new NestedTopology(n, faces);
      this.faces = faces;
      this.positions = new Float64Array(n * 3);
      for (let v = 0; v < n; v++)
        for (let c = 0; c < 3; c++) this.positions[3 * v + c] = info.origin[c] + grid[3 * v + c] * info.step;
      this.q = new Int32Array(n * 3);
    } else {
      const topo = this.topology;
      const nc = topo.vertexCount(k - 1);
      const nf = topo.vertexCount(k);
      const fine = topo.levelFaces(k);
      const uses = edgeUses(this.faces, nc, fine, nf);
      const P = new Float64Array(nf * 3);
      P.set(this.positions);
      const q = new Int32Array(nf * 3);
      q.set(this.q);
      const probs = newModels(3 * CLASSES + 3 * REFINE_CLASSES);
      if (this.previous && (this.previous.coarse > 0 || this.previous.coarseT > 0)) refineLevel(rc, probs, q, P, this.previous, info.step);
      const tstep = info.step * 2 ** shift;
      decodeDetails(rc, probs, q, P, this.faces, uses, nc, nf, info.baseVertices, info.step * 2 ** coarse, tstep * 2 ** coarseT, coarse, coarseT);
      if (!rc.clean()) throw corrupt();
      // What the next section needs to refine this level's vertices.
      this.previous = { coarse, coarseT, faces: this.faces, uses, first: nc, end: nf, tstep };
      this.faces = fine;
      this.positions = P;
      this.q = q;
    }
    this.level = k;
    return {
      level: k,
      vertices: this.positions.length / 3,
      faces: this.faces.length / 3,
      positions: this.positions,
      indices: this.faces,
    };
  }
}

// core/stream_refine.cpp's predict_refined and core/stream.cpp's apply_detail, in their order.
function predictAndPlace(P, st, s, v, dn, dt, db) {
  const a = 3 * st[s], b = 3 * st[s + 1], c = 3 * st[s + 2];
  const ax = P[a], ay = P[a + 1], az = P[a + 2];
  const bx = P[b], by = P[b + 1], bz = P[b + 2];
  const cx = P[c], cy = P[c + 1], cz = P[c + 2];
  let px, py, pz;
  // n = cross(b - a, c - a)
  let ux = bx - ax, uy = by - ay, uz = bz - az;
  let vx = cx - ax, vy = cy - ay, vz = cz - az;
  let nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
  const twoFaces = st[s + 3] !== NONE;
  let wings = twoFaces;
  for (let w = 4; w < 8; w++) wings = wings && st[s + w] !== NONE;
  if (twoFaces) {
    const d = 3 * st[s + 3];
    const dx = P[d], dy = P[d + 1], dz = P[d + 2];
    ux = ax - bx; uy = ay - by; uz = az - bz;
    vx = dx - bx; vy = dy - by; vz = dz - bz;
    nx = nx + (uy * vz - uz * vy);
    ny = ny + (uz * vx - ux * vz);
    nz = nz + (ux * vy - uy * vx);
    if (wings) {
      const e = 3 * st[s + 4], f = 3 * st[s + 5], g = 3 * st[s + 6], h = 3 * st[s + 7];
      const wx = P[e] + P[f] + P[g] + P[h];
      const wy = P[e + 1] + P[f + 1] + P[g + 1] + P[h + 1];
      const wz = P[e + 2] + P[f + 2] + P[g + 2] + P[h + 2];
      px = (ax + bx) * 0.5 + (cx + dx) * 0.125 - wx * 0.0625;
      py = (ay + by) * 0.5 + (cy + dy) * 0.125 - wy * 0.0625;
      pz = (az + bz) * 0.5 + (cz + dz) * 0.125 - wz * 0.0625;
    } else {
      px = (ax + bx) * 0.375 + (cx + dx) * 0.125;
      py = (ay + by) * 0.375 + (cy + dy) * 0.125;
      pz = (az + bz) * 0.375 + (cz + dz) * 0.125;
    }
  } else {
    px = (ax + bx) * 0.5;
    py = (ay + by) * 0.5;
    pz = (az + bz) * 0.5;
  }
  const nl = Math.sqrt(nx * nx + ny * ny + nz * nz);
  if (nl > 0) {
    nx = nx / nl; ny = ny / nl; nz = nz / nl;
  } else {
    nx = 0; ny = 0; nz = 1;
  }
  const o = 3 * v;
  // No tangential detail (most vertices with the normal fit): the tangent frame multiplies zeros
  // (p + n dn + 0 is p + n dn, but for the sign of a zero).
  if (dt === 0 && db === 0) {
    P[o] = px + nx * dn;
    P[o + 1] = py + ny * dn;
    P[o + 2] = pz + nz * dn;
    return;
  }
  const ex = bx - ax, ey = by - ay, ez = bz - az;
  const en = ex * nx + ey * ny + ez * nz;
  let tx = ex - nx * en, ty = ey - ny * en, tz = ez - nz * en;
  let tl = Math.sqrt(tx * tx + ty * ty + tz * tz);
  if (!(tl > 0)) {
    const rx = Math.abs(nx) < 0.9 ? 1 : 0, ry = Math.abs(nx) < 0.9 ? 0 : 1, rz = 0;
    tx = ny * rz - nz * ry; ty = nz * rx - nx * rz; tz = nx * ry - ny * rx;
    tl = Math.sqrt(tx * tx + ty * ty + tz * tz);
  }
  tx = tx / tl; ty = ty / tl; tz = tz / tl;
  const bxx = ny * tz - nz * ty, byy = nz * tx - nx * tz, bzz = nx * ty - ny * tx;
  P[o] = px + (nx * dn + tx * dt + bxx * db);
  P[o + 1] = py + (ny * dn + ty * dt + byy * db);
  P[o + 2] = pz + (nz * dn + tz * dt + bzz * db);
}

// The whole stream (or a prefix) at once: {info, levels: [...]} up to maxLevel (-1: all).
export function decodeStream(bytes, maxLevel = -1) {
  const d = new StreamDecoder();
  const levels = d.push(bytes);
  if (!d.info) throw new StreamError('stream_truncated', 'the stream ends inside its header');
  if (levels.length === 0) throw new StreamError('stream_truncated', 'the stream ends before its base mesh is complete');
  return { info: d.info, levels: maxLevel >= 0 ? levels.slice(0, maxLevel + 1) : levels, levelEnd: d.levelEnd };
}
