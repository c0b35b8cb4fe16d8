// Level files with appearance (issue 16; core/level_encoder.h, core/io_write_level.cpp) and the
// OUTDIR they go into (core/output_dir.h): texture file names; a level GLB with TEXCOORD_0, NORMAL,
// TANGENT, COLOR_0, its material and external PNG/JPEG textures, read back with our own reader
// (plain and Draco: attributes within their quantization, material factors and texture references
// exact, seams kept closed); untextured levels get default_material() and the very geometry they
// had before; what a level file cannot carry is refused with its code; OUTDIR and manifest.json
// with the textures. The real Duck (../shared/data) is written as a level with its own texture.
//
// With PDEMESH_LEVEL_SAMPLE_DIR set, LevelSample.WritesValidatorSamples writes textured levels
// (plain and Draco) with their texture files there: tests/js/level_glb.test.mjs runs it so that the
// Khronos validator checks our output.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <tuple>
#include <vector>

#include "core/appearance.h"
#include "core/image_io.h"
#include "core/level_encoder.h"
#include "core/mesh_io.h"
#include "core/output_dir.h"
#include "test_support.h"

namespace pdemesh {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Bytes = std::vector<std::uint8_t>;

// Float32 storage of values near 1.
constexpr double kFloatTolerance = 1e-6;
// Draco's quantization rounds to the nearest of 2^bits - 1 steps over the attribute's range: half
// a step, plus float slack.
double half_step(int bits, double range) { return 0.5 * range / ((1 << bits) - 1) + 1e-6; }
// Draco's 16-bit positions over the unit square: what a position may move.
constexpr double kPositionTolerance = 2e-5;
// Draco's octahedral 10-bit normals and 10-bit generic tangents: components within this.
constexpr double kDirectionTolerance = 4e-3;

Bytes read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return Bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
void write_bytes(const fs::path& path, const Bytes& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

struct TempDir {
  fs::path path;
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path = fs::temp_directory_path() / ("pdemesh_level_" + std::string(info->test_suite_name()) + "_" +
                                        info->name() + "_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

json glb_json(const Bytes& glb) {
  if (glb.size() < 20) return json();
  std::uint32_t length = 0;
  std::memcpy(&length, glb.data() + 12, 4);
  return json::parse(glb.begin() + 20, glb.begin() + 20 + length, nullptr, false);
}
Bytes glb_bin(const Bytes& glb) {
  std::uint32_t json_length = 0, bin_length = 0;
  std::memcpy(&json_length, glb.data() + 12, 4);
  std::memcpy(&bin_length, glb.data() + 20 + json_length, 4);
  const auto* start = glb.data() + 28 + json_length;
  return Bytes(start, start + bin_length);
}

// ---- a level made here: a grid on the unit square split at a "chart seam" x = 0.5 ---------------
//
// Every attribute is a known function of the position, so a reader's vertex order (Draco's
// edgebreaker renumbers) does not matter: each vertex read back is checked against the function.
// The seam column's vertices are duplicated, the copies with the UVs of the right-hand chart, as
// core/bake.h's texture_level splits a level where it crosses charts.
constexpr int kGrid = 8;

Vec2 uv_left(const Vec3& p) { return {0.02 + 0.45 * p.x, 0.03 + 0.9 * p.y}; }
Vec2 uv_right(const Vec3& p) { return {0.55 + 0.4 * (p.x - 0.5), 0.03 + 0.9 * p.y}; }
std::array<float, 4> color_at(const Vec3& p) {
  return {static_cast<float>(p.x), static_cast<float>(p.y), 0.25f, static_cast<float>(0.5 + 0.5 * p.x)};
}
// A tangent that turns with the position, w = -1 on the upper half.
std::array<float, 4> tangent_at(const Vec3& p) {
  const double a = p.x + 0.5 * p.y;
  return {static_cast<float>(std::cos(a)), static_cast<float>(std::sin(a)), 0.0f, p.y > 0.5 ? -1.0f : 1.0f};
}

struct SampleLevel {
  TriangleMesh mesh;
  std::vector<Vec2> uv;
  std::vector<std::array<float, 4>> tangents;
  std::vector<std::array<float, 4>> colors;
  std::size_t unique_positions = 0;
};

SampleLevel sample_level() {
  SampleLevel s;
  std::map<std::pair<int, int>, VertexId> left, right;  // grid point -> vertex, per side of the seam
  auto vertex = [&](int i, int j, bool right_side) {
    auto& table = right_side && i == kGrid / 2 ? right : left;
    auto it = table.find({i, j});
    if (it != table.end()) return it->second;
    const Vec3 p{static_cast<double>(i) / kGrid, static_cast<double>(j) / kGrid, 0};
    const auto v = static_cast<VertexId>(s.mesh.positions.size());
    s.mesh.positions.push_back(p);
    s.mesh.normals.push_back({0, 0, 1});
    s.uv.push_back(right_side ? uv_right(p) : uv_left(p));
    s.tangents.push_back(tangent_at(p));
    s.colors.push_back(color_at(p));
    table[{i, j}] = v;
    return v;
  };
  for (int j = 0; j < kGrid; ++j) {
    for (int i = 0; i < kGrid; ++i) {
      const bool r = i >= kGrid / 2;
      const VertexId a = vertex(i, j, r), b = vertex(i + 1, j, r), c = vertex(i + 1, j + 1, r),
                     d = vertex(i, j + 1, r);
      s.mesh.faces.push_back({a, b, c});
      s.mesh.faces.push_back({a, c, d});
    }
  }
  s.unique_positions = static_cast<std::size_t>((kGrid + 1) * (kGrid + 1));
  return s;
}

Image solid(int size, int channels, std::array<std::uint8_t, 4> rgba) {
  Image im;
  im.width = im.height = size;
  im.channels = channels;
  im.pixels.resize(static_cast<std::size_t>(size * size * channels));
  for (std::size_t i = 0; i < im.pixels.size(); ++i)
    im.pixels[i] = rgba[i % static_cast<std::size_t>(channels)];
  return im;
}

// The material the baker makes (core/bake.h): base colour, ORM as metallic-roughness and
// occlusion, a per-level normal map, emissive; every texture on TEXCOORD_0 with clamp_to_edge.
Material baked_material() {
  Material m;
  m.name = "baked";
  m.base_color_factor = {0.9, 0.8, 0.7, 1};
  m.metallic_factor = 0.25;
  m.roughness_factor = 0.75;
  auto tex = [](int image) {
    TextureRef t;
    t.image = image;
    t.wrap_s = t.wrap_t = TextureWrap::clamp_to_edge;
    return t;
  };
  m.base_color_texture = tex(0);
  m.metallic_roughness_texture = tex(1);
  m.occlusion_texture = tex(1);
  m.occlusion_strength = 0.6;
  m.normal_texture = tex(3);
  m.normal_scale = 0.7;
  m.emissive_texture = tex(2);
  m.emissive_factor = {1, 0.5, 0.25};
  m.emissive_strength = 2.5;
  m.alpha_mode = AlphaMode::mask;
  m.alpha_cutoff = 0.3;
  m.double_sided = true;
  return m;
}

const std::vector<std::string> kImageFiles = {"texture_base_color.jpg", "texture_orm.png",
                                              "texture_emissive.jpg", "texture_normal_level_2.png"};

// The four texture files of baked_material(), written into `dir`.
void write_textures(const fs::path& dir) {
  const std::vector<Image> images = {solid(64, 3, {200, 150, 100, 255}), solid(64, 3, {255, 128, 64, 255}),
                                     solid(64, 3, {50, 60, 70, 255}), solid(32, 3, {128, 128, 255, 255})};
  for (std::size_t i = 0; i < images.size(); ++i) {
    Result<Bytes> bytes =
        kImageFiles[i].ends_with(".jpg") ? encode_jpeg(images[i], 90) : encode_png(images[i]);
    ASSERT_TRUE(bytes) << bytes.error().code;
    write_bytes(dir / kImageFiles[i], *bytes);
  }
}

LevelAppearance appearance_of(const SampleLevel& s, const Material* material) {
  LevelAppearance a;
  a.uv = &s.uv;
  a.tangents = &s.tangents;
  a.colors = &s.colors;
  a.material = material;
  a.image_files = kImageFiles;
  return a;
}

WriteOptions plain() {
  WriteOptions w;
  w.compression = Compression::none;
  return w;
}

// ---- texture file names ---------------------------------------------------------------------------

TEST(TextureFileName, NamesByRoleAndMediaType) {
  EXPECT_EQ(texture_file_name("base_color", "image/jpeg"), "texture_base_color.jpg");
  EXPECT_EQ(texture_file_name("orm", "image/png"), "texture_orm.png");
  EXPECT_EQ(texture_file_name("normal_level_3", "image/png"), "texture_normal_level_3.png");
  EXPECT_STREQ(texture_media_type("texture_base_color.jpg"), "image/jpeg");
  EXPECT_STREQ(texture_media_type("texture_normal_level_3.png"), "image/png");
  EXPECT_EQ(texture_media_type("level_3.glb"), nullptr);
}

TEST(TextureFileName, AcceptsOnlyPlainTextureNames) {
  for (const char* good :
       {"texture_a.png", "texture_base_color.jpg", "texture_normal_level_12.png", "texture_0.jpg"}) {
    EXPECT_TRUE(is_texture_file_name(good)) << good;
  }
  const std::string longest = "texture_" + std::string(64, 'a') + ".png";
  EXPECT_TRUE(is_texture_file_name(longest));
  for (const std::string& bad :
       {std::string("texture_.png"), std::string("texture_A.png"), std::string("texture_a.gif"),
        std::string("texture_a.jpeg"), std::string("texture_a.PNG"), std::string("../texture_a.png"),
        std::string("texture_../a.png"), std::string("texture_a.png/"), std::string("texture_a/b.png"),
        std::string("texture_a..png"), std::string("texture_a.png\0", 14), std::string("texture_a b.png"),
        std::string("texture_a%2e.png"), std::string("level_3.glb"), std::string("manifest.json"),
        std::string(""), "texture_" + std::string(65, 'a') + ".png"}) {
    EXPECT_FALSE(is_texture_file_name(bad)) << bad;
    EXPECT_EQ(texture_media_type(bad), nullptr) << bad;
  }
}

// ---- untextured levels -----------------------------------------------------------------------

TEST(LevelGlb, UntexturedLevelGetsTheDefaultMaterialAndKeepsItsGeometry) {
  const TriangleMesh mesh = test::icosphere(2);
  for (Compression c : {Compression::draco, Compression::none}) {
    EncodeOptions options;
    options.glb.compression = c;
    Result<Bytes> level = encode_level(mesh, 2, options);
    ASSERT_TRUE(level) << level.error().code;
    Result<Bytes> same = encode_level(mesh, 2, LevelAppearance{}, options);
    ASSERT_TRUE(same);
    EXPECT_EQ(*level, *same) << "the old overload is the new one without appearance";
    const json doc = glb_json(*level);
    ASSERT_EQ(doc["materials"].size(), 1u);
    const json& pbr = doc["materials"][0]["pbrMetallicRoughness"];
    EXPECT_EQ(pbr["metallicFactor"], 0.0) << "glTF's default metallic 1 renders black without an environment";
    EXPECT_EQ(pbr["roughnessFactor"], 0.5);
    EXPECT_EQ(doc["meshes"][0]["primitives"][0]["material"], 0);
    EXPECT_FALSE(doc.contains("textures"));
    EXPECT_FALSE(doc["meshes"][0]["primitives"][0]["attributes"].contains("TEXCOORD_0"));
    // The geometry is the one write_glb wrote before levels had materials: the same BIN chunk
    // (the Draco stream, or the plain positions, normals and indices).
    Result<Bytes> old = write_glb(std::span<const TriangleMesh>(&mesh, 1), options.glb);
    ASSERT_TRUE(old);
    EXPECT_EQ(glb_bin(*level), glb_bin(*old));
    const json old_doc = glb_json(*old);
    EXPECT_EQ(doc["accessors"], old_doc["accessors"]);
    EXPECT_EQ(doc["bufferViews"], old_doc["bufferViews"]);
  }
}

// ---- textured levels, read back ----------------------------------------------------------------

// Reads OUTDIR-like `dir`/level.glb with our own reader and checks everything against the sample.
void check_read_back(const fs::path& dir, const SampleLevel& s, bool draco) {
  SCOPED_TRACE(draco ? "draco" : "plain");
  Result<ReadResult> r = read_mesh_file((dir / "level.glb").string());
  ASSERT_TRUE(r) << r.error().code << ": " << r.error().message;
  const Appearance& a = r->appearance;
  for (const std::string& w : a.warnings) ADD_FAILURE() << "warning: " << w;
  const TriangleMesh& m = r->mesh;
  ASSERT_EQ(m.faces.size(), s.mesh.faces.size());
  ASSERT_EQ(m.positions.size(), s.mesh.positions.size()) << "the seam copies stay separate vertices";
  ASSERT_EQ(a.attributes.uv0.size(), m.positions.size());
  ASSERT_EQ(a.attributes.tangents.size(), m.positions.size());
  ASSERT_EQ(a.attributes.color0.size(), m.positions.size());
  ASSERT_EQ(a.attributes.normals.size(), m.positions.size());

  // UVs: 14 bits over the UVs' range (at most 0.93 here), per component: at most an eighth of a
  // 4096^2 atlas's texel.
  const WriteOptions defaults;
  const double uv_tolerance = draco ? half_step(defaults.texcoord_quantization_bits, 0.93) : kFloatTolerance;
  EXPECT_LE(uv_tolerance * 4096, 0.125) << "UV quantization keeps texel accuracy at 4096^2";
  const double pos_tolerance = draco ? kPositionTolerance : kFloatTolerance;
  const double color_tolerance = draco ? half_step(defaults.color_quantization_bits, 1.0) : kFloatTolerance;
  double max_uv_error = 0;
  std::map<std::tuple<double, double, double>, int> copies;
  for (std::size_t v = 0; v < m.positions.size(); ++v) {
    ++copies[{m.positions[v].x, m.positions[v].y, m.positions[v].z}];
    // The grid point the vertex was written at, so that only the attribute's own quantization is
    // measured below (not the position's).
    const Vec3 p{std::round(m.positions[v].x * kGrid) / kGrid, std::round(m.positions[v].y * kGrid) / kGrid,
                 0};
    EXPECT_NEAR(distance(p, m.positions[v]), 0, pos_tolerance);
    // Which chart the vertex belongs to: the seam column has a copy in each.
    const Vec2 uv = a.attributes.uv0[v];
    const Vec2 l = uv_left(p), rr = uv_right(p);
    const double err = std::min(std::max(std::abs(uv.x - l.x), std::abs(uv.y - l.y)),
                                std::max(std::abs(uv.x - rr.x), std::abs(uv.y - rr.y)));
    max_uv_error = std::max(max_uv_error, err);
    EXPECT_LE(err, uv_tolerance) << "vertex " << v;
    const auto c = color_at(p);
    for (int k = 0; k < 4; ++k) EXPECT_NEAR(a.attributes.color0[v][k], c[k], color_tolerance) << v;
    const auto t = tangent_at(p);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(a.attributes.tangents[v][k], t[k], kDirectionTolerance) << v;
    EXPECT_NEAR(a.attributes.tangents[v][3], t[3], kDirectionTolerance) << "bitangent sign of vertex " << v;
    EXPECT_NEAR(a.attributes.normals[v].z, 1.0, kDirectionTolerance);
  }
  // No crack: both copies of a seam vertex decode to the very same position.
  EXPECT_EQ(copies.size(), s.unique_positions);
  for (const auto& [p, n] : copies) {
    const bool on_seam = std::abs(std::get<0>(p) - 0.5) < 1e-3;
    EXPECT_EQ(n, on_seam ? 2 : 1) << std::get<0>(p) << " " << std::get<1>(p);
  }
  std::printf("  %s: largest UV error %.3g (%.4f texels of 4096)\n", draco ? "draco" : "plain", max_uv_error,
              max_uv_error * 4096);

  ASSERT_EQ(a.materials.size(), 1u);
  const Material& got = a.materials[0];
  const Material want = baked_material();
  EXPECT_EQ(got.name, "baked");
  for (int k = 0; k < 4; ++k)
    EXPECT_NEAR(got.base_color_factor[k], want.base_color_factor[k], kFloatTolerance);
  EXPECT_NEAR(got.metallic_factor, 0.25, kFloatTolerance);
  EXPECT_NEAR(got.roughness_factor, 0.75, kFloatTolerance);
  EXPECT_NEAR(got.normal_scale, 0.7, kFloatTolerance);
  EXPECT_NEAR(got.occlusion_strength, 0.6, kFloatTolerance);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(got.emissive_factor[k], want.emissive_factor[k], kFloatTolerance);
  EXPECT_NEAR(got.emissive_strength, 2.5, kFloatTolerance);
  EXPECT_EQ(got.alpha_mode, AlphaMode::mask);
  EXPECT_NEAR(got.alpha_cutoff, 0.3, kFloatTolerance);
  EXPECT_TRUE(got.double_sided);
  // Texture references: each slot names the image of its file, decoded from the file next to the GLB.
  const std::vector<std::pair<const TextureRef*, int>> slots = {{&got.base_color_texture, 64},
                                                                {&got.metallic_roughness_texture, 64},
                                                                {&got.occlusion_texture, 64},
                                                                {&got.emissive_texture, 64},
                                                                {&got.normal_texture, 32}};
  for (const auto& [t, size] : slots) {
    ASSERT_TRUE(t->valid());
    ASSERT_LT(static_cast<std::size_t>(t->image), a.images.size());
    EXPECT_EQ(a.images[static_cast<std::size_t>(t->image)].width, size);
    EXPECT_EQ(t->texcoord, 0);
    EXPECT_EQ(t->wrap_s, TextureWrap::clamp_to_edge);
    EXPECT_EQ(t->wrap_t, TextureWrap::clamp_to_edge);
  }
  EXPECT_EQ(got.metallic_roughness_texture.image, got.occlusion_texture.image) << "ORM: one image, two slots";
  EXPECT_EQ(a.images[static_cast<std::size_t>(got.base_color_texture.image)].mime_type, "image/jpeg");
  EXPECT_EQ(a.images[static_cast<std::size_t>(got.normal_texture.image)].mime_type, "image/png");
  EXPECT_EQ(a.images.size(), 4u) << "each texture file once";
}

TEST(LevelGlb, TexturedLevelRoundTripsPlainAndDraco) {
  const SampleLevel s = sample_level();
  const Material material = baked_material();
  std::size_t sizes[2] = {0, 0};
  for (bool draco : {false, true}) {
    TempDir dir;
    write_textures(dir.path);
    WriteOptions w = plain();
    if (draco) w.compression = Compression::draco;
    Result<Bytes> glb = write_level_glb(s.mesh, appearance_of(s, &material), w);
    ASSERT_TRUE(glb) << glb.error().code << ": " << glb.error().message;
    sizes[draco] = glb->size();
    write_bytes(dir.path / "level.glb", *glb);
    const json doc = glb_json(*glb);
    ASSERT_TRUE(doc.is_object());
    const json& prim = doc["meshes"][0]["primitives"][0];
    for (const char* a : {"POSITION", "NORMAL", "TANGENT", "TEXCOORD_0", "COLOR_0"}) {
      EXPECT_TRUE(prim["attributes"].contains(a)) << a;
      if (draco) {
        EXPECT_TRUE(prim["extensions"]["KHR_draco_mesh_compression"]["attributes"].contains(a)) << a;
      }
    }
    EXPECT_EQ(doc["images"].size(), 4u);
    for (const json& image : doc["images"]) {
      EXPECT_TRUE(is_texture_file_name(image["uri"].get<std::string>())) << image;
      EXPECT_FALSE(image.contains("bufferView")) << "textures are shared files, not copied into each level";
    }
    ASSERT_EQ(doc["samplers"].size(), 1u);
    EXPECT_EQ(doc["samplers"][0]["wrapS"], 33071);
    EXPECT_EQ(doc["samplers"][0]["minFilter"], 9987) << "mipmapped: the atlas gutters are dilated for it";
    EXPECT_EQ(doc["extensionsUsed"].size(), draco ? 2u : 1u);
    EXPECT_FALSE(doc["materials"][0].contains("alphaCutoff") && doc["materials"][0]["alphaMode"] != "MASK");
    check_read_back(dir.path, s, draco);
  }
  std::printf("  level of %zu vertices: %zu bytes plain, %zu with Draco\n", s.mesh.positions.size(), sizes[0],
              sizes[1]);
  EXPECT_LT(sizes[1], sizes[0]);
}

TEST(LevelGlb, EncodeLevelWritesTheAppearanceIntoGlbOnly) {
  const SampleLevel s = sample_level();
  const Material material = baked_material();
  EncodeOptions glb;
  Result<Bytes> level = encode_level(s.mesh, 2, appearance_of(s, &material), glb);
  ASSERT_TRUE(level) << level.error().code;
  EXPECT_TRUE(glb_json(*level)["meshes"][0]["primitives"][0]["attributes"].contains("TEXCOORD_0"));
  for (OutputFormat f : {OutputFormat::obj, OutputFormat::ply}) {
    EncodeOptions o;
    o.format = f;
    Result<Bytes> refused = encode_level(s.mesh, 2, appearance_of(s, &material), o);
    ASSERT_FALSE(refused) << to_string(f);
    EXPECT_EQ(refused.error().code, "appearance_needs_glb");
    EXPECT_EQ(refused.error().kind, ErrorKind::invalid_option);
    LevelAppearance material_only;
    material_only.material = &material;
    Result<Bytes> geometry = encode_level(s.mesh, 2, material_only, o);
    ASSERT_TRUE(geometry) << "a material alone is ignored by " << to_string(f);
    Result<Bytes> same = encode_level(s.mesh, 2, o);
    ASSERT_TRUE(same);
    EXPECT_EQ(*geometry, *same);
  }
}

TEST(LevelGlb, TangentsAreUnitWithASignAndColoursClamped) {
  SampleLevel s = sample_level();
  s.tangents[0] = {3, 0, 0, 0.2f};  // long, w not a sign
  s.tangents[1] = {0, 0, 0, -5};    // degenerate
  s.colors[2] = {1.5f, -0.5f, 0.5f, 2};
  Result<Bytes> glb = write_level_glb(s.mesh, appearance_of(s, nullptr), plain());
  ASSERT_TRUE(glb) << glb.error().code;
  Result<ReadResult> r = read_mesh(*glb);
  ASSERT_TRUE(r);
  const auto& t = r->appearance.attributes.tangents;
  ASSERT_EQ(t.size(), s.mesh.positions.size());
  EXPECT_NEAR(t[0][0], 1, kFloatTolerance);
  EXPECT_EQ(t[0][3], 1.0f);
  EXPECT_NEAR(std::hypot(t[1][0], t[1][1], t[1][2]), 1, kFloatTolerance);
  EXPECT_NEAR(t[1][2], 0, kFloatTolerance) << "perpendicular to the normal (0, 0, 1)";
  EXPECT_EQ(t[1][3], -1.0f);
  const auto& c = r->appearance.attributes.color0[2];
  EXPECT_EQ(c[0], 1.0f);
  EXPECT_EQ(c[1], 0.0f);
  EXPECT_EQ(c[3], 1.0f);
  // Without normals there is no TANGENT (glTF defines it beside NORMAL only).
  WriteOptions no_normals = plain();
  no_normals.write_normals = false;
  Result<Bytes> bare = write_level_glb(s.mesh, appearance_of(s, nullptr), no_normals);
  ASSERT_TRUE(bare);
  const json attributes = glb_json(*bare)["meshes"][0]["primitives"][0]["attributes"];
  EXPECT_FALSE(attributes.contains("TANGENT"));
  EXPECT_FALSE(attributes.contains("NORMAL"));
  EXPECT_TRUE(attributes.contains("TEXCOORD_0"));
}

TEST(LevelGlb, RefusesWhatALevelFileCannotCarry) {
  const SampleLevel s = sample_level();
  auto code = [&](LevelAppearance a, WriteOptions w = plain()) {
    Result<Bytes> r = write_level_glb(s.mesh, a, w);
    return r ? std::string("ok") : r.error().code;
  };
  const Material baked = baked_material();
  const std::vector<Vec2> short_uv(s.uv.begin(), s.uv.end() - 1);
  LevelAppearance a = appearance_of(s, &baked);
  a.uv = &short_uv;
  EXPECT_EQ(code(a), "level_attribute_count");
  std::vector<std::array<float, 4>> bad_colors = s.colors;
  bad_colors[3][1] = std::nanf("");
  a = appearance_of(s, &baked);
  a.colors = &bad_colors;
  EXPECT_EQ(code(a), "non_finite_attribute");
  std::vector<Vec2> bad_uv = s.uv;
  bad_uv[4].x = INFINITY;
  a = appearance_of(s, &baked);
  a.uv = &bad_uv;
  EXPECT_EQ(code(a), "non_finite_attribute");
  a = appearance_of(s, &baked);
  a.uv = nullptr;
  EXPECT_EQ(code(a), "level_texture_without_uv");
  for (const char* bad : {"../texture_base_color.jpg", "texture_base_color.gif", "base_color.jpg", ""}) {
    a = appearance_of(s, &baked);
    a.image_files[0] = bad;
    EXPECT_EQ(code(a), "level_texture_file") << bad;
  }
  a = appearance_of(s, &baked);
  a.image_files.resize(3);  // the normal map's image 3 has no file
  EXPECT_EQ(code(a), "level_texture_file");
  Material m = baked;
  m.emissive_texture.texcoord = 1;
  a = appearance_of(s, &m);
  EXPECT_EQ(code(a), "level_texture_unsupported");
  m = baked;
  m.base_color_texture.scale = {2, 2};
  a = appearance_of(s, &m);
  EXPECT_EQ(code(a), "level_texture_unsupported");
  m = baked;
  m.base_color_texture.image = -1;  // an empty slot is just left out
  m.emissive_texture.image = -1;
  a = appearance_of(s, &m);
  EXPECT_EQ(code(a), "ok");
  a = appearance_of(s, &baked);
  WriteOptions w;
  w.texcoord_quantization_bits = 31;
  EXPECT_EQ(code(a, w), "invalid_option");
}

TEST(LevelGlb, FactorsOutsideTheSpecAreClampedAndOpaqueHasNoCutoff) {
  const SampleLevel s = sample_level();
  Material m;
  m.base_color_factor = {1.5, -1, 0.5, 1};
  m.metallic_factor = 2;
  m.roughness_factor = std::nan("");
  m.alpha_mode = AlphaMode::opaque;
  m.alpha_cutoff = 0.9;
  m.emissive_strength = 3;  // no emission: no extension
  LevelAppearance a;
  a.material = &m;
  Result<Bytes> glb = write_level_glb(s.mesh, a, plain());
  ASSERT_TRUE(glb);
  const json doc = glb_json(*glb);
  const json& mat = doc["materials"][0];
  EXPECT_EQ(mat["pbrMetallicRoughness"]["baseColorFactor"], json::array({1.0, 0.0, 0.5, 1.0}));
  EXPECT_EQ(mat["pbrMetallicRoughness"]["metallicFactor"], 1.0);
  EXPECT_EQ(mat["pbrMetallicRoughness"]["roughnessFactor"], 1.0);
  EXPECT_FALSE(mat.contains("alphaCutoff"));
  EXPECT_FALSE(mat.contains("alphaMode"));
  EXPECT_FALSE(mat.contains("extensions"));
  EXPECT_FALSE(doc.contains("extensionsUsed"));
}

// The real Duck: its own texture as a level's shared file, read back with the Duck's UVs.
TEST(LevelGlb, DuckWrittenAsATexturedLevelReadsBackWithItsTexture) {
  PDEMESH_SHARED_OR_SKIP(duck, "gltf/Duck/glTF-Binary/Duck.glb");
  Result<ReadResult> r = read_mesh_file(duck);
  ASSERT_TRUE(r) << r.error().code;
  const Appearance& in = r->appearance;
  ASSERT_EQ(in.materials.size(), 1u);
  ASSERT_TRUE(in.materials[0].base_color_texture.valid());
  const Image& image = in.images[static_cast<std::size_t>(in.materials[0].base_color_texture.image)];
  ASSERT_EQ(in.attributes.uv0.size(), r->mesh.positions.size());
  TempDir dir;
  Result<Bytes> png = encode_png(image);
  ASSERT_TRUE(png);
  write_bytes(dir.path / "texture_base_color.png", *png);
  Material m = in.materials[0];
  m.base_color_texture.image = 0;
  TriangleMesh mesh = r->mesh;
  mesh.normals = in.attributes.normals;
  for (Compression c : {Compression::none, Compression::draco}) {
    LevelAppearance a;
    a.uv = &in.attributes.uv0;
    a.material = &m;
    a.image_files = {"texture_base_color.png"};
    WriteOptions w;
    w.compression = c;
    Result<Bytes> glb = write_level_glb(mesh, a, w);
    ASSERT_TRUE(glb) << glb.error().code << ": " << glb.error().message;
    write_bytes(dir.path / "level.glb", *glb);
    Result<ReadResult> back = read_mesh_file((dir.path / "level.glb").string());
    ASSERT_TRUE(back) << back.error().code;
    EXPECT_TRUE(back->appearance.warnings.empty());
    EXPECT_EQ(back->mesh.faces.size(), r->mesh.faces.size());
    ASSERT_EQ(back->appearance.materials.size(), 1u);
    const TextureRef& t = back->appearance.materials[0].base_color_texture;
    ASSERT_TRUE(t.valid());
    const Image& got = back->appearance.images[static_cast<std::size_t>(t.image)];
    EXPECT_EQ(got.width, image.width);
    EXPECT_EQ(got.pixels, image.pixels) << "PNG is lossless";
    if (c == Compression::none) {
      ASSERT_EQ(back->appearance.attributes.uv0.size(), in.attributes.uv0.size());
      for (std::size_t v = 0; v < in.attributes.uv0.size(); ++v) {
        EXPECT_NEAR(back->appearance.attributes.uv0[v].x, in.attributes.uv0[v].x, kFloatTolerance);
        EXPECT_NEAR(back->appearance.attributes.uv0[v].y, in.attributes.uv0[v].y, kFloatTolerance);
      }
    }
    std::printf("  Duck as a level (%s): %zu bytes + %zu bytes of texture\n", to_string(c), glb->size(),
                png->size());
  }
}

// Writes the validator's samples (tests/js/level_glb.test.mjs) when it asks for them.
TEST(LevelSample, WritesValidatorSamples) {
  const char* out = std::getenv("PDEMESH_LEVEL_SAMPLE_DIR");
  if (!out || !*out)
    GTEST_SKIP() << "PDEMESH_LEVEL_SAMPLE_DIR is not set (tests/js/level_glb.test.mjs sets it)";
  const fs::path dir(out);
  fs::create_directories(dir);
  write_textures(dir);
  const SampleLevel s = sample_level();
  const Material material = baked_material();
  for (Compression c : {Compression::none, Compression::draco}) {
    WriteOptions w;
    w.compression = c;
    Result<Bytes> glb = write_level_glb(s.mesh, appearance_of(s, &material), w);
    ASSERT_TRUE(glb);
    write_bytes(dir / (std::string("textured_") + to_string(c) + ".glb"), *glb);
    Result<Bytes> bare = encode_level(test::icosphere(2), 2, EncodeOptions{OutputFormat::glb, w});
    ASSERT_TRUE(bare);
    write_bytes(dir / (std::string("untextured_") + to_string(c) + ".glb"), *bare);
  }
}

// ---- OUTDIR --------------------------------------------------------------------------------------

std::vector<LevelArtifact> two_levels() {
  std::vector<LevelArtifact> levels(2);
  for (int k = 0; k < 2; ++k) {
    levels[static_cast<std::size_t>(k)].level = k;
    levels[static_cast<std::size_t>(k)].file = level_file_name(k, OutputFormat::glb);
    levels[static_cast<std::size_t>(k)].bytes =
        Bytes(static_cast<std::size_t>(10 + k), static_cast<std::uint8_t>(k));
    levels[static_cast<std::size_t>(k)].faces = static_cast<std::size_t>(20 << (2 * k));
  }
  return levels;
}

std::vector<SharedFile> two_textures() {
  return {{"texture_base_color.jpg", "image/jpeg", "base_color", Bytes(7, 1)},
          {"texture_normal_level_0.png", "image/png", "normal_level_0", Bytes(5, 2)}};
}

TEST(OutputDir, WritesTexturesAndListsThemInTheManifest) {
  TempDir dir;
  const fs::path out = dir.path / "out";
  ASSERT_TRUE(write_output_dir(out.string(), two_levels(), two_textures(), "{}\n"));
  for (const char* f : {"level_0.glb", "level_1.glb", "texture_base_color.jpg", "texture_normal_level_0.png",
                        "manifest.json", "report.json"}) {
    EXPECT_TRUE(fs::is_regular_file(out / f)) << f;
  }
  EXPECT_EQ(read_bytes(out / "texture_base_color.jpg"), Bytes(7, 1));
  const Bytes m = read_bytes(out / "manifest.json");
  const json manifest = json::parse(m.begin(), m.end());
  ASSERT_EQ(manifest["levels"].size(), 2u);
  EXPECT_EQ(manifest["levels"][1]["file"], "level_1.glb");
  ASSERT_EQ(manifest["textures"].size(), 2u);
  EXPECT_EQ(manifest["textures"][0], json({{"file", "texture_base_color.jpg"},
                                           {"media_type", "image/jpeg"},
                                           {"role", "base_color"},
                                           {"bytes", 7}}));
  EXPECT_EQ(manifest["textures"][1]["role"], "normal_level_0");
  // No temporary files left behind by the atomic writes.
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(out)) ++files;
  EXPECT_EQ(files, 6u);
}

TEST(OutputDir, WithoutTexturesTheManifestHasAnEmptyList) {
  TempDir dir;
  ASSERT_TRUE(write_output_dir(dir.path.string(), two_levels(), "{}\n"));
  const Bytes m = read_bytes(dir.path / "manifest.json");
  const json manifest = json::parse(m.begin(), m.end());
  EXPECT_EQ(manifest["textures"], json::array());
  EXPECT_EQ(manifest["levels"].size(), 2u);
}

TEST(OutputDir, RefusesTextureNamesThatCouldLeaveIt) {
  TempDir dir;
  const fs::path out = dir.path / "out";
  for (const char* bad : {"../texture_a.png", "texture_a.png/../../x", "/tmp/texture_a.png", "texture_A.png",
                          "level_0.glb", "manifest.json", ""}) {
    std::vector<SharedFile> t = {{bad, "image/png", "a", Bytes(3, 0)}};
    Status s = write_output_dir(out.string(), two_levels(), t, "{}\n");
    ASSERT_FALSE(s) << bad;
    EXPECT_EQ(s.error().code, "output_bad_file_name") << bad;
  }
  EXPECT_FALSE(fs::exists(out)) << "nothing is written when a name is refused";
  std::vector<SharedFile> wrong_type = {{"texture_a.png", "image/jpeg", "a", Bytes(3, 0)}};
  EXPECT_EQ(write_output_dir(out.string(), two_levels(), wrong_type, "{}\n").error().code,
            "output_bad_file_name");
  std::vector<SharedFile> twice = two_textures();
  twice.push_back(twice[0]);
  EXPECT_EQ(write_output_dir(out.string(), two_levels(), twice, "{}\n").error().code, "output_bad_file_name");
}

}  // namespace
}  // namespace pdemesh
