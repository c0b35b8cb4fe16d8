// The bake step of run_pipeline (issue 16): one texture atlas for every level, the input's
// materials, textures and colours baked into it, and the texture files the levels refer to.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <utility>

#include "core/image_io.h"
#include "core/parallel.h"
#include "core/pipeline_internal.h"
#include "core/surface_map.h"

namespace pdemesh::pipeline_internal {

bool canceled(const PipelineContext& context) {
  return context.cancel && context.cancel->load(std::memory_order_relaxed);
}

Error canceled_error() { return make_error(ErrorKind::canceled, "canceled", "the run was canceled"); }

namespace {

// Which materials the raw faces use (face_material empty: material 0).
std::vector<bool> used_materials(const Appearance& app, std::size_t raw_faces) {
  std::vector<bool> used(app.materials.size(), false);
  if (app.face_material.empty()) {
    if (!used.empty()) used[0] = true;
    return used;
  }
  for (std::size_t f = 0; f < raw_faces && f < app.face_material.size(); ++f) {
    if (app.face_material[f] < used.size()) used[app.face_material[f]] = true;
  }
  return used;
}

// The texels the input's textures cover as its faces use them (UV area x image texels, summed over
// faces: a texture tiled twice counts twice), and at least two per original face (vertex colours,
// normal maps).
double used_texels(const TriangleMesh& raw, const Appearance& app, std::size_t original_faces) {
  double texels = 0;
  const bool per_face = !app.face_material.empty();
  for (std::size_t f = 0; f < raw.faces.size(); ++f) {
    const std::size_t mi = per_face ? (f < app.face_material.size() ? app.face_material[f] : 0) : 0;
    if (mi >= app.materials.size()) continue;
    const Material& m = app.materials[mi];
    double best = 0;
    for (const TextureRef* t : {&m.base_color_texture, &m.metallic_roughness_texture, &m.normal_texture,
                                &m.occlusion_texture, &m.emissive_texture}) {
      if (!t->valid() || t->image >= static_cast<int>(app.images.size())) continue;
      const std::vector<Vec2>& uv = t->texcoord == 1 ? app.attributes.uv1 : app.attributes.uv0;
      const Triangle& tri = raw.faces[f];
      if (tri[0] >= uv.size() || tri[1] >= uv.size() || tri[2] >= uv.size()) continue;
      const Vec2 a = uv[tri[1]] - uv[tri[0]], b = uv[tri[2]] - uv[tri[0]];
      const double area = 0.5 * std::abs(a.x * b.y - a.y * b.x) * std::abs(t->scale.x * t->scale.y);
      const Image& im = app.images[t->image];
      best = std::max(best, area * static_cast<double>(im.width) * static_cast<double>(im.height));
    }
    texels += best;
  }
  return std::max(texels, 2.0 * static_cast<double>(original_faces));
}

// The atlas side when the user gave none: the used texels over the share of the atlas the charts
// fill, rounded up to a power of two in 512..kMaxTextureSize. The floor is for small, sharp
// textures, which a resampling at 1:1 blurs: checker_sphere (a 64^2 checkerboard) level 4 renders at
// 28.1 dB in a 256 atlas, 30.2 in 512, 30.5 in 1024; Duck gains 0.05 dB from 1024 to 2048.
int automatic_texture_size(double texels, double utilisation) {
  const double side = std::sqrt(texels / std::clamp(utilisation, 0.2, 1.0));
  int size = 512;
  while (size < kMaxTextureSize && size < side) size *= 2;
  return size;
}

// Maps the input does not vary go into the material's factors instead of a texture: no used
// material has a metallic-roughness texture and all agree on the factors -> no metallic-roughness
// texture; none has an occlusion texture -> none (the baked value would be 1 everywhere).
void fold_constant_maps(const Appearance& app, const std::vector<bool>& used, Material& m,
                        std::vector<std::string>& folded) {
  bool mr_texture = false, occlusion_texture = false, same_factors = true;
  const Material* first = nullptr;
  for (std::size_t i = 0; i < app.materials.size(); ++i) {
    if (!used[i]) continue;
    const Material& u = app.materials[i];
    mr_texture = mr_texture || u.metallic_roughness_texture.valid();
    occlusion_texture = occlusion_texture || u.occlusion_texture.valid();
    if (!first)
      first = &u;
    else
      same_factors = same_factors && u.metallic_factor == first->metallic_factor &&
                     u.roughness_factor == first->roughness_factor;
  }
  const Material defaults = default_material();
  if (!first) first = &defaults;
  if (!mr_texture && same_factors) {
    m.metallic_roughness_texture = TextureRef{};
    m.metallic_factor = first->metallic_factor;
    m.roughness_factor = first->roughness_factor;
    folded.push_back("metallic_roughness");
  }
  if (!occlusion_texture) {
    m.occlusion_texture = TextureRef{};
    folded.push_back("occlusion");
  }
}

// A baked image as a file: JPEG where it is opaque colour or a normal map, PNG where it has alpha.
// Measured on BoxTextured level 0 (render PSNR against the original): PNG normal maps or JPEG
// quality 98 change 40.94 dB by < 0.12 dB, at 2.3x (PNG) the bytes; a 2048 atlas instead of 1024
// changes nothing either. The remaining error is at colour edges (resampling, mip chains).
Result<SharedFile> encode_texture(Image& image, const std::string& role) {
  if (image.channels == 4) {
    bool opaque = true;
    for (std::size_t i = 3; i < image.pixels.size() && opaque; i += 4) opaque = image.pixels[i] == 255;
    if (opaque) {
      std::vector<std::uint8_t> rgb(image.pixels.size() / 4 * 3);
      for (std::size_t i = 0, j = 0; i < image.pixels.size(); i += 4, j += 3) {
        rgb[j] = image.pixels[i];
        rgb[j + 1] = image.pixels[i + 1];
        rgb[j + 2] = image.pixels[i + 2];
      }
      image.pixels = std::move(rgb);
      image.channels = 3;
    }
  }
  SharedFile file;
  file.role = role;
  Result<std::vector<std::uint8_t>> bytes =
      image.channels == 4 || image.channels == 2 ? encode_png(image) : encode_jpeg(image, 90);
  if (!bytes) return bytes.error();
  file.media_type = image.channels == 4 || image.channels == 2 ? "image/png" : "image/jpeg";
  file.file = texture_file_name(role, file.media_type);
  file.bytes = std::move(bytes.value());
  return file;
}

}  // namespace

// Why the levels are not baked, or "" when they are.
std::string bake_skip_reason(const Appearance* app, const PipelineOptions& options) {
  if (options.output.format != OutputFormat::glb) return "format_not_glb";
  if (options.appearance.textures == TextureMode::none) return "textures_none";
  if (!app || !app->worth_baking()) return "nothing_to_bake";
  return "";
}

// The atlas, the levels split at its seams, the bake and its files (§ issue 16: one texture set for
// every level, because levels nest).
// nullopt: the base has more faces than an atlas of kMaxTextureSize can hold charts for.
Result<std::optional<BakedLevels>> bake_levels(const TriangleMesh& raw_mesh, const Appearance& app,
                                               const CleanResult& cleaned, const BuiltLevels& built,
                                               const PipelineOptions& options, int threads,
                                               PipelineContext& context, BakeReport& report) {
  const TriangleMesh& base = built.decimated.base_mesh;
  const std::vector<TriangleMesh>& levels = built.levels.levels;
  // The atlas: the size asked for (or chosen from the input), grown until every chart gets at
  // least kMinChartTexels inside its gutters, at most kMaxTextureSize; past that the gutters narrow.
  // A base of ~10k faces needs it (2CylinderEngine.glb: 10,649 charts do not fit 1024^2).
  constexpr int kMinChartTexels = 8;
  const int asked = options.appearance.texture_size;
  report.texture_size_automatic = asked == 0;
  std::optional<Atlas> atlas;
  const double texels = asked != 0 ? 0.0 : used_texels(raw_mesh, app, cleaned.mesh.face_count());
  for (const int gutter : {4, 2, 1}) {
    Result<Atlas> probe = build_atlas(base, AtlasOptions{kMaxTextureSize, gutter});
    if (!probe) continue;
    const int columns = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(probe->charts))));
    int size = asked != 0 ? asked : automatic_texture_size(texels, probe->texel_utilisation);
    while (size < kMaxTextureSize && size / std::max(columns, 1) < 2 * gutter + kMinChartTexels) size *= 2;
    Result<Atlas> a =
        size == kMaxTextureSize ? std::move(probe) : build_atlas(base, AtlasOptions{size, gutter});
    if (!a) continue;
    if (size != asked && asked != 0) {
      report.warnings.push_back("texture_size " + std::to_string(asked) + " has no room for " +
                                std::to_string(a->charts) + " charts: baked at " + std::to_string(size) +
                                " [texture_size_raised]");
    }
    if (gutter != 4) {
      report.warnings.push_back("atlas gutters narrowed to " + std::to_string(gutter) + " texels for " +
                                std::to_string(a->charts) +
                                " charts: mipmaps may bleed at chart edges "
                                "[atlas_gutter_narrowed]");
    }
    atlas = std::move(a.value());
    break;
  }
  if (!atlas) return std::optional<BakedLevels>();  // the caller says why
  const int size = atlas->size;
  report.texture_size = size;
  report.charts = atlas->charts;
  report.paired_faces = atlas->paired_faces;
  report.texel_utilisation = atlas->texel_utilisation;

  BakedLevels out;
  out.levels.resize(levels.size());
  std::vector<std::optional<Error>> errors(levels.size());
  parallel_for(levels.size(), threads, [&](std::size_t k) {
    Result<TexturedLevel> t = texture_level(levels[k], built.levels.origins, base, *atlas);
    if (t)
      out.levels[k] = std::move(t.value());
    else
      errors[k] = t.error();
  });
  for (const std::optional<Error>& e : errors) {
    if (e) return *e;
  }
  if (canceled(context)) return canceled_error();

  Result<BaseToOriginal> to_original = make_base_to_original(cleaned.mesh, built.layout, built.params);
  if (!to_original) return to_original.error();
  BakeInput input;
  input.original = &cleaned.mesh;
  input.appearance = &app;
  input.raw_corners = &cleaned.raw_corners;
  input.raw_face = &cleaned.raw_face;
  input.base_to_original = std::move(to_original.value());
  input.atlas = &*atlas;
  for (const TexturedLevel& l : out.levels) input.levels.push_back(&l);
  BakeOptions bake_options;
  bake_options.threads = threads;
  // Every level gets its normal map, the finest too: its own vertex normals round the input's
  // creases and lose the input's normal map (two-material cube, level 1 without a map: 22.2 dB).
  bake_options.normal_map_face_ratio = std::numeric_limits<double>::infinity();
  // Normal maps at half the atlas's side: render PSNR within 0.04 dB of full size (Duck levels 0-4,
  // BoxTextured, normal_map_plane), 2.4x fewer texture bytes and 2.8x less bake time on Duck (0.78 ->
  // 0.28 s); a quarter costs BoxTextured 5 dB (40.9 -> 35.5).
  bake_options.normal_map_size = std::clamp(size / 2, kMinTextureSize, bake_options.normal_map_size);
  Result<BakeResult> baked = bake_appearance(input, bake_options, context.cancel);
  if (!baked) return baked.error();
  for (const BakedMapFigures& f : baked->maps) {
    report.maps.push_back({f.name, f.texels_written, f.texels_empty, f.seconds});
  }
  for (const std::string& w : baked->warnings) report.warnings.push_back(w);

  Material material = baked->material;
  fold_constant_maps(app, used_materials(app, raw_mesh.faces.size()), material, report.folded_maps);
  // Files for the images some level's material refers to, in image order.
  std::vector<std::string> role(baked->images.size());
  std::vector<bool> referenced(baked->images.size(), false);
  auto mark = [&](const TextureRef& t, const std::string& name) {
    if (!t.valid() || t.image >= static_cast<int>(role.size())) return;
    referenced[t.image] = true;
    role[t.image] = name;
  };
  mark(material.base_color_texture, "base_color");
  mark(material.metallic_roughness_texture, "orm");
  mark(material.occlusion_texture, "orm");
  mark(material.emissive_texture, "emissive");
  for (std::size_t k = 0; k < baked->normal_map.size(); ++k) {
    if (baked->normal_map[k] < 0) continue;
    TextureRef t;
    t.image = baked->normal_map[k];
    mark(t, "normal_level_" + std::to_string(k));
  }
  out.image_files.assign(baked->images.size(), "");
  for (std::size_t i = 0; i < baked->images.size(); ++i) {
    if (!referenced[i]) continue;
    Result<SharedFile> file = encode_texture(baked->images[i], role[i]);
    if (!file) return file.error();
    out.image_files[i] = file->file;
    report.textures.push_back({file->file, file->role, file->media_type, baked->images[i].width,
                               baked->images[i].height, file->bytes.size()});
    report.texture_bytes += file->bytes.size();
    out.files.push_back(std::move(file.value()));
  }
  for (std::size_t k = 0; k < levels.size(); ++k) {
    Material m = material;
    if (k < baked->normal_map.size() && baked->normal_map[k] >= 0) {
      m.normal_texture.image = baked->normal_map[k];
      m.normal_texture.wrap_s = m.normal_texture.wrap_t = TextureWrap::clamp_to_edge;
      m.normal_scale = 1;
    }
    out.materials.push_back(std::move(m));
  }
  return std::optional<BakedLevels>(std::move(out));
}

}  // namespace pdemesh::pipeline_internal
