// glTF materials, textures, samplers and images (core/io_gltf_internal.h). A problem here never fails
// a file whose geometry is fine: it is a warning and the default is kept; only limits are errors.
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/appearance.h"
#include "core/image_io.h"
#include "core/io_formats.h"
#include "core/io_gltf_internal.h"

namespace pdemesh::io::gltf_detail {

void GltfReader::warn(std::string text) {
  if (appearance_.warnings.size() < kMaxWarnings) {
    appearance_.warnings.push_back(std::move(text));
  } else {
    ++warnings_left_off_;
  }
}

// Every material of the file in its own index (so "material 3" means the same here and in the
// file), then default_material() once if some primitive has none.
Status GltfReader::read_materials() {
  appearance_.materials.reserve(material_count_ + 1);
  for (std::uint64_t i = 0; i < material_count_; ++i) {
    Result<Material> material = read_material(i);
    if (!material) return material.error();
    appearance_.materials.push_back(std::move(*material));
  }
  const std::uint32_t fallback = static_cast<std::uint32_t>(material_count_);
  bool need_default = false;
  for (std::uint32_t& f : face_material_) {
    if (f == kInvalidId) {
      f = fallback;
      need_default = true;
    }
  }
  if (need_default) appearance_.materials.push_back(default_material());
  appearance_.face_material = std::move(face_material_);
  if (warnings_left_off_ > 0) {
    appearance_.warnings.push_back(std::to_string(warnings_left_off_) +
                                   " more warnings left off [warnings_truncated]");
  }
  return Status::success();
}

// An optional number member in [lo, hi]; anything else is a warning and keeps `out`.
void GltfReader::number(const json& o, const char* key, double lo, double hi, double& out,
                        const std::string& where) {
  auto it = o.find(key);
  if (it == o.end()) return;
  const double v = it->is_number() ? it->get<double>() : std::nan("");
  if (!(v >= lo && v <= hi)) {
    warn(where + ": " + key + " is not a number in range [gltf_bad_material]");
    return;
  }
  out = v;
}

template <std::size_t N>
void GltfReader::numbers(const json& o, const char* key, double lo, double hi, std::array<double, N>& out,
                         const std::string& where) {
  auto it = o.find(key);
  if (it == o.end()) return;
  std::array<double, N> v{};
  bool ok = it->is_array() && it->size() == N;
  for (std::size_t i = 0; ok && i < N; ++i) {
    ok = (*it)[i].is_number() && (*it)[i].get<double>() >= lo && (*it)[i].get<double>() <= hi;
    if (ok) v[i] = (*it)[i].get<double>();
  }
  if (!ok) {
    warn(where + ": " + key + " is not " + std::to_string(N) + " numbers in range [gltf_bad_material]");
    return;
  }
  out = v;
}

Result<Material> GltfReader::read_material(std::uint64_t index) {
  const std::string where = "material " + std::to_string(index);
  const json* mat = array_item(root_, "materials", index);
  if (!mat) {
    warn(where + ": not an object [gltf_bad_material]");
    return default_material();
  }
  Material m;  // glTF's defaults: a material that says nothing is white, metallic 1, roughness 1
  auto name = mat->find("name");
  if (name != mat->end() && name->is_string()) m.name = printable(name->get<std::string>());
  constexpr double kInf = std::numeric_limits<double>::infinity();
  auto pbr = mat->find("pbrMetallicRoughness");
  if (pbr != mat->end() && pbr->is_object()) {
    numbers(*pbr, "baseColorFactor", 0, 1, m.base_color_factor, where);
    number(*pbr, "metallicFactor", 0, 1, m.metallic_factor, where);
    number(*pbr, "roughnessFactor", 0, 1, m.roughness_factor, where);
    for (auto [key, ref] : {std::pair{"baseColorTexture", &m.base_color_texture},
                            std::pair{"metallicRoughnessTexture", &m.metallic_roughness_texture}}) {
      Status s = texture(*pbr, key, *ref, where);
      if (!s) return s.error();
    }
  } else if (pbr != mat->end()) {
    warn(where + ": pbrMetallicRoughness is not an object [gltf_bad_material]");
  }
  for (auto [key, ref] :
       {std::pair{"normalTexture", &m.normal_texture}, std::pair{"occlusionTexture", &m.occlusion_texture},
        std::pair{"emissiveTexture", &m.emissive_texture}}) {
    Status s = texture(*mat, key, *ref, where);
    if (!s) return s.error();
  }
  auto normal = mat->find("normalTexture");
  if (normal != mat->end() && normal->is_object())
    number(*normal, "scale", -kInf, kInf, m.normal_scale, where);
  auto occlusion = mat->find("occlusionTexture");
  if (occlusion != mat->end() && occlusion->is_object()) {
    number(*occlusion, "strength", 0, 1, m.occlusion_strength, where);
  }
  numbers(*mat, "emissiveFactor", 0, 1, m.emissive_factor, where);
  auto alpha = mat->find("alphaMode");
  if (alpha != mat->end()) {
    const std::string mode = alpha->is_string() ? alpha->get<std::string>() : "";
    if (mode == "OPAQUE")
      m.alpha_mode = AlphaMode::opaque;
    else if (mode == "MASK")
      m.alpha_mode = AlphaMode::mask;
    else if (mode == "BLEND")
      m.alpha_mode = AlphaMode::blend;
    else
      warn(where + ": alphaMode is not OPAQUE, MASK or BLEND [gltf_bad_material]");
  }
  number(*mat, "alphaCutoff", 0, kInf, m.alpha_cutoff, where);
  auto sided = mat->find("doubleSided");
  if (sided != mat->end()) {
    if (sided->is_boolean())
      m.double_sided = sided->get<bool>();
    else
      warn(where + ": doubleSided is not a boolean [gltf_bad_material]");
  }
  auto ext = mat->find("extensions");
  if (ext != mat->end() && ext->is_object()) {
    auto strength = ext->find("KHR_materials_emissive_strength");
    if (strength != ext->end() && strength->is_object()) {
      number(*strength, "emissiveStrength", 0, kInf, m.emissive_strength, where);
    }
  }
  return m;
}

// A textureInfo: the texture, its sampler and image, the UV set and KHR_texture_transform. Any
// problem leaves `out` without an image and says why; only limits are errors.
Status GltfReader::texture(const json& parent, const char* key, TextureRef& out, const std::string& where) {
  auto it = parent.find(key);
  if (it == parent.end()) return Status::success();
  const std::string slot = std::string(key) + " of " + where;
  if (!it->is_object()) {
    warn(slot + ": not an object [gltf_bad_material]");
    return Status::success();
  }
  Result<std::optional<std::uint64_t>> index = get_uint(*it, "index");
  if (!index || !*index) {
    warn(slot + ": no texture index [gltf_bad_material]");
    return Status::success();
  }
  TextureRef t;
  Result<std::optional<std::uint64_t>> texcoord = get_uint(*it, "texCoord");
  std::uint64_t set = texcoord ? texcoord->value_or(0) : 0;
  if (!texcoord) warn(slot + ": texCoord is not an index [gltf_bad_material]");
  auto ext = it->find("extensions");
  if (ext != it->end() && ext->is_object()) {
    auto tt = ext->find("KHR_texture_transform");
    if (tt != ext->end() && tt->is_object()) {
      constexpr double kInf = std::numeric_limits<double>::infinity();
      std::array<double, 2> offset{0, 0}, scale{1, 1};
      numbers(*tt, "offset", -kInf, kInf, offset, slot);
      numbers(*tt, "scale", -kInf, kInf, scale, slot);
      number(*tt, "rotation", -kInf, kInf, t.rotation, slot);
      t.offset = Vec2{offset[0], offset[1]};
      t.scale = Vec2{scale[0], scale[1]};
      Result<std::optional<std::uint64_t>> override_set = get_uint(*tt, "texCoord");
      if (!override_set)
        warn(slot + ": KHR_texture_transform texCoord is not an index [gltf_bad_material]");
      else if (*override_set)
        set = **override_set;
    }
  }
  if (set > 1) {
    warn(slot + ": TEXCOORD_" + std::to_string(set) + " is not read [gltf_texcoord_unsupported]");
    return Status::success();
  }
  t.texcoord = static_cast<int>(set);
  const json* tex = array_item(root_, "textures", **index);
  if (!tex) {
    warn(slot + ": texture " + std::to_string(**index) + " does not exist [gltf_bad_reference]");
    return Status::success();
  }
  sampler(*tex, t, slot);
  Result<std::optional<std::uint64_t>> source = get_uint(*tex, "source");
  if (!source || !*source) {
    // KHR_texture_basisu, EXT_texture_webp and the like give the image in an extension only.
    auto text = tex->find("extensions");
    const bool elsewhere = text != tex->end() && text->is_object() && !text->empty();
    warn(slot + ": texture " + std::to_string(**index) +
         (elsewhere ? " has its image only in an extension [image_format_unsupported]"
                    : " has no image [gltf_bad_reference]"));
    return Status::success();
  }
  Result<LoadedImage> image = load_image(**source);
  if (!image) return image.error();
  if (image->index < 0) {
    warn(slot + ": image " + std::to_string(**source) + " [" + image->code + "]");
    return Status::success();
  }
  t.image = image->index;
  out = t;
  return Status::success();
}

void GltfReader::sampler(const json& tex, TextureRef& t, const std::string& slot) {
  Result<std::optional<std::uint64_t>> index = get_uint(tex, "sampler");
  if (!index || !*index) {
    if (!index) warn(slot + ": sampler is not an index [gltf_bad_reference]");
    return;  // no sampler: repeat and linear (auto) filtering
  }
  const json* s = array_item(root_, "samplers", **index);
  if (!s) {
    warn(slot + ": sampler " + std::to_string(**index) + " does not exist [gltf_bad_reference]");
    return;
  }
  auto wrap = [&](const char* key, TextureWrap& out) {
    Result<std::optional<std::uint64_t>> v = get_uint(*s, key);
    if (v && !*v) return;
    const std::uint64_t x = v ? **v : 0;
    if (x == 10497)
      out = TextureWrap::repeat;
    else if (x == 33071)
      out = TextureWrap::clamp_to_edge;
    else if (x == 33648)
      out = TextureWrap::mirrored_repeat;
    else
      warn(slot + ": sampler " + key + " is not a wrap mode [gltf_bad_sampler]");
  };
  // The mipmap filters' first word is the filter within a level (NEAREST_MIPMAP_LINEAR: nearest).
  auto filter = [&](const char* key, TextureFilter& out, bool minifying) {
    Result<std::optional<std::uint64_t>> v = get_uint(*s, key);
    if (v && !*v) return;
    const std::uint64_t x = v ? **v : 0;
    if (x == 9728 || (minifying && (x == 9984 || x == 9986)))
      out = TextureFilter::nearest;
    else if (x == 9729 || (minifying && (x == 9985 || x == 9987)))
      out = TextureFilter::linear;
    else
      warn(slot + ": sampler " + key + " is not a filter [gltf_bad_sampler]");
  };
  wrap("wrapS", t.wrap_s);
  wrap("wrapT", t.wrap_t);
  filter("magFilter", t.mag_filter, false);
  filter("minFilter", t.min_filter, true);
}

// glTF image `index`, decoded once however many textures use it. A missing, unreadable or
// undecodable image is an outcome (index -1, a code); one over the limits is an error.
Result<GltfReader::LoadedImage> GltfReader::load_image(std::uint64_t index) {
  const json* img = array_item(root_, "images", index);
  if (!img) return LoadedImage{-1, "gltf_bad_reference"};
  if (image_slots_.size() <= index) image_slots_.resize(static_cast<std::size_t>(index) + 1);
  std::optional<LoadedImage>& slot = image_slots_[static_cast<std::size_t>(index)];
  if (slot) return *slot;
  Result<LoadedImage> loaded = decode_gltf_image(*img);
  if (loaded) slot = *loaded;
  return loaded;
}

Result<GltfReader::LoadedImage> GltfReader::decode_gltf_image(const json& img) {
  auto usable = [](const Error& e) -> Result<LoadedImage> {
    if (e.kind == ErrorKind::too_large) return e;
    return LoadedImage{-1, e.code};
  };
  std::vector<std::uint8_t> owned;
  Bytes bytes;
  Result<std::optional<std::uint64_t>> view_index = get_uint(img, "bufferView");
  auto uri = img.find("uri");
  if (!view_index) return LoadedImage{-1, view_index.error().code};
  if (*view_index) {
    Result<View> view = buffer_view(**view_index, "buffer_view_out_of_range");
    if (!view) return usable(view.error());
    bytes = view->data;
  } else if (uri != img.end() && uri->is_string()) {
    Result<std::vector<std::uint8_t>> loaded = load_uri(uri->get<std::string>(), "image");
    if (!loaded) return usable(loaded.error());
    owned = std::move(*loaded);
    bytes = Bytes(owned.data(), owned.size());
  } else {
    return LoadedImage{-1, "gltf_bad_structure"};
  }
  // The MIME type is not consulted: the bytes say what they are (image_io.h).
  Result<ImageInfo> info = read_image_info(bytes);
  if (!info) return usable(info.error());
  Status s = check_image_limits(*info, options_.limits.image);
  if (!s) return s.error();
  if (!checked_add(image_bytes_, info->decoded_bytes(), image_bytes_) ||
      image_bytes_ > options_.limits.max_image_bytes) {
    return too_large("images_too_large", "glTF: the decoded images together exceed the configured limit");
  }
  Result<Image> image = decode_image(bytes, options_.limits.image);
  if (!image) return usable(image.error());
  appearance_.images.push_back(std::move(*image));
  return LoadedImage{static_cast<int>(appearance_.images.size()) - 1, {}};
}

}  // namespace pdemesh::io::gltf_detail
