// Browser half of the render check (tests/js/lib/render_compare.mjs drives it): loads glTF/GLB
// assets with three.js and draws them from fixed cameras into fixed-size images. Two passes per
// view: the shaded image, and a coverage mask (every surface white on black, both sides), so the
// silhouette does not depend on guessing which pixels are background.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { specTextureTransforms } from '/viewer/texture_transform.js';
import { DRACOLoader } from 'three/addons/loaders/DRACOLoader.js';
import { RoomEnvironment } from 'three/addons/environments/RoomEnvironment.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';
import { viewFigures } from '/lib/render_metrics.mjs';

const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true, alpha: false });
renderer.setPixelRatio(1);
renderer.outputColorSpace = THREE.SRGBColorSpace;
renderer.toneMapping = THREE.NoToneMapping;
document.body.appendChild(renderer.domElement);

const draco = new DRACOLoader();
draco.setDecoderPath('/three/examples/jsm/libs/draco/gltf/');
const loader = new GLTFLoader();
loader.setDRACOLoader(draco);
loader.setMeshoptDecoder(MeshoptDecoder);   // gltfpack -c/-cc output (EXT_meshopt_compression)

const assets = new Map();      // key -> loaded scene, until drawn
const drawings = new Map();    // key -> [{ rgb, mask }] per view, until dropped
let roomEnvironment = null;
const maskMaterial = new THREE.MeshBasicMaterial({ color: 0xffffff, side: THREE.DoubleSide });

// A bare Draco file has no material: it gets the plain one issue 16 gives inputs without a material
// (metallic 0, mid roughness), with its vertex colours if it has any (DRACOLoader reads them as
// sRGB, as PLY and Draco tools write them).
async function loadDraco(url) {
  const geometry = await draco.loadAsync(url);
  if (!geometry.attributes.normal) geometry.computeVertexNormals();
  const material = new THREE.MeshStandardMaterial({ color: 0xffffff, metalness: 0, roughness: 0.5,
                                                    vertexColors: !!geometry.attributes.color });
  const group = new THREE.Group();
  group.add(new THREE.Mesh(geometry, material));
  return group;
}

function triangles(object) {
  let n = 0;
  object.traverse((o) => {
    if (!o.isMesh || !o.geometry) return;
    const g = o.geometry;
    const count = g.index ? g.index.count : g.attributes.position.count;
    n += Math.floor(count / 3) * (o.isInstancedMesh ? o.count : 1);
  });
  return n;
}

// Geometry and textures are freed; materials are not, because disposing the last material of a
// shader program deletes the program, and SwiftShader takes about a second to compile the next
// asset's (the same) one again.
function dispose(object) {
  object.traverse((o) => {
    if (o.geometry) o.geometry.dispose();
    for (const m of [].concat(o.material || [])) {
      for (const v of Object.values(m)) if (v && v.isTexture) v.dispose();
    }
  });
}

// Unit directions spread evenly over the sphere (Fibonacci lattice): never straight up or down, so
// the up vector below is always defined. The lattice is turned by AZIMUTH so that none of the 8
// default views lies within 7 degrees of a coordinate plane: an axis-aligned flat asset is never
// seen edge-on (an unturned lattice sees the z = 0 plane edge-on in its first view).
const AZIMUTH = 0.911;
function directions(n) {
  const golden = Math.PI * (3 - Math.sqrt(5));
  return Array.from({ length: n }, (_, i) => {
    const y = 1 - (2 * (i + 0.5)) / n;
    const r = Math.sqrt(1 - y * y);
    const a = golden * i + AZIMUTH;
    return new THREE.Vector3(r * Math.cos(a), y, r * Math.sin(a));
  });
}

function toBase64(bytes) {
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  return btoa(s);
}

function lights(scene, mode) {
  const key = new THREE.DirectionalLight(0xffffff, mode === 'room' ? 1.0 : 2.0);
  scene.add(key);
  scene.add(key.target);
  if (mode === 'room') {
    if (!roomEnvironment) {
      const pmrem = new THREE.PMREMGenerator(renderer);
      roomEnvironment = pmrem.fromScene(new RoomEnvironment(), 0.04).texture;
      pmrem.dispose();
    }
    scene.environment = roomEnvironment;
  } else {
    scene.add(new THREE.HemisphereLight(0xffffff, 0x666666, 1.0));
  }
  return key;
}

window.renderCheck = {
  glRenderer() {
    const gl = renderer.getContext();
    const ext = gl.getExtension('WEBGL_debug_renderer_info');
    return ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
  },

  async load(key, url) {
    const gltf = url.toLowerCase().endsWith('.drc') ? { scene: await loadDraco(url) } : await loader.loadAsync(url);
    specTextureTransforms(gltf.scene);
    assets.set(key, gltf.scene);
    const box = new THREE.Box3().setFromObject(gltf.scene, true);
    // The frame: centred on the box, radius the farthest vertex from that centre (tighter than half
    // the box diagonal, so a round asset fills the image as much as a boxy one).
    const center = box.getCenter(new THREE.Vector3());
    let radius = 0;
    const v = new THREE.Vector3();
    gltf.scene.updateMatrixWorld(true);
    gltf.scene.traverse((o) => {
      const p = o.isMesh && o.geometry?.attributes.position;
      if (!p) return;
      for (let i = 0; i < p.count; i++) {
        radius = Math.max(radius, v.fromBufferAttribute(p, i).applyMatrix4(o.matrixWorld).distanceTo(center));
      }
    });
    return { triangles: triangles(gltf.scene), empty: box.isEmpty(), center: center.toArray(), radius };
  },

  unload(key) {
    const object = assets.get(key);
    if (object) dispose(object);
    assets.delete(key);
  },

  // o: { center, radius, views, size, supersample, background: [r, g, b] 0-255 sRGB, lighting, fov }
  // Keeps per view rgb (size^2 x 3 bytes, rows top down, each the mean of supersample^2 samples)
  // and mask (one bit per sample); the images stay here, figures() and images() read them.
  render(key, o) {
    const object = assets.get(key);
    if (!object) throw new Error(`asset ${key} is not loaded`);
    const ss = o.supersample, full = o.size * ss;
    renderer.setSize(full, full, false);
    const scene = new THREE.Scene();
    scene.add(object);
    const key_ = lights(scene, o.lighting);
    const bg = new THREE.Color().setRGB(o.background[0] / 255, o.background[1] / 255, o.background[2] / 255,
                                        THREE.SRGBColorSpace);
    const black = new THREE.Color(0, 0, 0);
    const center = new THREE.Vector3(...o.center);
    const half = THREE.MathUtils.degToRad(o.fov / 2);
    const distance = o.radius / Math.sin(half) * 1.05;
    const gl = renderer.getContext();
    const raw = new Uint8Array(full * full * 4);
    const out = [];
    for (const dir of directions(o.views)) {
      const camera = new THREE.PerspectiveCamera(o.fov, 1, 0.02 * o.radius, distance + 4 * o.radius);
      camera.position.copy(center).addScaledVector(dir, distance);
      camera.up.set(0, 1, 0);
      camera.lookAt(center);
      camera.updateMatrixWorld();
      // The key light comes from above and to the left of the camera, the same for every view and
      // every asset, so shading (and normal-map detail) shows while the base colour stays visible.
      const right = new THREE.Vector3().setFromMatrixColumn(camera.matrixWorld, 0);
      const up = new THREE.Vector3().setFromMatrixColumn(camera.matrixWorld, 1);
      key_.position.copy(center).addScaledVector(dir, distance).addScaledVector(up, 0.7 * distance)
        .addScaledVector(right, -0.5 * distance);
      key_.target.position.copy(center);

      scene.background = bg;
      scene.overrideMaterial = null;
      renderer.render(scene, camera);
      gl.readPixels(0, 0, full, full, gl.RGBA, gl.UNSIGNED_BYTE, raw);
      const rgb = new Uint8Array(o.size * o.size * 3);
      for (let y = 0; y < o.size; y++) {
        for (let x = 0; x < o.size; x++) {
          let r = 0, g = 0, b = 0;
          for (let j = 0; j < ss; j++) {
            const row = full - 1 - (y * ss + j);   // readPixels rows go bottom up
            for (let i = 0; i < ss; i++) {
              const p = (row * full + x * ss + i) * 4;
              r += raw[p]; g += raw[p + 1]; b += raw[p + 2];
            }
          }
          const q = (y * o.size + x) * 3, n = ss * ss;
          rgb[q] = Math.round(r / n); rgb[q + 1] = Math.round(g / n); rgb[q + 2] = Math.round(b / n);
        }
      }

      scene.background = black;
      scene.overrideMaterial = maskMaterial;
      renderer.render(scene, camera);
      gl.readPixels(0, 0, full, full, gl.RGBA, gl.UNSIGNED_BYTE, raw);
      const mask = new Uint8Array(Math.ceil(full * full / 8));
      for (let y = 0; y < full; y++) {
        const row = full - 1 - y;
        for (let x = 0; x < full; x++) {
          if (raw[(row * full + x) * 4] > 127) { const bit = y * full + x; mask[bit >> 3] |= 1 << (bit & 7); }
        }
      }
      out.push({ rgb, mask });
    }
    scene.remove(object);
    drawings.set(key, out);
    return out.length;
  },

  figures(a, b, o) {
    const va = drawings.get(a), vb = drawings.get(b);
    if (!va || !vb || va.length !== vb.length) throw new Error(`drawings ${a} and ${b} do not match`);
    return va.map((v, k) => viewFigures(v, vb[k], o));
  },

  images(key) {
    return drawings.get(key).map((v) => ({ rgb: toBase64(v.rgb), mask: toBase64(v.mask) }));
  },

  drop(key) {
    drawings.delete(key);
  },
};
window.renderCheckReady = true;
