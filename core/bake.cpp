// Baking the original's appearance into the atlas (core/bake.h): every atlas texel inside a chart
// maps back to a base-face point, through the inverse parameterization to an original surface
// point, where the original material is evaluated; per-level normal maps express the original's
// shading normal there in each level's tangent frame.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/bake.h"
#include "core/bake_texture.h"
#include "core/normals.h"
#include "core/parallel.h"

namespace pdemesh {

namespace {

using bake_detail::Rgba;
using bake_detail::SourceTexture;
using Clock = std::chrono::steady_clock;

constexpr int kMaxSupersample = 4;
// BakeOptions::supersample = 0 (auto) takes one sample a texel from this many texels per original
// face on (see the loop). Was 32; at 8, bunny_hr into 1024^2 (12 texels a face) bakes in 0.25 s
// instead of 0.50 s, which keeps baking within +50 % of the job; four samples gained Duck at 256^2
// (10.7 texels a face) 0.1 dB on level 2 and 0.7 dB on level 4.
constexpr double kAutoTexelsPerFace = 8;
// Texel rows per work item of the texel loop.
constexpr int kBandRows = 4;

Error bad_input(const std::string& what) {
  return make_error(ErrorKind::invalid_input, "bake_bad_input", what);
}

// What a level gets when the input had no material. Same as default_material() (core/appearance.h),
// kept here so that the baker does not depend on the readers' translation unit.
Material plain_material() {
  Material m;
  m.name = "default";
  m.base_color_factor = {0.8, 0.8, 0.8, 1};
  m.metallic_factor = 0;
  m.roughness_factor = 0.5;
  return m;
}

int alpha_rank(AlphaMode m) { return m == AlphaMode::blend ? 2 : (m == AlphaMode::mask ? 1 : 0); }

// A texture reference resolved for sampling: the pyramid and the UV transform as a 2x3 matrix.
struct BoundTexture {
  const SourceTexture* texture = nullptr;
  int texcoord = 0;
  double m00 = 1, m01 = 0, m10 = 0, m11 = 1, tx = 0, ty = 0;  // uv' = M uv + t
  TextureWrap wrap_s = TextureWrap::repeat, wrap_t = TextureWrap::repeat;
  TextureFilter mag = TextureFilter::linear;
  explicit operator bool() const { return texture != nullptr; }

  // jx, jy: how far one sample step moves in this texture's UV set (before the transform).
  Rgba sample(const Vec2 uv[2], const Vec2 jx[2], const Vec2 jy[2]) const {
    const Vec2& w = uv[texcoord];
    const double u = m00 * w.x + m01 * w.y + tx, v = m10 * w.x + m11 * w.y + ty;
    const Vec2& a = jx[texcoord];
    const Vec2& b = jy[texcoord];
    const double ax = (m00 * a.x + m01 * a.y) * texture->width(),
                 ay = (m10 * a.x + m11 * a.y) * texture->height();
    const double bx = (m00 * b.x + m01 * b.y) * texture->width(),
                 by = (m10 * b.x + m11 * b.y) * texture->height();
    const double footprint2 = std::max(ax * ax + ay * ay, bx * bx + by * by);
    return texture->sample(u, v, footprint2, wrap_s, wrap_t, mag);
  }
};

struct BoundMaterial {
  Material m;
  bool used = false;  // some face has it
  BoundTexture base, mr, normal, occlusion, emissive;
  std::array<float, 3> emissive_linear{0, 0, 0};  // factor x strength
};

// Per sample: where it lies on the base and on the original, and the original's UVs there.
struct Sample {
  FaceId base_face = kInvalidId;
  std::array<double, 3> base_bary{};
  Vec2 atlas_uv;
  OriginalPoint op;
  Vec2 uv[2];
  bool placed = false;  // inside a base face of the chart
  bool mapped = false;  // and mapped onto the original
};

// A chart as the texel loop walks it: its texel box and the inverse affine maps of its faces.
struct ChartWalk {
  int x0 = 0, x1 = 0, y0 = 0, y1 = 0;  // texel box [x0, x1) x [y0, y1)
  std::array<FaceId, 2> faces{kInvalidId, kInvalidId};
  // Per face: bary[1..2] = inv * (uv - origin).
  std::array<std::array<double, 6>, 2> inverse{};
};

// One level's normal-map frame lookup: the level face under an atlas point and its interpolated
// normal and tangent.
struct LevelFrame {
  const TexturedLevel* level = nullptr;
  int k = 0;
  std::vector<std::array<FaceId, 3>> across;   // per face: the face across the side opposite corner i
  std::vector<std::array<double, 6>> inverse;  // per face: UV -> weights 1 and 2 (as inverse_placement)

  void build(const TexturedLevel& l, std::size_t base_faces) {
    level = &l;
    k = 0;
    while ((base_faces << (2 * k)) < l.mesh.faces.size()) ++k;
    const std::size_t nf = l.mesh.faces.size();
    across.assign(nf, {kInvalidId, kInvalidId, kInvalidId});
    std::vector<std::pair<std::uint64_t, std::uint32_t>> half(3 * nf);
    for (std::size_t f = 0; f < nf; ++f)
      for (int i = 0; i < 3; ++i) {
        const VertexId a = l.level_vertex[l.mesh.faces[f][(i + 1) % 3]],
                       b = l.level_vertex[l.mesh.faces[f][(i + 2) % 3]];
        half[3 * f + i] = {(std::uint64_t{std::min(a, b)} << 32) | std::max(a, b),
                           static_cast<std::uint32_t>(3 * f + i)};
      }
    std::sort(half.begin(), half.end());
    inverse.resize(nf);
    for (std::size_t f = 0; f < nf; ++f) {
      const Triangle& c = l.mesh.faces[f];
      const Vec2 a = l.uv[c[0]], du = l.uv[c[1]] - a, dv = l.uv[c[2]] - a;
      const double det = cross(du, dv);
      const double inv = det != 0 ? 1.0 / det : 0.0;
      inverse[f] = {a.x, a.y, dv.y * inv, -dv.x * inv, -du.y * inv, du.x * inv};
    }
    for (std::size_t i = 0; i + 1 < half.size(); ++i) {
      if (half[i].first != half[i + 1].first) continue;
      const std::uint32_t p = half[i].second, q = half[i + 1].second;
      across[p / 3][p % 3] = q / 3;
      across[q / 3][q % 3] = p / 3;
      ++i;
    }
  }

  std::array<double, 3> uv_weights(FaceId t, const Vec2& p) const {
    const std::array<double, 6>& m = inverse[t];
    const double dx = p.x - m[0], dy = p.y - m[1];
    const double l1 = m[2] * dx + m[3] * dy, l2 = m[4] * dx + m[5] * dy;
    return {1 - l1 - l2, l1, l2};
  }

  // The level face of base face f under atlas point p (barycentric weights `bary` in f): the
  // face found last (`cache`, per thread) when it still holds p, else the uniform mask's face;
  // relaxed interior points move a face's corners a little, so a short walk in UV finishes.
  // n, t: the interpolated vertex normal and tangent; b: the interpolated per-vertex bitangents
  // cross(n, t) * w (unit), as three.js's vertex shader makes them; none normalized yet.
  void frame(FaceId f, const std::array<double, 3>& bary, const Vec2& p, FaceId& cache, Vec3& n, Vec3& t,
             Vec3& b, float& w) const {
    FaceId face = kInvalidId;
    std::array<double, 3> lw{};
    if (cache != kInvalidId && (cache >> (2 * k)) == f) {
      lw = uv_weights(cache, p);
      if (std::min({lw[0], lw[1], lw[2]}) >= -1e-9) face = cache;
    }
    if (face == kInvalidId) {
      double l0 = bary[0], l1 = bary[1], l2 = bary[2];
      std::size_t local = 0;
      for (int j = 0; j < k; ++j) {
        int child;
        if (l0 >= 0.5)
          child = 0, l0 = 2 * l0 - 1, l1 *= 2, l2 *= 2;
        else if (l1 >= 0.5)
          child = 1, l0 *= 2, l1 = 2 * l1 - 1, l2 *= 2;
        else if (l2 >= 0.5)
          child = 2, l0 *= 2, l1 *= 2, l2 = 2 * l2 - 1;
        else {
          child = 3;
          const double m0 = 1 - 2 * l2, m1 = 1 - 2 * l0, m2 = 1 - 2 * l1;
          l0 = m0, l1 = m1, l2 = m2;
        }
        local = 4 * local + child;
      }
      face = static_cast<FaceId>((std::size_t{f} << (2 * k)) + local);
      lw = uv_weights(face, p);
      for (int step = 0; step < 16; ++step) {
        const int worst = lw[0] <= lw[1] && lw[0] <= lw[2] ? 0 : (lw[1] <= lw[2] ? 1 : 2);
        if (lw[worst] >= -1e-9) break;
        const FaceId next = across[face][worst];
        if (next == kInvalidId || (next >> (2 * k)) != f) break;
        const std::array<double, 3> nw = uv_weights(next, p);
        if (std::min({nw[0], nw[1], nw[2]}) <= lw[worst]) break;  // no progress: keep the nearer face
        face = next;
        lw = nw;
      }
      cache = face;
    }
    double sum = 0;
    for (double& x : lw) sum += (x = std::max(0.0, x));
    if (sum > 0)
      for (double& x : lw) x /= sum;
    const Triangle& c = level->mesh.faces[face];
    n = Vec3{};
    t = Vec3{};
    b = Vec3{};
    for (int i = 0; i < 3; ++i) {
      const Vec3& ni = level->mesh.normals[c[i]];
      n += ni * lw[i];
      const auto& tg = level->tangents[c[i]];
      const Vec3 ti{tg[0], tg[1], tg[2]};
      t += ti * lw[i];
      b += normalized(cross(ni, ti) * tg[3]) * lw[i];
    }
    w = level->tangents[c[0]][3];
  }
};

// The normal-map value that a viewer turns back into `target`. Viewers decode
// normalize(T x + B y + N z) with T, B, N the interpolated tangent, bitangent and normal, each
// normalized but not made orthogonal (three.js: bitangents from cross(n, t) * w per vertex, then
// interpolated). Where a level's vertex normals vary a lot across a face (a box's corners: 55
// degrees), that frame is far from orthonormal, and projecting onto an orthonormalized one left
// BoxTextured level 0 at 35.8 dB; solving T x + B y + N z = target exactly and normalizing (the
// decoder normalizes anyway) gives the viewer the target itself. Gram-Schmidt where the frame is
// degenerate.
Vec3 tangent_space(const Vec3& target, Vec3 n, Vec3 t, Vec3 b, float w) {
  const double nn = dot(n, n);
  if (!(nn > 0)) return Vec3{0, 0, 1};
  n *= 1.0 / std::sqrt(nn);
  const double tl = dot(t, t), bl = dot(b, b);
  if (tl > 0 && bl > 0) {
    t *= 1.0 / std::sqrt(tl);
    b *= 1.0 / std::sqrt(bl);
    // Cramer's rule on the columns t, b, n.
    const double det = dot(t, cross(b, n));
    if (std::abs(det) > 0.2) {
      const Vec3 m{dot(target, cross(b, n)) / det, dot(t, cross(target, n)) / det,
                   dot(t, cross(b, target)) / det};
      const double mm = dot(m, m);
      if (mm > 0 && m[2] > 0) return m * (1.0 / std::sqrt(mm));
    }
  }
  t -= n * dot(n, t);
  const double tt = dot(t, t);
  if (!(tt > 0)) return Vec3{0, 0, 1};
  t *= 1.0 / std::sqrt(tt);
  const Vec3 bo = cross(n, t) * w;
  return Vec3{dot(target, t), dot(target, bo), dot(target, n)};
}

// Everything the texel loop reads, resolved once.
struct Baker {
  const BakeInput& in;
  const BakeOptions& opt;
  const TriangleMesh& original;
  const Appearance& app;
  const VertexAttributes& attr;
  std::vector<BoundMaterial> materials;
  std::map<std::pair<int, bool>, std::unique_ptr<SourceTexture>> textures;
  std::vector<Vec3> original_normals;  // per cleaned vertex, when the input has no NORMAL
  AlphaMode alpha_mode = AlphaMode::opaque;
  double emissive_scale = 0;       // the largest emissive channel of any material (0: no emissive map)
  std::vector<LevelFrame> frames;  // levels that get a normal map
  std::vector<int> frame_level;    // their level index
  std::vector<std::string> warnings;
  std::array<bool, 2> uv_used{false, false};  // some texture reads TEXCOORD_0 / _1

  Baker(const BakeInput& input, const BakeOptions& options)
      : in(input),
        opt(options),
        original(*input.original),
        app(*input.appearance),
        attr(input.appearance->attributes) {}

  const SourceTexture* texture(int image, bool srgb) {
    if (image < 0 || image >= static_cast<int>(app.images.size()) || app.images[image].empty())
      return nullptr;
    auto& slot = textures[{image, srgb}];
    if (!slot) slot = std::make_unique<SourceTexture>(app.images[image], srgb);
    return slot->width() > 0 ? slot.get() : nullptr;
  }

  BoundTexture bind(const TextureRef& r, bool srgb) {
    BoundTexture b;
    if (!r.valid()) return b;
    b.texture = texture(r.image, srgb);
    if (!b.texture) return b;
    b.texcoord = r.texcoord == 1 ? 1 : 0;
    if ((b.texcoord == 0 ? attr.uv0 : attr.uv1).empty()) {
      warnings.push_back("a texture uses TEXCOORD_" + std::to_string(b.texcoord) +
                         ", which the mesh does not have: baked without it");
      b.texture = nullptr;
      return b;
    }
    // KHR_texture_transform: T(offset) * R(rotation) * S(scale), the rotation matrix as the
    // extension writes it (column-major mat3(cos, -sin, 0, sin, cos, 0, 0, 0, 1)).
    const double c = std::cos(r.rotation), s = std::sin(r.rotation);
    b.m00 = c * r.scale.x;
    b.m01 = s * r.scale.y;
    b.m10 = -s * r.scale.x;
    b.m11 = c * r.scale.y;
    b.tx = r.offset.x;
    b.ty = r.offset.y;
    b.wrap_s = r.wrap_s;
    b.wrap_t = r.wrap_t;
    b.mag = r.mag_filter;
    return b;
  }

  Status prepare() {
    const std::size_t nf = original.faces.size();
    if (in.raw_corners->size() != nf || in.raw_face->size() != nf)
      return bad_input("raw corners and raw faces must have one entry per cleaned face");
    VertexId max_raw = 0;
    for (const auto& c : *in.raw_corners)
      for (VertexId v : c) max_raw = std::max(max_raw, v);
    auto fits = [&](std::size_t n) { return n == 0 || (nf == 0 || max_raw < n); };
    if (!fits(attr.uv0.size()) || !fits(attr.uv1.size()) || !fits(attr.color0.size()) ||
        !fits(attr.normals.size()) || !fits(attr.tangents.size()))
      return bad_input("a vertex attribute has fewer entries than the raw vertices the faces use");
    std::vector<Material> source = app.materials;
    if (source.empty()) source.push_back(plain_material());
    // Which materials faces use (an unused one must not make the result blend or double-sided).
    std::vector<std::uint8_t> used(source.size(), 0);
    for (FaceId f = 0; f < nf; ++f) used[material_of(f, source.size())] = 1;
    for (std::size_t i = 0; i < source.size(); ++i) {
      BoundMaterial b;
      b.m = source[i];
      b.base = bind(b.m.base_color_texture, true);
      b.mr = bind(b.m.metallic_roughness_texture, false);
      b.normal = bind(b.m.normal_texture, false);
      b.occlusion = bind(b.m.occlusion_texture, false);
      b.emissive = bind(b.m.emissive_texture, true);
      for (const BoundTexture* t : {&b.base, &b.mr, &b.normal, &b.occlusion, &b.emissive})
        if (*t) uv_used[t->texcoord] = true;
      for (int c = 0; c < 3; ++c)
        b.emissive_linear[c] = static_cast<float>(b.m.emissive_factor[c] * b.m.emissive_strength);
      b.used = used[i] != 0;
      if (used[i]) {
        if (alpha_rank(b.m.alpha_mode) > alpha_rank(alpha_mode)) alpha_mode = b.m.alpha_mode;
        for (float e : b.emissive_linear) emissive_scale = std::max(emissive_scale, static_cast<double>(e));
      }
      materials.push_back(std::move(b));
    }
    if (attr.normals.empty()) {
      original_normals = original.normals.size() == original.positions.size()
                             ? original.normals
                             : compute_vertex_normals(original);
    }
    return Status::success();
  }

  std::size_t material_of(FaceId f, std::size_t count) const {
    const FaceId raw = (*in.raw_face)[f];
    if (app.face_material.empty() || raw >= app.face_material.size()) return 0;
    const std::uint32_t m = app.face_material[raw];
    return m < count ? m : 0;
  }

  void interpolate_uv(Sample& s) const {
    const auto& rc = (*in.raw_corners)[s.op.face];
    const auto& b = s.op.barycentric;
    for (int set = 0; set < 2; ++set) {
      const std::vector<Vec2>& uv = set == 0 ? attr.uv0 : attr.uv1;
      s.uv[set] =
          uv.empty() || !uv_used[set] ? Vec2{} : uv[rc[0]] * b[0] + uv[rc[1]] * b[1] + uv[rc[2]] * b[2];
    }
  }

  // The original's shading normal at a sample: its interpolated vertex normal, perturbed by its
  // own normal map (in its tangent frame: TANGENT, or the face's dP/du where there is none).
  Vec3 shading_normal(const Sample& s, const BoundMaterial& bm, const Vec2 jx[2], const Vec2 jy[2]) const {
    const auto& rc = (*in.raw_corners)[s.op.face];
    const Triangle& of = original.faces[s.op.face];
    const auto& b = s.op.barycentric;
    Vec3 n;
    if (!attr.normals.empty()) {
      n = attr.normals[rc[0]] * b[0] + attr.normals[rc[1]] * b[1] + attr.normals[rc[2]] * b[2];
    } else {
      n = original_normals[of[0]] * b[0] + original_normals[of[1]] * b[1] + original_normals[of[2]] * b[2];
    }
    const Vec3 face_n = normalized(cross(original.positions[of[1]] - original.positions[of[0]],
                                         original.positions[of[2]] - original.positions[of[0]]));
    n = normalized(n);
    if (squared_norm(n) == 0) n = face_n;
    if (!bm.normal) return n;
    Vec3 t;
    float w = 1;
    if (!attr.tangents.empty()) {
      for (int i = 0; i < 3; ++i) {
        const auto& tg = attr.tangents[rc[i]];
        t += Vec3{tg[0], tg[1], tg[2]} * b[i];
      }
      w = attr.tangents[rc[0]][3] < 0 ? -1.0f : 1.0f;
    } else {
      const std::vector<Vec2>& uv = bm.normal.texcoord == 1 ? attr.uv1 : attr.uv0;
      const Vec3 e1 = original.positions[of[1]] - original.positions[of[0]],
                 e2 = original.positions[of[2]] - original.positions[of[0]];
      const Vec2 d1 = uv[rc[1]] - uv[rc[0]], d2 = uv[rc[2]] - uv[rc[0]];
      const double det = cross(d1, d2);
      if (std::abs(det) > 0) {
        t = (e1 * d2.y - e2 * d1.y) / det;
        const Vec3 pv = (e2 * d1.x - e1 * d2.x) / det;
        w = dot(cross(n, t), pv) > 0 ? -1.0f : 1.0f;
      }
    }
    t = normalized(t - n * dot(n, t));
    if (squared_norm(t) == 0) return n;
    const Vec3 bt = cross(n, t) * w;
    const Rgba tex = bm.normal.sample(s.uv, jx, jy);
    const double scale = bm.m.normal_scale;
    const Vec3 local{(2.0 * tex[0] - 1.0) * scale, (2.0 * tex[1] - 1.0) * scale, 2.0 * tex[2] - 1.0};
    const Vec3 out = normalized(t * local.x + bt * local.y + n * local.z);
    return squared_norm(out) > 0 ? out : n;
  }
};

// Inverse of the atlas's affine map of base face f: weights 1 and 2 from a UV.
std::array<double, 6> inverse_placement(const ChartPlacement& p) {
  const double det = cross(p.axis_u, p.axis_v);
  const double inv = det != 0 ? 1.0 / det : 0.0;
  // [u v] = [axis_u axis_v] [b1 b2]^T: b1 = cross(d, axis_v) / det, b2 = cross(axis_u, d) / det.
  return {p.origin.x, p.origin.y, p.axis_v.y * inv, -p.axis_v.x * inv, -p.axis_u.y * inv, p.axis_u.x * inv};
}

std::array<double, 3> weights_at(const std::array<double, 6>& m, double u, double v) {
  const double dx = u - m[0], dy = v - m[1];
  const double b1 = m[2] * dx + m[3] * dy, b2 = m[4] * dx + m[5] * dy;
  return {1 - b1 - b2, b1, b2};
}

// Nearest-filled-texel fill of every empty texel of a cell (chart box plus its gutter), breadth
// first from the filled texels on the edge of the filled region, so that bilinear filtering and
// mipmaps near a chart's border see the chart's own colours. Writes every map.
void dilate_cell(int x0, int y0, int x1, int y1, int size, const std::vector<std::uint8_t>& filled,
                 const std::vector<Image*>& maps) {
  const int w = x1 - x0, h = y1 - y0;
  if (w <= 0 || h <= 0) return;
  thread_local std::vector<std::uint32_t> source, queue;
  source.assign(static_cast<std::size_t>(w) * h, kInvalidId);
  queue.clear();
  auto global = [&](std::uint32_t local) {
    return static_cast<std::size_t>(y0 + static_cast<int>(local) / w) * size + x0 +
           static_cast<int>(local) % w;
  };
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::uint32_t i = static_cast<std::uint32_t>(y) * w + x;
      if (!filled[global(i)]) continue;
      source[i] = i;
      const bool edge = (x > 0 && !filled[global(i - 1)]) || (x + 1 < w && !filled[global(i + 1)]) ||
                        (y > 0 && !filled[global(i - w)]) || (y + 1 < h && !filled[global(i + w)]);
      if (edge) queue.push_back(i);
    }
  if (queue.empty()) return;  // nothing baked here, or nothing to fill
  for (std::size_t q = 0; q < queue.size(); ++q) {
    const std::uint32_t i = queue[q];
    const int x = static_cast<int>(i) % w, y = static_cast<int>(i) / w;
    const std::uint32_t next[4] = {x > 0 ? i - 1 : kInvalidId, x + 1 < w ? i + 1 : kInvalidId,
                                   y > 0 ? i - w : kInvalidId, y + 1 < h ? i + w : kInvalidId};
    for (std::uint32_t j : next) {
      if (j == kInvalidId || source[j] != kInvalidId) continue;
      source[j] = source[i];
      queue.push_back(j);
      const std::size_t dst = global(j), src = global(source[i]);
      for (Image* im : maps) {
        const int ch = im->channels;
        std::copy_n(&im->pixels[src * ch], ch, &im->pixels[dst * ch]);
      }
    }
  }
}

// An atlas rasterized at one image size: the charts as texel boxes, per texel row the charts
// crossing it, and which texels a pass filled.
struct Raster {
  int size = 0;
  int gutter = 0;
  std::vector<ChartWalk> charts;
  std::vector<std::vector<std::uint32_t>> row_charts;
  std::vector<std::uint8_t> filled;
  std::size_t written = 0, empty = 0;
};

Result<Raster> make_raster(const Atlas& atlas, int size, int gutter) {
  Raster R;
  R.size = size;
  R.gutter = gutter;
  R.charts.resize(atlas.charts);
  std::vector<int> chart_faces(atlas.charts, 0);
  std::vector<std::array<double, 4>> box(atlas.charts, {1e300, 1e300, -1e300, -1e300});
  for (FaceId f = 0; f < atlas.faces.size(); ++f) {
    const ChartPlacement& p = atlas.faces[f];
    if (p.chart >= atlas.charts) return bad_input("an atlas face names no chart");
    ChartWalk& c = R.charts[p.chart];
    if (chart_faces[p.chart] >= 2) return bad_input("an atlas chart holds more than two faces");
    c.faces[chart_faces[p.chart]] = f;
    c.inverse[chart_faces[p.chart]] = inverse_placement(p);
    ++chart_faces[p.chart];
    for (const Vec2& q : {p.origin, p.origin + p.axis_u, p.origin + p.axis_v}) {
      auto& b = box[p.chart];
      b[0] = std::min(b[0], q.x * size);
      b[1] = std::min(b[1], q.y * size);
      b[2] = std::max(b[2], q.x * size);
      b[3] = std::max(b[3], q.y * size);
    }
  }
  R.row_charts.resize(size);
  for (std::size_t c = 0; c < R.charts.size(); ++c) {
    ChartWalk& w = R.charts[c];
    w.x0 = std::clamp(static_cast<int>(std::floor(box[c][0])), 0, size);
    w.y0 = std::clamp(static_cast<int>(std::floor(box[c][1])), 0, size);
    w.x1 = std::clamp(static_cast<int>(std::ceil(box[c][2])), 0, size);
    w.y1 = std::clamp(static_cast<int>(std::ceil(box[c][3])), 0, size);
    for (int y = w.y0; y < w.y1; ++y) R.row_charts[y].push_back(static_cast<std::uint32_t>(c));
  }
  R.filled.assign(static_cast<std::size_t>(size) * size, 0);
  return R;
}

// Dilation: per cell (chart box plus its gutter), then the texels of no cell from the nearest
// cell texel of their row (or the nearest row with cells), so that mipmaps do not bleed one
// chart into another. Cells of a raster smaller than the atlas may share a texel (boxes round
// outwards): then they are filled one after the other.
void dilate(const Raster& R, const std::vector<Image*>& maps, int threads) {
  const int size = R.size, g = R.gutter;
  std::vector<std::array<int, 4>> cells(R.charts.size());
  std::vector<std::vector<std::pair<int, int>>> row_cells(size);
  for (std::size_t c = 0; c < R.charts.size(); ++c) {
    const ChartWalk& w = R.charts[c];
    cells[c] = {std::max(0, w.x0 - g), std::max(0, w.y0 - g), std::min(size, w.x1 + g),
                std::min(size, w.y1 + g)};
    for (int y = cells[c][1]; y < cells[c][3]; ++y) row_cells[y].push_back({cells[c][0], cells[c][2]});
  }
  bool disjoint = true;
  for (int y = 0; y < size && disjoint; ++y) {
    auto spans = row_cells[y];
    std::sort(spans.begin(), spans.end());
    for (std::size_t i = 1; i < spans.size(); ++i)
      disjoint = disjoint && spans[i].first >= spans[i - 1].second;
  }
  parallel_for(R.charts.size(), disjoint ? threads : 1, [&](std::size_t c) {
    dilate_cell(cells[c][0], cells[c][1], cells[c][2], cells[c][3], size, R.filled, maps);
  });
  auto copy_texel = [&](std::size_t dst, std::size_t src) {
    for (Image* im : maps) {
      const int ch = im->channels;
      std::copy_n(&im->pixels[src * ch], ch, &im->pixels[dst * ch]);
    }
  };
  parallel_for(
      static_cast<std::size_t>(size), threads,
      [&](std::size_t yi) {
        auto& spans = row_cells[yi];
        if (spans.empty()) return;
        std::sort(spans.begin(), spans.end());
        const std::size_t row = yi * size;
        int x = 0;
        for (std::size_t s = 0; s <= spans.size(); ++s) {
          const int gap_end = s < spans.size() ? spans[s].first : size;
          for (; x < gap_end; ++x) {
            const int left = s > 0 ? spans[s - 1].second - 1 : -1,
                      right = s < spans.size() ? spans[s].first : -1;
            const int from = left < 0 ? right : (right < 0 || x - left <= right - x ? left : right);
            copy_texel(row + x, row + from);
          }
          if (s < spans.size()) x = std::max(x, spans[s].second);
        }
      },
      8);
  std::vector<int> cell_rows;
  for (int y = 0; y < size; ++y)
    if (!row_cells[y].empty()) cell_rows.push_back(y);
  if (cell_rows.empty()) return;
  for (int y = 0; y < size; ++y) {
    if (!row_cells[y].empty()) continue;
    const auto it = std::lower_bound(cell_rows.begin(), cell_rows.end(), y);
    int from = it == cell_rows.end() ? cell_rows.back() : *it;
    if (it != cell_rows.begin() && (it == cell_rows.end() || y - *(it - 1) <= *it - y)) from = *(it - 1);
    for (Image* im : maps) {
      const std::size_t bytes = static_cast<std::size_t>(size) * im->channels;
      std::copy_n(&im->pixels[static_cast<std::size_t>(from) * bytes], bytes,
                  &im->pixels[static_cast<std::size_t>(y) * bytes]);
    }
  }
}

}  // namespace

Result<BakeResult> bake_appearance(const BakeInput& input, const BakeOptions& options,
                                   const std::atomic<bool>* cancel) {
  const auto t_start = Clock::now();
  if (!input.original || !input.appearance || !input.raw_corners || !input.raw_face || !input.atlas ||
      !input.base_to_original)
    return bad_input(
        "the bake input lacks the original, its appearance, its raw links, the atlas or the map");
  if (options.supersample < 0 || options.supersample > kMaxSupersample)
    return make_error(ErrorKind::invalid_option, "bake_bad_option", "supersample must be 0 (auto) or 1 to 4");
  const Atlas& atlas = *input.atlas;
  const std::size_t nb = atlas.faces.size();
  if (atlas.size <= 0 || nb == 0) return bad_input("the atlas is empty");
  for (const TexturedLevel* l : input.levels) {
    if (!l) return bad_input("a level is missing");
    std::size_t n = nb;
    while (n < l->mesh.faces.size()) n *= 4;
    if (n != l->mesh.faces.size() || l->uv.size() != l->mesh.positions.size() ||
        l->tangents.size() != l->mesh.positions.size() ||
        l->mesh.normals.size() != l->mesh.positions.size() ||
        l->level_vertex.size() != l->mesh.positions.size())
      return bad_input(
          "a textured level does not match the atlas (faces = base faces x 4^k, one UV, normal and tangent "
          "per vertex)");
  }
  Baker baker(input, options);
  if (Status s = baker.prepare(); !s) return s.error();

  const int size = atlas.size;
  const bool has_emissive = baker.emissive_scale > 0;
  BakeResult result;
  result.has_vertex_colors = !baker.attr.color0.empty();

  // Normal maps: levels whose own geometry does not yet carry the original's detail.
  const double original_faces = static_cast<double>(baker.original.faces.size());
  result.normal_map.assign(input.levels.size(), -1);
  if (options.normal_maps) {
    for (std::size_t k = 0; k < input.levels.size(); ++k) {
      if (static_cast<double>(input.levels[k]->mesh.faces.size()) >=
          options.normal_map_face_ratio * original_faces)
        continue;
      baker.frames.emplace_back();
      baker.frames.back().build(*input.levels[k], nb);
      baker.frame_level.push_back(static_cast<int>(k));
    }
  }
  const std::size_t n_normal = baker.frames.size();

  // Normal maps at most normal_map_size a side (same layout: UVs are fractions of the image).
  int normal_size = size;
  while (normal_size > std::max(64, options.normal_map_size)) normal_size /= 2;
  Result<Raster> colour_raster = make_raster(atlas, size, atlas.gutter);
  if (!colour_raster) return colour_raster.error();
  Raster& CR = *colour_raster;
  std::optional<Raster> normal_raster;
  if (n_normal > 0 && normal_size < size) {
    Result<Raster> r = make_raster(atlas, normal_size, std::max(1, atlas.gutter * normal_size / size));
    if (!r) return r.error();
    normal_raster = std::move(r.value());
  }
  Raster& NR = normal_raster ? *normal_raster : CR;

  auto make_image = [](int side, int channels) {
    Image im;
    im.width = im.height = side;
    im.channels = channels;
    im.pixels.assign(static_cast<std::size_t>(side) * side * channels, 0);
    return im;
  };
  // Allocated (and so zeroed and faulted in) in parallel: at 4096^2 with five normal maps that is
  // 350 MB.
  Image base_color, orm, emissive;
  std::vector<Image> normal_images(n_normal);
  parallel_for(3 + n_normal, options.threads, [&](std::size_t i) {
    if (i == 0)
      base_color = make_image(size, 4);
    else if (i == 1)
      orm = make_image(size, 3);
    else if (i == 2) {
      if (has_emissive) emissive = make_image(size, 3);
    } else {
      normal_images[i - 3] = make_image(NR.size, 3);
    }
  });

  // Sub-samples per texel axis: "auto" supersamples only where a texel is coarse against the
  // original's triangles (below kAutoTexelsPerFace texels per face); finer atlases gain nothing
  // from it but the cost (bunny_hr at 4096^2: 222 texels a face).
  auto samples_per_axis = [&](int side) {
    if (options.supersample > 0) return options.supersample;
    const double texels_per_face =
        atlas.texel_utilisation * static_cast<double>(side) * side / std::max(1.0, original_faces);
    return texels_per_face >= kAutoTexelsPerFace ? 1 : 2;
  };
  const bool any_uv = baker.uv_used[0] || baker.uv_used[1];
  const bool opaque_out = baker.alpha_mode == AlphaMode::opaque;
  const bool mask_out = baker.alpha_mode == AlphaMode::mask;
  const std::size_t n_orig_faces = baker.original.faces.size();

  // One pass over a raster: the colour maps, the normal maps, or both (same size). Texel rows are
  // baked in bands of kBandRows: within a band every sub-sample has neighbours on both axes, whose
  // UV differences give the footprint without extra mappings.
  auto run_pass = [&](Raster& R, bool colours, bool normals) -> bool {
    const int ss = samples_per_axis(R.size);
    const int size = R.size;
    const double inv_size = 1.0 / size;
    const std::size_t bands = (static_cast<std::size_t>(size) + kBandRows - 1) / kBandRows;
    std::atomic<std::size_t> written{0}, empty{0};
    auto band = [&](std::size_t bi) {
      const int by0 = static_cast<int>(bi) * kBandRows, by1 = std::min(size, by0 + kBandRows);
      thread_local std::vector<Sample> grid;
      std::vector<Vec3> acc_n(normals ? n_normal : 0);
      std::vector<FaceId> frame_cache(normals ? n_normal : 0, kInvalidId);
      std::vector<std::uint32_t> seen;
      std::size_t band_written = 0, band_empty = 0;
      for (int y = by0; y < by1; ++y)
        for (std::uint32_t ci : R.row_charts[y]) {
          if (std::find(seen.begin(), seen.end(), ci) != seen.end()) continue;
          seen.push_back(ci);
          const ChartWalk& cw = R.charts[ci];
          const int ty0 = std::max(by0, cw.y0), ty1 = std::min(by1, cw.y1);
          const int W = (cw.x1 - cw.x0) * ss, H = (ty1 - ty0) * ss;
          grid.resize(static_cast<std::size_t>(W) * H);  // every sample's flags are set below
          // Place and map every sub-sample of the chart's rows in this band.
          for (int sy = 0; sy < H; ++sy)
            for (int sx = 0; sx < W; ++sx) {
              Sample& s = grid[static_cast<std::size_t>(sy) * W + sx];
              s.placed = s.mapped = false;
              const double u = (cw.x0 + (sx + 0.5) / ss) * inv_size, v = (ty0 + (sy + 0.5) / ss) * inv_size;
              s.atlas_uv = {u, v};
              int best = -1;
              double best_min = -1e300;
              std::array<double, 3> best_w{};
              for (int k = 0; k < 2 && cw.faces[k] != kInvalidId; ++k) {
                const std::array<double, 3> w = weights_at(cw.inverse[k], u, v);
                const double m = std::min({w[0], w[1], w[2]});
                if (m > best_min) best_min = m, best = k, best_w = w;
              }
              if (best < 0 || best_min < -1e-12) continue;
              double sum = 0;
              for (double& w : best_w) sum += (w = std::max(0.0, w));
              for (double& w : best_w) w /= sum;
              s.base_face = cw.faces[best];
              s.base_bary = best_w;
              s.placed = true;
              s.op = input.base_to_original(s.base_face, s.base_bary);
              if (s.op.face != kInvalidId && s.op.face < n_orig_faces) {
                s.mapped = true;
                if (any_uv) baker.interpolate_uv(s);
              }
            }
          auto at = [&](int sx, int sy) -> const Sample* {
            if (sx < 0 || sy < 0 || sx >= W || sy >= H) return nullptr;
            const Sample* s = &grid[static_cast<std::size_t>(sy) * W + sx];
            return s->mapped ? s : nullptr;
          };
          // Footprint of a sub-sample: the smaller UV step to its two neighbours on each axis (a UV
          // seam between two makes that step jump; the other side still measures the real one).
          auto footprint = [&](int sx, int sy, Vec2 jx[2], Vec2 jy[2]) {
            const Sample& s = grid[static_cast<std::size_t>(sy) * W + sx];
            for (int set = 0; set < 2; ++set) {
              jx[set] = jy[set] = Vec2{0, 0};
              if (!baker.uv_used[set]) continue;
              double bx = 1e300, by = 1e300;
              for (const Sample* n : {at(sx - 1, sy), at(sx + 1, sy)})
                if (n) {
                  const Vec2 d = n->uv[set] - s.uv[set];
                  if (dot(d, d) < bx) bx = dot(d, d), jx[set] = d;
                }
              for (const Sample* n : {at(sx, sy - 1), at(sx, sy + 1)})
                if (n) {
                  const Vec2 d = n->uv[set] - s.uv[set];
                  if (dot(d, d) < by) by = dot(d, d), jy[set] = d;
                }
            }
          };
          for (int ty = ty0; ty < ty1; ++ty)
            for (int tx = cw.x0; tx < cw.x1; ++tx) {
              int placed = 0, mapped = 0;
              double acc_base[4] = {0, 0, 0, 0}, acc_orm[3] = {0, 0, 0}, acc_em[3] = {0, 0, 0};
              Vec3 target_sum;
              const Sample* first_mapped = nullptr;
              for (int j = 0; j < ss; ++j)
                for (int i = 0; i < ss; ++i) {
                  const int sx = (tx - cw.x0) * ss + i, sy = (ty - ty0) * ss + j;
                  const Sample& s = grid[static_cast<std::size_t>(sy) * W + sx];
                  placed += s.placed;
                  if (!s.mapped) continue;
                  ++mapped;
                  Vec2 jx[2], jy[2];
                  if (any_uv) footprint(sx, sy, jx, jy);
                  const FaceId of = s.op.face;
                  const BoundMaterial& bm = baker.materials[baker.material_of(of, baker.materials.size())];
                  if (colours) {
                    Rgba c{static_cast<float>(bm.m.base_color_factor[0]),
                           static_cast<float>(bm.m.base_color_factor[1]),
                           static_cast<float>(bm.m.base_color_factor[2]),
                           static_cast<float>(bm.m.base_color_factor[3])};
                    if (bm.base) {
                      const Rgba t = bm.base.sample(s.uv, jx, jy);
                      for (int k = 0; k < 4; ++k) c[k] *= t[k];
                    }
                    if (!baker.attr.color0.empty()) {
                      const auto& rc = (*input.raw_corners)[of];
                      const auto& b = s.op.barycentric;
                      for (int k = 0; k < 4; ++k)
                        c[k] *= static_cast<float>(baker.attr.color0[rc[0]][k] * b[0] +
                                                   baker.attr.color0[rc[1]][k] * b[1] +
                                                   baker.attr.color0[rc[2]][k] * b[2]);
                    }
                    // One material for all: alpha as the output's mode reads it, each input keeping its look.
                    float alpha = c[3];
                    if (bm.m.alpha_mode == AlphaMode::opaque || opaque_out)
                      alpha = 1;
                    else if (bm.m.alpha_mode == AlphaMode::mask)
                      alpha = alpha >= bm.m.alpha_cutoff ? 1.0f : 0.0f;
                    else if (mask_out)
                      alpha = alpha >= 0.5f ? 1.0f : 0.0f;
                    for (int k = 0; k < 3; ++k) acc_base[k] += c[k];
                    acc_base[3] += alpha;
                    double rough = bm.m.roughness_factor, metal = bm.m.metallic_factor, occl = 1;
                    if (bm.mr) {
                      const Rgba t = bm.mr.sample(s.uv, jx, jy);
                      rough *= t[1];
                      metal *= t[2];
                    }
                    if (bm.occlusion) {
                      const Rgba t = bm.occlusion.sample(s.uv, jx, jy);
                      occl = 1 + bm.m.occlusion_strength * (t[0] - 1);
                    }
                    acc_orm[0] += occl;
                    acc_orm[1] += rough;
                    acc_orm[2] += metal;
                    if (has_emissive) {
                      Rgba e{bm.emissive_linear[0], bm.emissive_linear[1], bm.emissive_linear[2], 1};
                      if (bm.emissive) {
                        const Rgba t = bm.emissive.sample(s.uv, jx, jy);
                        for (int k = 0; k < 3; ++k) e[k] *= t[k];
                      }
                      for (int k = 0; k < 3; ++k) acc_em[k] += e[k];
                    }
                  }
                  if (normals) {
                    target_sum += baker.shading_normal(s, bm, jx, jy);
                    if (!first_mapped) first_mapped = &s;
                  }
                }
              // The level's frame varies little within a texel: it is taken once, at the first
              // mapped sub-sample, and the sub-samples' target normals are averaged in world space.
              if (first_mapped) {
                const Sample& s = *first_mapped;
                const Vec3 target = normalized(target_sum);
                for (std::size_t l = 0; l < n_normal; ++l) {
                  Vec3 n, t, b;
                  float w;
                  baker.frames[l].frame(s.base_face, s.base_bary, s.atlas_uv, frame_cache[l], n, t, b, w);
                  acc_n[l] = tangent_space(target, n, t, b, w);
                }
              }
              if (placed == 0) continue;
              if (mapped == 0) {
                ++band_empty;
                continue;
              }
              const std::size_t texel = static_cast<std::size_t>(ty) * size + tx;
              const double inv = 1.0 / mapped;
              if (colours) {
                std::uint8_t* pb = &base_color.pixels[4 * texel];
                for (int k = 0; k < 3; ++k)
                  pb[k] = bake_detail::linear_to_srgb8(static_cast<float>(acc_base[k] * inv));
                pb[3] = bake_detail::unorm8(static_cast<float>(acc_base[3] * inv));
                std::uint8_t* po = &orm.pixels[3 * texel];
                for (int k = 0; k < 3; ++k) po[k] = bake_detail::unorm8(static_cast<float>(acc_orm[k] * inv));
                if (has_emissive) {
                  std::uint8_t* pe = &emissive.pixels[3 * texel];
                  for (int k = 0; k < 3; ++k)
                    pe[k] = bake_detail::linear_to_srgb8(
                        static_cast<float>(acc_em[k] * inv / baker.emissive_scale));
                }
              }
              for (std::size_t l = 0; l < acc_n.size(); ++l) {
                Vec3 n = normalized(acc_n[l]);
                if (squared_norm(n) == 0) n = {0, 0, 1};
                std::uint8_t* pn = &normal_images[l].pixels[3 * texel];
                for (int k = 0; k < 3; ++k) pn[k] = bake_detail::unorm8(static_cast<float>(0.5 * (n[k] + 1)));
              }
              R.filled[texel] = 1;
              ++band_written;
            }
        }
      written += band_written;
      empty += band_empty;
    };
    const bool done = parallel_for(bands, options.threads, band, 1, cancel);
    R.written = written.load();
    R.empty = empty.load();
    return done;
  };
  const auto t_pass = Clock::now();
  try {
    if (!run_pass(CR, true, !normal_raster))
      return make_error(ErrorKind::canceled, "canceled", "the bake was canceled");
    if (normal_raster && !run_pass(NR, false, true))
      return make_error(ErrorKind::canceled, "canceled", "the bake was canceled");
  } catch (const std::bad_alloc&) {
    return make_error(ErrorKind::too_large, "bake_out_of_memory", "not enough memory to bake the atlas");
  }
  const double pass_seconds = std::chrono::duration<double>(Clock::now() - t_pass).count();

  const auto t_dilate = Clock::now();
  std::vector<Image*> colour_maps = {&base_color, &orm}, normal_maps;
  if (has_emissive) colour_maps.push_back(&emissive);
  for (Image& im : normal_images) (normal_raster ? normal_maps : colour_maps).push_back(&im);
  dilate(CR, colour_maps, options.threads);
  if (normal_raster) dilate(NR, normal_maps, options.threads);
  const double dilate_seconds = std::chrono::duration<double>(Clock::now() - t_dilate).count();

  // The one material.
  Material& m = result.material;
  m.name = "baked";
  m.base_color_factor = {1, 1, 1, 1};
  m.metallic_factor = 1;
  m.roughness_factor = 1;
  m.alpha_mode = baker.alpha_mode;
  m.alpha_cutoff = 0.5;
  for (const BoundMaterial& b : baker.materials)
    m.double_sided = m.double_sided || (b.used && b.m.double_sided);
  auto atlas_texture = [](int image) {
    TextureRef r;
    r.image = image;
    r.wrap_s = r.wrap_t = TextureWrap::clamp_to_edge;
    return r;
  };
  result.images.push_back(std::move(base_color));
  m.base_color_texture = atlas_texture(0);
  result.images.push_back(std::move(orm));
  m.metallic_roughness_texture = atlas_texture(1);
  m.occlusion_texture = atlas_texture(1);
  m.occlusion_strength = 1;
  if (has_emissive) {
    result.images.push_back(std::move(emissive));
    m.emissive_texture = atlas_texture(2);
    if (baker.emissive_scale <= 1) {
      m.emissive_factor = {baker.emissive_scale, baker.emissive_scale, baker.emissive_scale};
      m.emissive_strength = 1;
    } else {
      m.emissive_factor = {1, 1, 1};
      m.emissive_strength = baker.emissive_scale;
    }
  } else {
    m.emissive_factor = {0, 0, 0};
  }
  auto figures = [&](const std::string& name, double seconds, const Raster& R) {
    BakedMapFigures f;
    f.name = name;
    f.texels_written = R.written;
    f.texels_empty = R.empty;
    f.seconds = seconds;
    result.maps.push_back(f);
  };
  // The maps come out of one or two passes over the texels: each reports them (and the dilation).
  figures("base_color", pass_seconds + dilate_seconds, CR);
  figures("orm", pass_seconds + dilate_seconds, CR);
  if (has_emissive) figures("emissive", pass_seconds + dilate_seconds, CR);
  for (std::size_t l = 0; l < n_normal; ++l) {
    result.normal_map[baker.frame_level[l]] = static_cast<int>(result.images.size());
    result.images.push_back(std::move(normal_images[l]));
    figures("normal_level_" + std::to_string(baker.frame_level[l]), pass_seconds + dilate_seconds, NR);
  }
  result.warnings = baker.warnings;
  for (const auto& [key, tex] : baker.textures)
    if (tex->width() == 0)
      result.warnings.push_back("image " + std::to_string(key.first) +
                                " could not be sampled (empty or malformed)");
  result.seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
  return result;
}

}  // namespace pdemesh
