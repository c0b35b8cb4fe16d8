// Minimal PNG encoder (8-bit RGB or RGBA, filter "none" per row, zlib from node) for the synthetic
// test textures and for the images the render check writes for a person to look at. Decoding is
// left to the browser, which is the decoder that matters for what a viewer shows.
import zlib from 'node:zlib';

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();

function crc32(bytes) {
  let c = 0xffffffff;
  for (const b of bytes) c = CRC_TABLE[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

function chunk(type, data) {
  const out = Buffer.alloc(12 + data.length);
  out.writeUInt32BE(data.length, 0);
  out.write(type, 4, 'latin1');
  Buffer.from(data.buffer, data.byteOffset, data.byteLength).copy(out, 8);
  out.writeUInt32BE(crc32(out.subarray(4, 8 + data.length)), 8 + data.length);
  return out;
}

// pixels: width * height * channels bytes, rows top to bottom; channels 3 (RGB) or 4 (RGBA).
export function encodePng(width, height, channels, pixels) {
  if (channels !== 3 && channels !== 4) throw new Error('encodePng: channels must be 3 or 4');
  if (pixels.length !== width * height * channels) throw new Error('encodePng: pixel count does not match');
  const stride = width * channels;
  const raw = Buffer.alloc((stride + 1) * height);
  for (let y = 0; y < height; y++) {
    raw[y * (stride + 1)] = 0;
    Buffer.from(pixels.buffer, pixels.byteOffset + y * stride, stride).copy(raw, y * (stride + 1) + 1);
  }
  const header = Buffer.alloc(13);
  header.writeUInt32BE(width, 0);
  header.writeUInt32BE(height, 4);
  header[8] = 8;                          // bit depth
  header[9] = channels === 4 ? 6 : 2;     // colour type: RGBA or RGB
  header[10] = 0;                         // deflate
  header[11] = 0;                         // adaptive filtering (we always pick "none")
  header[12] = 0;                         // no interlace
  return Buffer.concat([
    Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]),
    chunk('IHDR', header),
    chunk('IDAT', zlib.deflateSync(raw, { level: 9 })),
    chunk('IEND', new Uint8Array(0)),
  ]);
}
