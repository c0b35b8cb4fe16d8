// Bake benchmark (issue 16): bunny_hr, 200 base faces, levels 0-4 (--fit surface), a synthetic
// material (a 1024^2 sRGB base-colour texture and a 512^2 metallic-roughness texture on a planar
// UV projection, vertex colours, NORMAL), baked into 1024^2 and 4096^2 atlases with a normal map
// per level at half the atlas's side (as run_pipeline bakes). Prints seconds (wall and CPU) per step;
// with --job, also the whole job through run_pipeline with textures none and auto at each size,
// the reference for the "+50 %" target.
// Targets: 4096^2 in <= 2 s on 2 cores; 1024^2 adds <= 50 % to the job's wall time.
// Usage: bench_bake [--job] [--threads N] [--supersample N] [--size N] [--no-normal-maps]

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "bench/bench_support.h"
#include "core/bake.h"
#include "core/normals.h"
#include "core/pipeline.h"
#include "core/surface_map.h"
#include "tests/bake_support.h"

namespace {

using namespace pdemesh::bench;

pdemesh::Image synthetic_image(int size, int channels, bool data) {
  pdemesh::Image im;
  im.width = im.height = size;
  im.channels = channels;
  im.pixels.resize(static_cast<std::size_t>(size) * size * channels);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      std::uint8_t* p = &im.pixels[(static_cast<std::size_t>(y) * size + x) * channels];
      const bool check = ((x / 32) + (y / 32)) % 2;
      p[0] = static_cast<std::uint8_t>(data ? 255 : (check ? 230 : 40));
      p[1] = static_cast<std::uint8_t>(data ? 64 + (x * 128) / size : (x * 255) / size);
      p[2] = static_cast<std::uint8_t>(data ? (check ? 0 : 255) : (y * 255) / size);
      if (channels == 4) p[3] = 255;
    }
  return im;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace pdemesh;
  bool job = false, normal_maps = true;
  int threads = 2, supersample = BakeOptions{}.supersample;
  std::vector<int> sizes = {1024, 4096};
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--job"))
      job = true;
    else if (!std::strcmp(argv[i], "--no-normal-maps"))
      normal_maps = false;
    else if (!std::strcmp(argv[i], "--threads") && i + 1 < argc)
      threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--supersample") && i + 1 < argc)
      supersample = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--size") && i + 1 < argc)
      sizes = {std::atoi(argv[++i])};
  }
  const std::string path = shared("original/stanford-bunny/bunny_hr.obj");
  if (path.empty()) {
    std::printf("bunny_hr absent (../shared/data): skipped\n");
    return 0;
  }
  auto t0 = Clock::now();
  Result<test::RealLevels> real = test::build_real_levels(path, 200, 4);
  if (!real) {
    std::printf("levels failed [%s] %s\n", real.error().code.c_str(), real.error().message.c_str());
    return 1;
  }
  std::printf("bunny_hr: %zu original faces, %zu base faces, levels 0-4 built in %.2f s\n",
              real->original.faces.size(), real->base.faces.size(), seconds_since(t0));

  // The synthetic appearance, per cleaned vertex (raw = cleaned here).
  const TriangleMesh& orig = real->original;
  Appearance app;
  app.images.push_back(synthetic_image(1024, 3, false));
  app.images.push_back(synthetic_image(512, 3, true));
  Material m;
  m.base_color_texture.image = 0;
  m.metallic_roughness_texture.image = 1;
  app.materials.push_back(m);
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (const Vec3& p : orig.positions)
    for (int c = 0; c < 3; ++c) lo[c] = std::min(lo[c], p[c]), hi[c] = std::max(hi[c], p[c]);
  for (const Vec3& p : orig.positions) {
    app.attributes.uv0.push_back({(p.x - lo.x) / (hi.x - lo.x), (hi.y - p.y) / (hi.y - lo.y)});
    app.attributes.color0.push_back(
        {1.0f, static_cast<float>(0.5 + 0.5 * (p.z - lo.z) / (hi.z - lo.z)), 1.0f, 1.0f});
  }
  app.attributes.normals = compute_vertex_normals(orig);
  std::vector<std::array<VertexId, 3>> raw_corners(orig.faces.begin(), orig.faces.end());
  std::vector<FaceId> raw_face(orig.faces.size());
  for (FaceId f = 0; f < raw_face.size(); ++f) raw_face[f] = f;

  t0 = Clock::now();
  Result<BaseToOriginal> map = make_base_to_original(orig, real->layout, real->params);
  if (!map) return 1;
  const double map_seconds = seconds_since(t0);

  for (int size : sizes) {
    const double c0 = cpu_seconds();
    t0 = Clock::now();
    Result<Atlas> atlas = build_atlas(real->base, {size, 4});
    if (!atlas) return 1;
    const double atlas_seconds = seconds_since(t0);
    t0 = Clock::now();
    std::vector<TexturedLevel> textured;
    for (const TriangleMesh& l : real->levels.levels) {
      Result<TexturedLevel> t = texture_level(l, real->levels.origins, real->base, *atlas);
      if (!t) return 1;
      textured.push_back(std::move(t.value()));
    }
    const double level_seconds = seconds_since(t0);
    BakeInput in;
    in.original = &orig;
    in.appearance = &app;
    in.raw_corners = &raw_corners;
    in.raw_face = &raw_face;
    in.base_to_original = *map;
    in.atlas = &*atlas;
    for (const TexturedLevel& t : textured) in.levels.push_back(&t);
    BakeOptions o;
    o.threads = threads;
    o.supersample = supersample;
    o.normal_maps = normal_maps;
    // As run_pipeline bakes: a normal map for every level, at half the atlas's side.
    o.normal_map_face_ratio = std::numeric_limits<double>::infinity();
    o.normal_map_size = std::clamp(size / 2, 64, o.normal_map_size);
    t0 = Clock::now();
    Result<BakeResult> r = bake_appearance(in, o);
    const double bake_seconds = seconds_since(t0);
    if (!r) {
      std::printf("bake failed [%s] %s\n", r.error().code.c_str(), r.error().message.c_str());
      return 1;
    }
    std::size_t normal_maps = 0;
    for (int k : r->normal_map) normal_maps += k >= 0;
    std::printf(
        "atlas %d^2 (%zu charts, %zu paired faces, utilisation %.1f %%): map %.3f s, atlas %.3f s, "
        "textured levels %.3f s, bake %.3f s (%zu texels, %zu empty; %zu normal maps), CPU %.2f s, "
        "%d threads, supersample %d\n",
        size, atlas->charts, atlas->paired_faces, 100 * atlas->texel_utilisation, map_seconds, atlas_seconds,
        level_seconds, bake_seconds, r->maps[0].texels_written, r->maps[0].texels_empty, normal_maps,
        cpu_seconds() - c0, threads, supersample);
  }

  if (job) {
    // The whole job through run_pipeline, the same mesh and appearance (raw = cleaned here), plain
    // and baked: the "+50 %" target is the baked job's wall time over the plain one's.
    PipelineOptions options;
    options.levels = 4;
    options.base_faces = 200;
    options.threads = threads;
    auto run = [&](TextureMode mode, int size) -> double {
      options.appearance.textures = mode;
      options.appearance.texture_size = size;
      PipelineContext context;
      const auto start = Clock::now();
      Result<PipelineResult> result = run_pipeline(PipelineInput{&orig, &app}, options, context);
      const double wall = seconds_since(start);
      if (!result) {
        std::printf("job failed [%s] %s\n", result.error().code.c_str(), result.error().message.c_str());
        return -1;
      }
      const BakeReport& b = result->report.bake;
      std::printf("job (bunny_hr, levels 0-4, 200 base faces, %d threads), textures %s: %.2f s wall", threads,
                  mode == TextureMode::none ? "none" : "auto", wall);
      if (b.baked)
        std::printf(", atlas %d^2, bake %.2f s, %zu texture bytes", b.texture_size, b.seconds,
                    b.texture_bytes);
      std::printf("\n");
      return wall;
    };
    const double plain = run(TextureMode::none, 0);
    for (int size : sizes) {
      const double baked = run(TextureMode::automatic, size);
      if (plain > 0 && baked > 0)
        std::printf("  baking at %d^2 adds %.0f %% to the job's wall time\n", size,
                    100 * (baked / plain - 1));
    }
  }
  return 0;
}
