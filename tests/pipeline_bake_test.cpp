// run_pipeline with the input's appearance (issue 16): when it bakes, what the levels carry, and
// that every level file reads back with UVs inside its atlas and the shared material. The render
// comparison against the original is tests/js/appearance_render.test.mjs; the baker's own tests are
// bake_test.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/mesh_io.h"
#include "core/pipeline.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

namespace fs = std::filesystem;

struct BakeRun {
  ReadResult input;
  PipelineResult result;
};

Result<BakeRun> run_file(const std::string& path, PipelineOptions options) {
  Result<ReadResult> read = read_mesh_file(path);
  if (!read) return read.error();
  BakeRun run{std::move(read.value()), {}};
  PipelineContext context;
  std::size_t textures_seen = 0;
  bool level_before_textures = false;
  context.on_textures_ready = [&](const std::vector<SharedFile>& t) { textures_seen = t.size(); };
  context.on_level_ready = [&](const LevelArtifact&) {
    if (textures_seen == 0) level_before_textures = true;
  };
  Result<PipelineResult> r =
      run_pipeline(PipelineInput{&run.input.mesh, &run.input.appearance}, options, context);
  if (!r) return r.error();
  run.result = std::move(r.value());
  // Textures, when there are any, are announced before the first level.
  EXPECT_EQ(textures_seen, run.result.textures.size());
  if (!run.result.textures.empty()) {
    EXPECT_FALSE(level_before_textures);
  }
  return run;
}

// The job's files in a fresh folder, as OUTDIR holds them, read back level by level with the
// folder as resource_dir (so the level's relative texture URIs resolve).
fs::path write_files(const PipelineResult& result, const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("pdemesh_pipeline_bake_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto put = [&](const std::string& file, const std::vector<std::uint8_t>& bytes) {
    std::ofstream(dir / file, std::ios::binary)
        .write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  };
  for (const LevelArtifact& l : result.levels) put(l.file, l.bytes);
  for (const SharedFile& t : result.textures) put(t.file, t.bytes);
  return dir;
}

Result<ReadResult> read_level(const fs::path& dir, const std::string& file) {
  ReadOptions options;
  options.resource_dir = dir.string();
  return read_mesh_file((dir / file).string(), options);
}

PipelineOptions small(int levels) {
  PipelineOptions o;
  o.levels = levels;
  o.compute_metrics = false;
  return o;
}

TEST(PipelineBake, DuckLevelsCarryUvsAndTheBakedMaterial) {
  PDEMESH_SHARED_OR_SKIP(path, "gltf/Duck/glTF-Binary/Duck.glb");
  Result<BakeRun> run = run_file(path, small(3));
  ASSERT_TRUE(run.ok()) << run.error().code << ": " << run.error().message;
  const PipelineResult& r = run->result;
  const BakeReport& bake = r.report.bake;
  EXPECT_TRUE(bake.baked);
  EXPECT_EQ(bake.reason, "baked");
  EXPECT_TRUE(bake.texture_size_automatic);
  EXPECT_GE(bake.texture_size, 512);  // the Duck's own texture is 512^2
  EXPECT_LE(bake.texture_size, 2048);
  // Duck's material has no metallic-roughness or occlusion texture: folded into factors.
  EXPECT_NE(std::find(bake.folded_maps.begin(), bake.folded_maps.end(), "metallic_roughness"),
            bake.folded_maps.end());
  std::map<std::string, const SharedFile*> by_role;
  for (const SharedFile& t : r.textures) by_role[t.role] = &t;
  ASSERT_TRUE(by_role.count("base_color"));
  EXPECT_EQ(by_role["base_color"]->media_type, "image/jpeg");  // opaque
  EXPECT_FALSE(by_role.count("orm"));
  // A normal map for every level: the coarse ones carry the input's detail, the finer ones its
  // shading where their own normals round it.
  for (const LevelArtifact& l : r.levels) {
    EXPECT_EQ(by_role.count("normal_level_" + std::to_string(l.level)), 1u) << "level " << l.level;
  }
  std::size_t texels = 0, empty = 0;
  for (const BakedMapReport& m : bake.maps) {
    texels += m.texels_written;
    empty += m.texels_empty;
  }
  EXPECT_GT(texels, 0u);
  EXPECT_LT(empty, texels / 100 + 1) << "texels inside charts that map nowhere";

  const fs::path dir = write_files(r, "duck");
  for (const LevelArtifact& l : r.levels) {
    Result<ReadResult> back = read_level(dir, l.file);
    ASSERT_TRUE(back.ok()) << l.file << ": " << back.error().code;
    const Appearance& a = back->appearance;
    EXPECT_TRUE(a.warnings.empty()) << l.file << ": " << (a.warnings.empty() ? "" : a.warnings.front());
    ASSERT_EQ(a.attributes.uv0.size(), back->mesh.positions.size()) << l.file;
    for (const Vec2& uv : a.attributes.uv0) {
      ASSERT_TRUE(uv.x >= 0 && uv.x <= 1 && uv.y >= 0 && uv.y <= 1)
          << l.file << " UV " << uv.x << "," << uv.y;
    }
    EXPECT_EQ(a.attributes.tangents.size(), back->mesh.positions.size()) << l.file;
    EXPECT_EQ(back->mesh.face_count(), l.faces) << l.file;
    ASSERT_EQ(a.materials.size(), 1u) << l.file;
    const Material& m = a.materials[0];
    ASSERT_TRUE(m.base_color_texture.valid()) << l.file;
    const Image& image = a.images.at(m.base_color_texture.image);
    EXPECT_EQ(image.width, bake.texture_size);
    EXPECT_EQ(m.metallic_factor, 0.0);  // the Duck's factor, not glTF's default 1
    ASSERT_TRUE(m.normal_texture.valid()) << l.file;
    EXPECT_NE(a.images.at(m.normal_texture.image).pixels, image.pixels) << l.file;
  }
  // The report says it, under its contract keys.
  const nlohmann::json j = nlohmann::json::parse(r.report.to_json());
  EXPECT_EQ(j["bake"]["baked"], true);
  EXPECT_EQ(j["bake"]["textures"].size(), r.textures.size());
  EXPECT_EQ(j["options"]["textures"], "auto");
  fs::remove_all(dir);
}

TEST(PipelineBake, TwoMaterialsBecomeOneTextureWithBothColours) {
  const std::string path = test::source_dir() + "/tests/data/appearance/two_material_cube.glb";
  ASSERT_TRUE(fs::exists(path)) << path;
  Result<BakeRun> run = run_file(path, small(2));
  ASSERT_TRUE(run.ok()) << run.error().code << ": " << run.error().message;
  const PipelineResult& r = run->result;
  ASSERT_TRUE(r.report.bake.baked) << r.report.bake.reason;
  const fs::path dir = write_files(r, "cube");
  Result<ReadResult> back = read_level(dir, r.levels.back().file);
  ASSERT_TRUE(back.ok()) << back.error().code;
  const Appearance& a = back->appearance;
  ASSERT_EQ(a.materials.size(), 1u);
  ASSERT_TRUE(a.materials[0].base_color_texture.valid());
  // The input's two base colours, as sRGB bytes, both appear at the level's vertices' UVs.
  const Appearance& in = run->input.appearance;
  ASSERT_EQ(in.materials.size(), 2u);
  const Image& image = a.images.at(a.materials[0].base_color_texture.image);
  std::set<std::array<int, 3>> seen;
  for (const Vec2& uv : a.attributes.uv0) {
    const int x = std::clamp(static_cast<int>(uv.x * image.width), 0, image.width - 1);
    const int y = std::clamp(static_cast<int>(uv.y * image.height), 0, image.height - 1);
    const std::uint8_t* p = &image.pixels[(static_cast<std::size_t>(y) * image.width + x) * image.channels];
    seen.insert({p[0] / 16, p[1] / 16, p[2] / 16});
  }
  EXPECT_GE(seen.size(), 2u) << "one colour for a two-material cube";
  fs::remove_all(dir);
}

TEST(PipelineBake, SaysWhyItDidNotBake) {
  PDEMESH_SHARED_OR_SKIP(path, "gltf/Duck/glTF-Binary/Duck.glb");
  PipelineOptions none = small(1);
  none.appearance.textures = TextureMode::none;
  Result<BakeRun> run = run_file(path, none);
  ASSERT_TRUE(run.ok()) << run.error().code;
  EXPECT_FALSE(run->result.report.bake.baked);
  EXPECT_EQ(run->result.report.bake.reason, "textures_none");
  EXPECT_TRUE(run->result.textures.empty());
  Result<ReadResult> plain = read_mesh(run->result.levels.back().bytes);
  ASSERT_TRUE(plain.ok());
  EXPECT_TRUE(plain->appearance.attributes.uv0.empty());

  PipelineOptions obj = small(1);
  obj.output.format = OutputFormat::obj;
  run = run_file(path, obj);
  ASSERT_TRUE(run.ok()) << run.error().code;
  EXPECT_EQ(run->result.report.bake.reason, "format_not_glb");

  run = run_file(test::sample_model(), small(1));
  ASSERT_TRUE(run.ok()) << run.error().code;
  EXPECT_EQ(run->result.report.bake.reason, "nothing_to_bake");
  EXPECT_TRUE(run->result.textures.empty());
}

TEST(PipelineBake, ATextureSizeGivenIsTheAtlasSize) {
  PDEMESH_SHARED_OR_SKIP(path, "gltf/Duck/glTF-Binary/Duck.glb");
  PipelineOptions o = small(1);
  o.appearance.texture_size = 256;
  Result<BakeRun> run = run_file(path, o);
  ASSERT_TRUE(run.ok()) << run.error().code;
  EXPECT_EQ(run->result.report.bake.texture_size, 256);
  EXPECT_FALSE(run->result.report.bake.texture_size_automatic);
  for (const TextureFileReport& t : run->result.report.bake.textures) {
    if (t.role == "base_color") {
      EXPECT_EQ(t.width, 256);
    }
  }
}

// A base with more charts than the asked size holds: the atlas grows (and says so) instead of
// failing the job (2CylinderEngine.glb's 10,649 charts did not fit 1024^2).
TEST(PipelineBake, ManyChartsGrowTheAtlasInsteadOfFailing) {
  const TriangleMesh sphere = test::icosphere(4);  // 5,120 faces
  Appearance app;
  Material red = default_material(), blue = default_material();
  red.base_color_factor = {0.8, 0.1, 0.1, 1};
  blue.base_color_factor = {0.1, 0.1, 0.8, 1};
  app.materials = {red, blue};
  for (std::size_t f = 0; f < sphere.face_count(); ++f)
    app.face_material.push_back(sphere.positions[sphere.faces[f][0]].z > 0);
  ASSERT_TRUE(app.worth_baking());
  PipelineOptions o = small(1);
  o.base_faces = 2000;
  o.appearance.texture_size = 256;
  PipelineContext context;
  Result<PipelineResult> r = run_pipeline(PipelineInput{&sphere, &app}, o, context);
  ASSERT_TRUE(r.ok()) << r.error().code << ": " << r.error().message;
  const BakeReport& bake = r->report.bake;
  ASSERT_TRUE(bake.baked) << bake.reason;
  EXPECT_GT(bake.charts, 500u);
  EXPECT_GT(bake.texture_size, 256);
  bool said = false;
  for (const std::string& w : bake.warnings)
    said = said || w.find("[texture_size_raised]") != std::string::npos;
  EXPECT_TRUE(said);
  EXPECT_FALSE(r->textures.empty());
}

}  // namespace
}  // namespace pdemesh
