// KHR_texture_transform as the extension defines it: uv' = T * R * S * uv. The GLTFLoader of the
// three.js in web/ maps the extension onto Texture.offset/rotation/repeat, which three composes as
// T * S * R (three.js issues 15831 and 34032, fixed upstream in July 2026). With a rotation and a
// non-uniform scale, an original then draws with a skewed texture, unlike the levels baked from it
// by the spec. The viewer's "original" toggle and the render tests (tests/js/lib/render_page.mjs)
// both draw the spec through this.
const SLOTS = ['map', 'normalMap', 'roughnessMap', 'metalnessMap', 'aoMap', 'emissiveMap', 'alphaMap'];

export function specTextureTransforms(root) {
  root.traverse((o) => {
    for (const m of [].concat(o.material || [])) {
      for (const slot of SLOTS) {
        const t = m[slot];
        if (!t || t.rotation === 0 || t.repeat.x === t.repeat.y) continue;
        const c = Math.cos(t.rotation), s = Math.sin(t.rotation);
        t.matrixAutoUpdate = false;
        t.matrix.set(c * t.repeat.x, s * t.repeat.y, t.offset.x, -s * t.repeat.x, c * t.repeat.y, t.offset.y, 0, 0, 1);
      }
    }
  });
}
