// The atlas, the textured levels and the baker (core/bake.h), and the base-to-original map
// (core/surface_map.h): small analytic cases with exact answers, and the map on a real layout.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <iostream>
#include <map>
#include <random>
#include <set>
#include <vector>

#include "core/bake.h"
#include "core/bake_texture.h"
#include "core/clean.h"
#include "core/decimate.h"
#include "core/mesh_io.h"
#include "core/parameter_triangle.h"
#include "core/parameterize.h"
#include "core/resample.h"
#include "core/surface_map.h"
#include "tests/bake_support.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

TriangleMesh octahedron() {
  TriangleMesh m;
  m.positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  m.faces = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return m;
}

TriangleMesh tetrahedron() {
  TriangleMesh m;
  m.positions = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  m.faces = {{0, 1, 2}, {0, 3, 1}, {0, 2, 3}, {1, 3, 2}};
  return m;
}

std::array<double, 3> uv_weights(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& p) {
  const double full = cross(b - a, c - a);
  const double l0 = cross(b - p, c - p) / full, l1 = cross(c - p, a - p) / full;
  return {l0, l1, 1 - l0 - l1};
}

std::array<Vec2, 3> face_uvs(const Atlas& atlas, FaceId f) {
  return {atlas.uv(f, {1, 0, 0}), atlas.uv(f, {0, 1, 0}), atlas.uv(f, {0, 0, 1})};
}

// Every base face has a chart, charts do not overlap, UVs stay in the atlas, faces keep their
// orientation (clockwise in UV with v down), the two faces of a square agree on their diagonal.
void expect_valid_atlas(const TriangleMesh& base, const Atlas& atlas) {
  ASSERT_EQ(atlas.faces.size(), base.faces.size());
  std::map<std::uint32_t, std::vector<FaceId>> of_chart;
  for (FaceId f = 0; f < base.faces.size(); ++f) {
    ASSERT_LT(atlas.faces[f].chart, atlas.charts);
    of_chart[atlas.faces[f].chart].push_back(f);
    const auto uv = face_uvs(atlas, f);
    for (const Vec2& p : uv) {
      EXPECT_GE(p.x, 0);
      EXPECT_LE(p.x, 1);
      EXPECT_GE(p.y, 0);
      EXPECT_LE(p.y, 1);
    }
    EXPECT_LT(cross(uv[1] - uv[0], uv[2] - uv[0]), 0) << "face " << f << " is mirrored";
  }
  EXPECT_EQ(of_chart.size(), atlas.charts);
  std::size_t paired = 0;
  for (const auto& [chart, faces] : of_chart) {
    ASSERT_LE(faces.size(), 2u);
    if (faces.size() < 2) continue;
    paired += 2;
    // The shared base vertices have the same UV in both faces.
    int shared = 0;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (base.faces[faces[0]][i] == base.faces[faces[1]][j]) {
          std::array<double, 3> wi{}, wj{};
          wi[i] = 1;
          wj[j] = 1;
          const Vec2 a = atlas.uv(faces[0], wi), b = atlas.uv(faces[1], wj);
          EXPECT_NEAR(a.x, b.x, 1e-15);
          EXPECT_NEAR(a.y, b.y, 1e-15);
          ++shared;
        }
    EXPECT_EQ(shared, 2) << "the faces of chart " << chart << " are not neighbours";
  }
  EXPECT_EQ(paired, atlas.paired_faces);
  // No texel centre lies strictly inside two faces.
  const int n = atlas.size;
  std::vector<std::uint8_t> hits(static_cast<std::size_t>(n) * n, 0);
  for (FaceId f = 0; f < base.faces.size(); ++f) {
    const auto uv = face_uvs(atlas, f);
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const Vec2 p{(x + 0.5) / n, (y + 0.5) / n};
        const auto w = uv_weights(uv[0], uv[1], uv[2], p);
        if (std::min({w[0], w[1], w[2]}) > 1e-9) ++hits[static_cast<std::size_t>(y) * n + x];
      }
  }
  EXPECT_LE(*std::max_element(hits.begin(), hits.end()), 1);
}

TEST(AtlasTest, OctahedronPairsEveryFace) {
  const TriangleMesh m = octahedron();
  Result<Atlas> a = build_atlas(m, {128, 4});
  ASSERT_TRUE(a.ok()) << a.error().message;
  expect_valid_atlas(m, *a);
  EXPECT_EQ(a->charts, 4u);
  EXPECT_EQ(a->paired_faces, 8u);
  // 2 x 2 cells of 64 texels, squares of 56.
  EXPECT_NEAR(a->texel_utilisation, 4.0 * 56 * 56 / (128.0 * 128), 1e-12);
}

TEST(AtlasTest, TetrahedronAndIcosahedron) {
  for (const TriangleMesh& m : {tetrahedron(), test::icosphere(0), test::icosphere(1)}) {
    Result<Atlas> a = build_atlas(m, {256, 2});
    ASSERT_TRUE(a.ok()) << a.error().message;
    expect_valid_atlas(m, *a);
    // All three have perfect matchings of their dual graphs; greedy plus the short augmenting
    // paths finds them or leaves very few faces single.
    EXPECT_GE(a->paired_faces, m.faces.size() * 9 / 10) << m.faces.size() << " faces";
  }
}

TEST(AtlasTest, RefusesBadOptions) {
  const TriangleMesh m = octahedron();
  for (AtlasOptions o : {AtlasOptions{100, 4}, AtlasOptions{8192, 4}, AtlasOptions{32, 4},
                         AtlasOptions{256, -1}, AtlasOptions{64, 20}}) {
    Result<Atlas> a = build_atlas(m, o);
    ASSERT_FALSE(a.ok()) << o.size << " " << o.gutter;
    EXPECT_EQ(a.error().code, "bake_bad_option");
  }
}

// Pairing rate on the bases the pipeline makes (figures in the report of the atlas commit).
TEST(AtlasRealTest, PairingRate) {
  for (const char* rel : {"original/stanford-bunny/bunny_hr.obj", "original/fandisk/fandisk.obj",
                          "original/camelhead/camelhead.off"}) {
    const std::string path = test::shared_data(rel);
    if (path.empty()) GTEST_SKIP() << rel << " is absent";
    Result<ReadResult> read = read_mesh_file(path);
    ASSERT_TRUE(read.ok());
    Result<CleanResult> clean = clean_mesh(read->mesh);
    ASSERT_TRUE(clean.ok());
    DecimateOptions o;
    o.target_faces = 200;
    o.flip_between_levels = true;
    o.move_within_trees = true;
    Result<DecimateResult> d = decimate(clean->mesh, o);
    ASSERT_TRUE(d.ok());
    Result<Atlas> a = build_atlas(d->base_mesh, {1024, 4});
    ASSERT_TRUE(a.ok());
    expect_valid_atlas(d->base_mesh, *a);
    const double rate = static_cast<double>(a->paired_faces) / d->base_mesh.faces.size();
    std::cout << rel << ": " << d->base_mesh.faces.size() << " base faces, " << a->charts
              << " charts, paired " << 100 * rate << " %, texel utilisation " << 100 * a->texel_utilisation
              << " %\n";
    EXPECT_GE(rate, 0.9);
  }
}

// Levels on the unit-sphere projection of a base mesh (an icosphere-like family).
ResampleResult sphere_levels(const TriangleMesh& base, int levels) {
  LevelEvaluator ev;
  ev.vertex = [&](VertexId v) { return normalized(base.positions[v]); };
  ev.edge = [&](VertexId a, VertexId b, double t) {
    return normalized(base.positions[a] * (1 - t) + base.positions[b] * t);
  };
  ev.interior = [&](FaceId f, const std::array<double, 3>& w) {
    const Triangle& t = base.faces[f];
    return normalized(base.positions[t[0]] * w[0] + base.positions[t[1]] * w[1] +
                      base.positions[t[2]] * w[2]);
  };
  ResampleOptions o;
  o.levels = levels;
  Result<ResampleResult> r = resample_levels(base.positions.size(), base.faces, ev, o);
  EXPECT_TRUE(r.ok());
  return std::move(r.value());
}

TEST(TextureLevelTest, IcosphereSplitsAtChartSeams) {
  const TriangleMesh base = test::icosphere(0);
  Result<Atlas> atlas = build_atlas(base, {512, 4});
  ASSERT_TRUE(atlas.ok());
  const ResampleResult r = sphere_levels(base, 2);
  for (int k = 0; k <= 2; ++k) {
    const TriangleMesh& level = r.levels[k];
    Result<TexturedLevel> t = texture_level(level, r.origins, base, *atlas);
    ASSERT_TRUE(t.ok()) << t.error().message;
    ASSERT_EQ(t->mesh.faces.size(), level.faces.size());
    // Copies: one per (level vertex, chart of an incident face).
    std::vector<std::set<std::uint32_t>> charts(level.positions.size());
    for (FaceId f = 0; f < level.faces.size(); ++f)
      for (VertexId v : level.faces[f]) charts[v].insert(atlas->faces[f >> (2 * k)].chart);
    std::size_t expected = 0;
    for (const auto& s : charts) expected += s.size();
    EXPECT_EQ(t->mesh.positions.size(), expected);
    EXPECT_GT(t->mesh.positions.size(), level.positions.size());  // the sphere has seams
    const std::vector<Vec3> level_normals = [&] {
      std::vector<Vec3> n(level.positions.size());
      for (const Triangle& f : level.faces) {
        const Vec3 c = cross(level.positions[f[1]] - level.positions[f[0]],
                             level.positions[f[2]] - level.positions[f[0]]);
        for (VertexId v : f) n[v] += c;
      }
      for (Vec3& x : n) x = normalized(x);
      return n;
    }();
    for (FaceId f = 0; f < level.faces.size(); ++f) {
      const FaceId bf = f >> (2 * k);
      for (int i = 0; i < 3; ++i) {
        const VertexId c = t->mesh.faces[f][i], v = level.faces[f][i];
        ASSERT_EQ(t->level_vertex[c], v);
        EXPECT_EQ(t->mesh.positions[c], level.positions[v]);
        // The UV is the affine image of the origin in this face (either face of a square gives it).
        const SurfacePoint& o = r.origins[v];
        std::array<double, 3> w{};
        if (o.kind == SurfacePoint::Kind::vertex) {
          for (int j = 0; j < 3; ++j) w[j] = base.faces[bf][j] == o.vertex ? 1 : 0;
        } else if (o.kind == SurfacePoint::Kind::edge) {
          w = edge_barycentric(base.faces[bf], o.edge_a, o.edge_b, o.t);
        } else {
          ASSERT_EQ(o.face, bf);
          w = o.barycentric;
        }
        const Vec2 uv = atlas->uv(bf, w);
        EXPECT_NEAR(t->uv[c].x, uv.x, 1e-15);
        EXPECT_NEAR(t->uv[c].y, uv.y, 1e-15);
        // Copies share the unsplit level's normal.
        EXPECT_NEAR(distance(t->mesh.normals[c], level_normals[v]), 0, 1e-12);
      }
    }
    for (std::size_t c = 0; c < t->tangents.size(); ++c) {
      const auto& tg = t->tangents[c];
      const Vec3 tv{tg[0], tg[1], tg[2]};
      EXPECT_NEAR(norm(tv), 1, 1e-6);
      EXPECT_NEAR(dot(tv, t->mesh.normals[c]), 0, 1e-6);
      EXPECT_EQ(tg[3], 1.0f) << "charts are unmirrored";
    }
    // The tangent follows +u: on every face, dP/du points along the corners' mean tangent.
    for (const Triangle& f : t->mesh.faces) {
      const Vec3 e1 = t->mesh.positions[f[1]] - t->mesh.positions[f[0]],
                 e2 = t->mesh.positions[f[2]] - t->mesh.positions[f[0]];
      const Vec2 d1 = t->uv[f[1]] - t->uv[f[0]], d2 = t->uv[f[2]] - t->uv[f[0]];
      const Vec3 pu = (e1 * d2.y - e2 * d1.y) / cross(d1, d2);
      Vec3 mean;
      for (VertexId c : f) mean += Vec3{t->tangents[c][0], t->tangents[c][1], t->tangents[c][2]};
      EXPECT_GT(dot(normalized(pu), normalized(mean)), 0.5);
    }
  }
}

TEST(TextureLevelTest, RefusesAnOriginOutsideItsFace) {
  const TriangleMesh base = octahedron();
  Result<Atlas> atlas = build_atlas(base, {128, 2});
  ASSERT_TRUE(atlas.ok());
  std::vector<SurfacePoint> origins;
  for (VertexId v = 0; v < base.positions.size(); ++v) origins.push_back(SurfacePoint::at_vertex(v));
  origins[4] = SurfacePoint::at_vertex(5);  // vertex 4's origin claims the opposite pole
  Result<TexturedLevel> t = texture_level(base, origins, base, *atlas);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.error().code, "bake_bad_origin");
}

// ---- baking on a flat square -------------------------------------------------------------------

// The unit square (z = 0) as an n x n grid, each cell split along its (i, j)-(i+1, j+1) diagonal,
// with UV u = x, v = 1 - y (the image upright seen from +z); its base is the square's two
// triangles, and a base point maps onto the grid face under it (the exact inverse map).
struct Plane {
  int n = 1;
  TriangleMesh original;
  TriangleMesh base;
  Appearance appearance;
  std::vector<std::array<VertexId, 3>> raw_corners;
  std::vector<FaceId> raw_face;
  BaseToOriginal map;
  ResampleResult levels;
  Atlas atlas;
  std::vector<TexturedLevel> textured;

  explicit Plane(int cells, int level_count = 1, AtlasOptions atlas_options = {256, 4}) : n(cells) {
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) {
        original.positions.push_back({static_cast<double>(i) / n, static_cast<double>(j) / n, 0});
        appearance.attributes.uv0.push_back({static_cast<double>(i) / n, 1.0 - static_cast<double>(j) / n});
      }
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const VertexId a = j * (n + 1) + i, b = a + 1, c = a + n + 2, d = a + n + 1;
        original.faces.push_back({a, b, c});
        original.faces.push_back({a, c, d});
      }
    for (FaceId f = 0; f < original.faces.size(); ++f) {
      raw_corners.push_back(original.faces[f]);
      raw_face.push_back(f);
    }
    base.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    base.faces = {{0, 1, 2}, {0, 2, 3}};
    const int grid = n;
    const TriangleMesh* b = &base;
    map = [grid, b](FaceId f, const std::array<double, 3>& w) {
      const Triangle& t = b->faces[f];
      const Vec3 p = b->positions[t[0]] * w[0] + b->positions[t[1]] * w[1] + b->positions[t[2]] * w[2];
      const int i = std::clamp(static_cast<int>(std::floor(p.x * grid)), 0, grid - 1);
      const int j = std::clamp(static_cast<int>(std::floor(p.y * grid)), 0, grid - 1);
      const double s = p.x * grid - i, r = p.y * grid - j;
      OriginalPoint o;
      const FaceId cell = static_cast<FaceId>(2 * (j * grid + i));
      if (s >= r)
        o = {cell, {1 - s, s - r, r}};
      else
        o = {cell + 1, {1 - r, s, r - s}};
      return o;
    };
    LevelEvaluator ev;
    ev.vertex = [&](VertexId v) { return base.positions[v]; };
    ev.edge = [&](VertexId a, VertexId c, double t) {
      return base.positions[a] * (1 - t) + base.positions[c] * t;
    };
    ev.interior = [&](FaceId f, const std::array<double, 3>& w) {
      const Triangle& t = base.faces[f];
      return base.positions[t[0]] * w[0] + base.positions[t[1]] * w[1] + base.positions[t[2]] * w[2];
    };
    ResampleOptions ro;
    ro.levels = level_count - 1;
    levels = std::move(resample_levels(4, base.faces, ev, ro).value());
    atlas = std::move(build_atlas(base, atlas_options).value());
    for (const TriangleMesh& l : levels.levels)
      textured.push_back(std::move(texture_level(l, levels.origins, base, atlas).value()));
  }

  // `map` captures the address of `base`: no copies.
  Plane(const Plane&) = delete;
  Plane& operator=(const Plane&) = delete;

  BakeInput input() const {
    BakeInput in;
    in.original = &original;
    in.appearance = &appearance;
    in.raw_corners = &raw_corners;
    in.raw_face = &raw_face;
    in.base_to_original = map;
    in.atlas = &atlas;
    for (const TexturedLevel& t : textured) in.levels.push_back(&t);
    return in;
  }

  // Where a texel centre lies on the original's UV (false outside every chart face).
  bool original_uv_at(int x, int y, Vec2& uv) const {
    const Vec2 p{(x + 0.5) / atlas.size, (y + 0.5) / atlas.size};
    for (FaceId f = 0; f < base.faces.size(); ++f) {
      const auto c = face_uvs(atlas, f);
      const auto w = uv_weights(c[0], c[1], c[2], p);
      if (std::min({w[0], w[1], w[2]}) < 0) continue;
      const OriginalPoint o = map(f, w);
      const Triangle& t = original.faces[o.face];
      const auto& U = appearance.attributes.uv0;
      uv = U[t[0]] * o.barycentric[0] + U[t[1]] * o.barycentric[1] + U[t[2]] * o.barycentric[2];
      return true;
    }
    return false;
  }
};

Image rgba_image(int w, int h, const std::function<std::array<std::uint8_t, 4>(int, int)>& at) {
  Image im;
  im.width = w;
  im.height = h;
  im.channels = 4;
  im.mime_type = "image/png";
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const auto p = at(x, y);
      im.pixels.insert(im.pixels.end(), p.begin(), p.end());
    }
  return im;
}

const std::uint8_t* texel(const Image& im, int x, int y) {
  return &im.pixels[(static_cast<std::size_t>(y) * im.width + x) * im.channels];
}

TEST(BakeTest, ConstantColourEverywhere) {
  Plane plane(4, 2, {64, 2});
  Material m;
  m.base_color_factor = {0.2, 0.5, 0.8, 1};
  m.metallic_factor = 0.3;
  m.roughness_factor = 0.7;
  plane.appearance.materials.push_back(m);
  BakeOptions o;
  o.normal_maps = false;
  Result<BakeResult> r = bake_appearance(plane.input(), o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->images.size(), 2u);  // base colour and ORM: no emissive
  const Image& bc = r->images[r->material.base_color_texture.image];
  const Image& orm = r->images[r->material.metallic_roughness_texture.image];
  EXPECT_EQ(r->material.occlusion_texture.image, r->material.metallic_roughness_texture.image);
  EXPECT_EQ(r->material.alpha_mode, AlphaMode::opaque);
  const std::uint8_t expect[3] = {bake_detail::linear_to_srgb8(0.2f), bake_detail::linear_to_srgb8(0.5f),
                                  bake_detail::linear_to_srgb8(0.8f)};
  // Every texel, gutters and the unused half of the atlas included (dilation).
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      const std::uint8_t* p = texel(bc, x, y);
      for (int c = 0; c < 3; ++c) ASSERT_EQ(p[c], expect[c]) << x << "," << y;
      ASSERT_EQ(p[3], 255);
      const std::uint8_t* q = texel(orm, x, y);
      ASSERT_EQ(q[0], 255);
      ASSERT_EQ(q[1], bake_detail::unorm8(0.7f));
      ASSERT_EQ(q[2], bake_detail::unorm8(0.3f));
    }
  EXPECT_EQ(r->maps.size(), 2u);
  EXPECT_GT(r->maps[0].texels_written, 0u);
  EXPECT_EQ(r->maps[0].texels_empty, 0u);
}

TEST(BakeTest, CheckerboardReproduces) {
  Plane plane(3);
  // 8 x 8 squares of 8 pixels, nearest magnification: every texel away from a square's edge is
  // exactly black or white.
  plane.appearance.images.push_back(rgba_image(64, 64, [](int x, int y) {
    const std::uint8_t v = ((x / 8 + y / 8) % 2) ? 255 : 0;
    return std::array<std::uint8_t, 4>{v, v, v, 255};
  }));
  Material m;
  m.base_color_texture.image = 0;
  m.base_color_texture.mag_filter = TextureFilter::nearest;
  plane.appearance.materials.push_back(m);
  Result<BakeResult> r = bake_appearance(plane.input(), {});
  ASSERT_TRUE(r.ok()) << r.error().message;
  const Image& bc = r->images[0];
  std::size_t checked = 0, wrong = 0;
  for (int y = 0; y < plane.atlas.size; ++y)
    for (int x = 0; x < plane.atlas.size; ++x) {
      Vec2 uv;
      if (!plane.original_uv_at(x, y, uv)) continue;
      const double px = uv.x * 64, py = uv.y * 64;
      // Skip texels within 2 atlas texels (~0.6 image pixels) of a square's edge.
      const double ex = std::abs(px / 8 - std::round(px / 8)) * 8,
                   ey = std::abs(py / 8 - std::round(py / 8)) * 8;
      if (ex < 0.7 || ey < 0.7) continue;
      const int expect = ((static_cast<int>(px) / 8 + static_cast<int>(py) / 8) % 2) ? 255 : 0;
      ++checked;
      if (std::abs(texel(bc, x, y)[0] - expect) > 0) ++wrong;
    }
  EXPECT_GT(checked, 30000u);
  EXPECT_EQ(wrong, 0u);
}

TEST(BakeTest, LinearGradientReproduces) {
  // The base is the mesh itself (its two triangles), levels of a flat square.
  Plane plane(1, 3);
  // Roughness (G) = x / 255, metallic (B) = y / 255 of a 256 x 256 linear texture: bilinear
  // filtering of a linear ramp is the ramp, so the bake must give back u and v.
  plane.appearance.images.push_back(rgba_image(256, 256, [](int x, int y) {
    return std::array<std::uint8_t, 4>{0, static_cast<std::uint8_t>(x), static_cast<std::uint8_t>(y), 255};
  }));
  Material m;
  m.metallic_roughness_texture.image = 0;
  m.metallic_roughness_texture.wrap_s = m.metallic_roughness_texture.wrap_t = TextureWrap::clamp_to_edge;
  plane.appearance.materials.push_back(m);
  Result<BakeResult> r = bake_appearance(plane.input(), {});
  ASSERT_TRUE(r.ok()) << r.error().message;
  const Image& orm = r->images[1];
  double worst = 0;
  std::size_t checked = 0;
  for (int y = 0; y < plane.atlas.size; ++y)
    for (int x = 0; x < plane.atlas.size; ++x) {
      Vec2 uv;
      if (!plane.original_uv_at(x, y, uv)) continue;
      const double gx = std::clamp(uv.x * 256 - 0.5, 0.0, 255.0),
                   gy = std::clamp(uv.y * 256 - 0.5, 0.0, 255.0);
      const std::uint8_t* p = texel(orm, x, y);
      worst = std::max({worst, std::abs(p[1] - gx), std::abs(p[2] - gy)});
      ++checked;
    }
  EXPECT_GT(checked, 50000u);
  EXPECT_LE(worst, 1.0);
}

TEST(BakeTest, MinifiedCheckerFiltersToGrey) {
  // One-pixel checker (256 x 256) onto a 56-texel chart: without choosing a mip level from the
  // footprint the bake would alias into patterns; filtered it is uniform grey (linear 0.5).
  Plane plane(1, 1, {64, 4});
  plane.appearance.images.push_back(rgba_image(256, 256, [](int x, int y) {
    const std::uint8_t v = ((x + y) % 2) ? 255 : 0;
    return std::array<std::uint8_t, 4>{v, v, v, 255};
  }));
  Material m;
  m.base_color_texture.image = 0;
  plane.appearance.materials.push_back(m);
  Result<BakeResult> r = bake_appearance(plane.input(), {});
  ASSERT_TRUE(r.ok()) << r.error().message;
  const std::uint8_t grey = bake_detail::linear_to_srgb8(0.5f);
  int worst = 0;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) worst = std::max(worst, std::abs(texel(r->images[0], x, y)[0] - grey));
  EXPECT_LE(worst, 2);
}

TEST(BakeTest, TwoMaterialsAndVertexColours) {
  Plane plane(2);
  Material red, blue;
  red.base_color_factor = {1, 0, 0, 1};
  blue.base_color_factor = {0, 0, 1, 0.5};
  blue.alpha_mode = AlphaMode::blend;
  blue.double_sided = true;
  plane.appearance.materials = {red, blue};
  // Left column of cells red, right column blue; vertex colours halve the green-free channels.
  for (FaceId f = 0; f < plane.original.faces.size(); ++f)
    plane.appearance.face_material.push_back((f / 2) % 2);
  plane.appearance.attributes.color0.assign(plane.original.positions.size(), {0.5f, 1, 0.5f, 1});
  BakeOptions o;
  o.normal_maps = false;
  Result<BakeResult> r = bake_appearance(plane.input(), o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->material.alpha_mode, AlphaMode::blend);
  EXPECT_TRUE(r->material.double_sided);
  EXPECT_TRUE(r->has_vertex_colors);
  const std::uint8_t half = bake_detail::linear_to_srgb8(0.5f);
  std::size_t left = 0, right = 0;
  for (int y = 0; y < plane.atlas.size; ++y)
    for (int x = 0; x < plane.atlas.size; ++x) {
      Vec2 uv;
      if (!plane.original_uv_at(x, y, uv)) continue;
      if (std::abs(uv.x - 0.5) < 0.02) continue;
      const std::uint8_t* p = texel(r->images[0], x, y);
      if (uv.x < 0.5) {
        EXPECT_EQ(p[0], half);
        EXPECT_EQ(p[2], 0);
        EXPECT_EQ(p[3], 255);  // an opaque input stays opaque in the blended result
        ++left;
      } else {
        EXPECT_EQ(p[0], 0);
        EXPECT_EQ(p[2], half);
        EXPECT_EQ(p[3], 128);
        ++right;
      }
    }
  EXPECT_GT(left, 10000u);
  EXPECT_GT(right, 10000u);
}

TEST(BakeTest, TextureTransformOffsetsAndScales) {
  Plane plane(1, 1);
  plane.appearance.images.push_back(rgba_image(256, 256, [](int x, int y) {
    return std::array<std::uint8_t, 4>{0, static_cast<std::uint8_t>(x), static_cast<std::uint8_t>(y), 255};
  }));
  Material m;
  m.metallic_roughness_texture.image = 0;
  m.metallic_roughness_texture.scale = {0.5, 0.25};
  m.metallic_roughness_texture.offset = {0.25, 0.5};
  plane.appearance.materials.push_back(m);
  Result<BakeResult> r = bake_appearance(plane.input(), {});
  ASSERT_TRUE(r.ok());
  double worst = 0;
  for (int y = 0; y < plane.atlas.size; ++y)
    for (int x = 0; x < plane.atlas.size; ++x) {
      Vec2 uv;
      if (!plane.original_uv_at(x, y, uv)) continue;
      const double tu = 0.25 + 0.5 * uv.x, tv = 0.5 + 0.25 * uv.y;
      const std::uint8_t* p = texel(r->images[1], x, y);
      worst = std::max({worst, std::abs(p[1] - (tu * 256 - 0.5)), std::abs(p[2] - (tv * 256 - 0.5))});
    }
  EXPECT_LE(worst, 1.0);
}

TEST(BakeTest, EmissiveOnlyWhenSomeMaterialEmits) {
  Plane plane(1, 1, {64, 2});
  Material m;
  m.emissive_factor = {1, 0.5, 0};
  m.emissive_strength = 4;
  plane.appearance.materials.push_back(m);
  BakeOptions o;
  o.normal_maps = false;
  Result<BakeResult> r = bake_appearance(plane.input(), o);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->images.size(), 3u);
  ASSERT_TRUE(r->material.emissive_texture.valid());
  EXPECT_DOUBLE_EQ(r->material.emissive_strength, 4);
  const std::uint8_t* p = texel(r->images[r->material.emissive_texture.image], 30, 30);
  EXPECT_EQ(p[0], 255);
  EXPECT_EQ(p[1], bake_detail::linear_to_srgb8(0.5f));
  EXPECT_EQ(p[2], 0);
}

TEST(BakeTest, FlatPlaneNormalMapIsStraightUp) {
  // 128 original faces; levels 0-2 have 2, 8 and 32: each gets a normal map.
  Plane plane(8, 3, {128, 4});
  Result<BakeResult> r = bake_appearance(plane.input(), {});
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->normal_map.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    ASSERT_GE(r->normal_map[k], 0);
    const Image& nm = r->images[r->normal_map[k]];
    ASSERT_EQ(nm.channels, 3);
    for (int y = 0; y < nm.height; ++y)
      for (int x = 0; x < nm.width; ++x) {
        const std::uint8_t* p = texel(nm, x, y);
        ASSERT_EQ(p[0], 128);
        ASSERT_EQ(p[1], 128);
        ASSERT_EQ(p[2], 255);
      }
  }
  // Normal maps smaller than the atlas (normal_map_size) keep its layout at their resolution.
  BakeOptions half;
  half.normal_map_size = 64;
  Result<BakeResult> rh = bake_appearance(plane.input(), half);
  ASSERT_TRUE(rh.ok()) << rh.error().message;
  EXPECT_EQ(rh->images[0].width, 128);
  for (int k = 0; k < 3; ++k) {
    const Image& nm = rh->images[rh->normal_map[k]];
    ASSERT_EQ(nm.width, 64);
    ASSERT_EQ(nm.height, 64);
    for (std::size_t i = 0; i < nm.pixels.size(); i += 3) {
      ASSERT_EQ(nm.pixels[i], 128);
      ASSERT_EQ(nm.pixels[i + 1], 128);
      ASSERT_EQ(nm.pixels[i + 2], 255);
    }
  }
  EXPECT_EQ(rh->maps.back().name, "normal_level_2");
  EXPECT_LT(rh->maps.back().texels_written, rh->maps[0].texels_written);
  // A level with as many faces as the original needs none.
  Plane fine(2, 2, {64, 2});  // 8 original faces; level 1 has 8
  Result<BakeResult> r2 = bake_appearance(fine.input(), {});
  ASSERT_TRUE(r2.ok());
  EXPECT_GE(r2->normal_map[0], 0);
  EXPECT_EQ(r2->normal_map[1], -1);
}

// The map stores the original's normal in the level's tangent frame: decoding a texel with the
// level's TANGENT (glTF: bitangent = cross(normal, tangent) * w) gives back the original's normal,
// here tilted by its NORMAL attribute and by its own normal map.
TEST(BakeTest, NormalMapRoundTripsThroughTheLevelFrame) {
  Plane plane(4, 1, {128, 4});
  const Vec3 tilt = normalized(Vec3{0.3, -0.2, 1});
  plane.appearance.attributes.normals.assign(plane.original.positions.size(), tilt);
  // The original's own normal map leans its normal towards +u (the tangent: u = x) by 0.2.
  plane.appearance.images.push_back(rgba_image(4, 4, [](int, int) {
    return std::array<std::uint8_t, 4>{static_cast<std::uint8_t>(std::lround((0.2 + 1) * 127.5)), 128, 255,
                                       255};
  }));
  Material m;
  m.normal_texture.image = 0;
  plane.appearance.materials.push_back(m);
  Result<BakeResult> r = bake_appearance(plane.input(), {});
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_GE(r->normal_map[0], 0);
  // The expected world normal: the tilted normal's frame (T = +x projected, B = cross(n, T)).
  const Vec3 t = normalized(Vec3{1, 0, 0} - tilt * dot(tilt, Vec3{1, 0, 0}));
  const Vec3 b = cross(tilt, t);
  const double lx = 2.0 * std::lround((0.2 + 1) * 127.5) / 255.0 - 1, ly = 2.0 * 128 / 255.0 - 1;
  const Vec3 expect = normalized(t * lx + b * ly + tilt * 1.0);
  const TexturedLevel& level = plane.textured[0];
  const Image& nm = r->images[r->normal_map[0]];
  double worst = 0;
  for (int y = 0; y < nm.height; ++y)
    for (int x = 0; x < nm.width; ++x) {
      Vec2 uv;
      if (!plane.original_uv_at(x, y, uv)) continue;
      // On the flat level every vertex has the same frame.
      const Vec3 n = level.mesh.normals[0];
      const Vec3 tg{level.tangents[0][0], level.tangents[0][1], level.tangents[0][2]};
      const Vec3 bt = cross(n, tg) * level.tangents[0][3];
      const std::uint8_t* p = texel(nm, x, y);
      const Vec3 d = normalized(tg * (p[0] / 127.5 - 1) + bt * (p[1] / 127.5 - 1) + n * (p[2] / 127.5 - 1));
      worst = std::max(worst, distance(d, expect));
    }
  EXPECT_LT(worst, 0.02);
}

TEST(BakeTest, RefusesBadInputAndHonoursCancel) {
  Plane plane(1, 1, {64, 2});
  BakeInput in = plane.input();
  in.atlas = nullptr;
  Result<BakeResult> r = bake_appearance(in, {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "bake_bad_input");
  std::atomic<bool> cancel{true};
  r = bake_appearance(plane.input(), {}, &cancel);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().kind, ErrorKind::canceled);
}

// ---- the base-to-original map on a real layout ------------------------------------------------

TEST(BaseToOriginalTest, BunnyHrAgreesWithTheInverseMap) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  Result<test::RealLevels> real = test::build_real_levels(path, 200, 0);
  ASSERT_TRUE(real.ok()) << real.error().message;
  // The provenance tables: every cut face lies on its original face (its corners' points there
  // are the cut mesh's positions), every patch face is its cut face.
  const PatchLayout& L = real->layout;
  ASSERT_EQ(L.cut_face_original.size(), L.cut_mesh.faces.size());
  ASSERT_EQ(L.cut_vertex_original.size(), L.cut_mesh.positions.size());
  double worst_corner = 0;
  for (FaceId c = 0; c < L.cut_mesh.faces.size(); ++c) {
    const Triangle& of = real->original.faces.at(L.cut_face_original[c]);
    for (VertexId v : L.cut_mesh.faces[c]) {
      const SurfacePoint& sp = L.cut_vertex_original[v];
      if (sp.kind == SurfacePoint::Kind::vertex) {
        EXPECT_TRUE(sp.vertex == of[0] || sp.vertex == of[1] || sp.vertex == of[2]);
      } else if (sp.kind == SurfacePoint::Kind::edge) {
        EXPECT_LT(sp.edge_a, sp.edge_b);
        EXPECT_NE(std::count(of.begin(), of.end(), sp.edge_a) + std::count(of.begin(), of.end(), sp.edge_b),
                  0);
      }
      worst_corner =
          std::max(worst_corner, distance(position_of(real->original, sp), L.cut_mesh.positions[v]));
    }
  }
  for (const PatchDisk& disk : L.patches) {
    ASSERT_EQ(disk.source_face.size(), disk.faces.size());
    for (FaceId f = 0; f < disk.faces.size(); ++f)
      for (int i = 0; i < 3; ++i)
        EXPECT_EQ(disk.source_vertex[disk.faces[f][i]], L.cut_mesh.faces[disk.source_face[f]][i]);
  }
  Result<BaseToOriginal> map = make_base_to_original(real->original, real->layout, real->params);
  ASSERT_TRUE(map.ok()) << map.error().message;
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (const Vec3& p : real->original.positions)
    for (int c = 0; c < 3; ++c) lo[c] = std::min(lo[c], p[c]), hi[c] = std::max(hi[c], p[c]);
  const double diagonal = norm(hi - lo);
  std::mt19937 rng(16);
  std::uniform_real_distribution<double> unit(0, 1);
  double worst = 0;
  std::size_t found = 0, tried = 0;
  for (FaceId f = 0; f < real->base.faces.size(); ++f) {
    for (int s = 0; s < 40; ++s) {
      std::array<double, 3> w;
      if (s < 3) {
        w = {0, 0, 0};  // corners
        w[s] = 1;
      } else if (s < 9) {
        const double t = unit(rng);  // sides
        w = {0, 0, 0};
        w[s % 3] = t;
        w[(s + 1) % 3] = 1 - t;
      } else {
        double a = unit(rng), b = unit(rng);
        if (a + b > 1) a = 1 - a, b = 1 - b;
        w = {1 - a - b, a, b};
      }
      ++tried;
      const PatchParameterization::Location l =
          real->params[f].locate(parameter_triangle::from_barycentric(w));
      const OriginalPoint o = (*map)(f, w);
      ASSERT_EQ(l.found(), o.face != kInvalidId);
      if (!l.found()) continue;
      ++found;
      ASSERT_LT(o.face, real->original.faces.size());
      const Triangle& t = real->original.faces[o.face];
      EXPECT_GE(std::min({o.barycentric[0], o.barycentric[1], o.barycentric[2]}), 0.0);
      const Vec3 p = real->original.positions[t[0]] * o.barycentric[0] +
                     real->original.positions[t[1]] * o.barycentric[1] +
                     real->original.positions[t[2]] * o.barycentric[2];
      worst = std::max(worst, distance(p, l.position));
    }
  }
  std::cout << found << " of " << tried << " points located; worst distance " << worst / diagonal
            << " x diagonal; cut corners on their original faces within " << worst_corner / diagonal
            << " x diagonal\n";
  EXPECT_LE(worst_corner, 1e-12 * diagonal);
  EXPECT_EQ(found, tried);
  EXPECT_LE(worst, 1e-9 * diagonal);
}

// The whole chain on a real layout: every chart texel maps onto the original, a constant material
// bakes to its colour everywhere, and the normal maps of the coarse levels hold the original's
// detail (tilted away from straight up) while staying in the upper hemisphere of their frames.
TEST(BakeRealTest, BunnyHrLevelsBakeCompletely) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  Result<test::RealLevels> real = test::build_real_levels(path, 200, 2);
  ASSERT_TRUE(real.ok()) << real.error().message;
  Result<BaseToOriginal> map = make_base_to_original(real->original, real->layout, real->params);
  ASSERT_TRUE(map.ok());
  Result<Atlas> atlas = build_atlas(real->base, {512, 4});
  ASSERT_TRUE(atlas.ok());
  std::vector<TexturedLevel> textured;
  for (const TriangleMesh& l : real->levels.levels)
    textured.push_back(std::move(texture_level(l, real->levels.origins, real->base, *atlas).value()));
  Appearance app;
  Material m;
  m.base_color_factor = {0.25, 0.5, 0.75, 1};
  app.materials.push_back(m);
  std::vector<std::array<VertexId, 3>> raw_corners(real->original.faces.begin(), real->original.faces.end());
  std::vector<FaceId> raw_face(real->original.faces.size());
  for (FaceId f = 0; f < raw_face.size(); ++f) raw_face[f] = f;
  BakeInput in;
  in.original = &real->original;
  in.appearance = &app;
  in.raw_corners = &raw_corners;
  in.raw_face = &raw_face;
  in.base_to_original = *map;
  in.atlas = &*atlas;
  for (const TexturedLevel& t : textured) in.levels.push_back(&t);
  Result<BakeResult> r = bake_appearance(in, {});
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->maps[0].texels_empty, 0u);
  EXPECT_GE(r->maps[0].texels_written, static_cast<std::size_t>(0.95 * atlas->texel_utilisation * 512 * 512));
  const Image& bc = r->images[0];
  for (std::size_t i = 0; i < bc.pixels.size(); i += 4) {
    ASSERT_EQ(bc.pixels[i], bake_detail::linear_to_srgb8(0.25f));
    ASSERT_EQ(bc.pixels[i + 1], bake_detail::linear_to_srgb8(0.5f));
    ASSERT_EQ(bc.pixels[i + 2], bake_detail::linear_to_srgb8(0.75f));
  }
  for (int k = 0; k <= 2; ++k) {
    ASSERT_GE(r->normal_map[k], 0);
    const Image& nm = r->images[r->normal_map[k]];
    double mean_z = 0, tilted = 0;
    std::size_t below = 0, n = 0;
    for (std::size_t i = 0; i < nm.pixels.size(); i += 3, ++n) {
      const double z = nm.pixels[i + 2] / 127.5 - 1;
      mean_z += z;
      below += z < 0;
      tilted += z < 0.95;
    }
    mean_z /= n;
    std::cout << "level " << k << " normal map: mean z " << mean_z << ", " << 100 * tilted / n
              << " % of texels tilted by > 18 deg, " << 100.0 * below / n << " % facing away\n";
    EXPECT_GT(mean_z, 0.8);
    EXPECT_LT(static_cast<double>(below) / n, 0.01);
    EXPECT_GT(tilted / n, 0.01);  // the coarse level misses detail that its map carries
  }
}

}  // namespace
}  // namespace pdemesh
