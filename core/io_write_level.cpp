// write_level_glb (core/level_encoder.h): one level with its appearance. TEXCOORD_0, NORMAL,
// TANGENT and COLOR_0 as given, one material (default_material() when none) whose textures are
// relative URIs to the job's texture files, so each level file opens alone next to them. With Draco
// every attribute is compressed (the bits are WriteOptions'); TANGENT goes as a generic attribute,
// which KHR_draco_mesh_compression maps by its unique id like any other.
#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <tuple>

#include "core/io_formats.h"
#include "core/io_write_internal.h"
#include "core/level_encoder.h"

namespace pdemesh {
namespace {

using glb::json;

Error attribute_error(const char* what) {
  return make_error(ErrorKind::invalid_input, "non_finite_attribute",
                    std::string("a level to write has a non-finite ") + what);
}

Result<std::vector<float>> uv_floats(const std::vector<Vec2>& uv) {
  std::vector<float> out(uv.size() * 2);
  for (std::size_t i = 0; i < uv.size(); ++i) {
    if (!std::isfinite(uv[i].x) || !std::isfinite(uv[i].y)) return attribute_error("UV");
    out[2 * i] = static_cast<float>(uv[i].x);
    out[2 * i + 1] = static_cast<float>(uv[i].y);
  }
  return out;
}

// Unit xyz and w exactly +-1, as the validator checks; a zero tangent (a degenerate UV triangle)
// gets a unit vector perpendicular to its normal: no normal-map detail there, but a valid frame.
Result<std::vector<float>> tangent_floats(const std::vector<std::array<float, 4>>& tangents,
                                          const std::vector<float>& unit_normal_xyz) {
  std::vector<float> out(tangents.size() * 4);
  for (std::size_t i = 0; i < tangents.size(); ++i) {
    const auto& t = tangents[i];
    if (!std::isfinite(t[0]) || !std::isfinite(t[1]) || !std::isfinite(t[2]) || !std::isfinite(t[3])) {
      return attribute_error("tangent");
    }
    Vec3 u = normalized(Vec3{t[0], t[1], t[2]});
    if (squared_norm(u) < 0.5) {
      const Vec3 n{unit_normal_xyz[3 * i], unit_normal_xyz[3 * i + 1], unit_normal_xyz[3 * i + 2]};
      u = normalized(cross(n, std::abs(n.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0}));
    }
    out[4 * i] = static_cast<float>(u.x);
    out[4 * i + 1] = static_cast<float>(u.y);
    out[4 * i + 2] = static_cast<float>(u.z);
    out[4 * i + 3] = t[3] < 0 ? -1.0f : 1.0f;
  }
  return out;
}

Result<std::vector<float>> color_floats(const std::vector<std::array<float, 4>>& colors) {
  std::vector<float> out(colors.size() * 4);
  for (std::size_t i = 0; i < colors.size(); ++i) {
    for (std::size_t c = 0; c < 4; ++c) {
      if (!std::isfinite(colors[i][c])) return attribute_error("colour");
      out[4 * i + c] = std::clamp(colors[i][c], 0.0f, 1.0f);
    }
  }
  return out;
}

int gl_wrap(TextureWrap w) {
  switch (w) {
    case TextureWrap::clamp_to_edge: return 33071;
    case TextureWrap::mirrored_repeat: return 33648;
    case TextureWrap::repeat: return 10497;
  }
  return 10497;
}

// Textures, samplers and images of the level's one material, each listed once.
class TextureTable {
 public:
  TextureTable(const LevelAppearance& appearance, bool has_uv) : appearance_(appearance), has_uv_(has_uv) {}

  // {"index": n} for a texture slot, or the error for what a level file cannot carry.
  Result<json> add(const TextureRef& t, const std::string& slot) {
    if (!has_uv_) {
      return make_error(ErrorKind::invalid_option, "level_texture_without_uv",
                        "the level's " + slot + " has no TEXCOORD_0 to read it with");
    }
    if (t.texcoord != 0 || t.offset != Vec2{0, 0} || t.rotation != 0 || t.scale != Vec2{1, 1}) {
      return make_error(ErrorKind::invalid_option, "level_texture_unsupported",
                        "the level's " + slot + " uses TEXCOORD_1 or a texture transform");
    }
    const auto& files = appearance_.image_files;
    if (t.image < 0 || static_cast<std::size_t>(t.image) >= files.size() ||
        !is_texture_file_name(files[static_cast<std::size_t>(t.image)])) {
      return make_error(ErrorKind::invalid_option, "level_texture_file",
                        "the image of the level's " + slot + " has no valid texture file name");
    }
    const std::size_t image = image_index(static_cast<std::size_t>(t.image));
    // Mipmapped minification (LINEAR_MIPMAP_LINEAR / NEAREST_MIPMAP_NEAREST): the baked atlas is
    // dilated into its gutters so that mip levels stay clean.
    const int min = t.min_filter == TextureFilter::nearest ? 9984 : 9987;
    const int mag = t.mag_filter == TextureFilter::nearest ? 9728 : 9729;
    const auto sampler_key = std::tuple{gl_wrap(t.wrap_s), gl_wrap(t.wrap_t), mag, min};
    auto s = samplers_.find(sampler_key);
    if (s == samplers_.end()) {
      s = samplers_.emplace(sampler_key, sampler_json_.size()).first;
      sampler_json_.push_back({{"wrapS", std::get<0>(sampler_key)},
                               {"wrapT", std::get<1>(sampler_key)},
                               {"magFilter", mag},
                               {"minFilter", min}});
    }
    const auto texture_key = std::pair{image, s->second};
    auto tex = textures_.find(texture_key);
    if (tex == textures_.end()) {
      tex = textures_.emplace(texture_key, texture_json_.size()).first;
      texture_json_.push_back({{"source", image}, {"sampler", s->second}});
    }
    return json{{"index", tex->second}};
  }

  void store(json& doc) const {
    if (texture_json_.empty()) return;
    doc["textures"] = texture_json_;
    doc["samplers"] = sampler_json_;
    doc["images"] = image_json_;
  }

 private:
  std::size_t image_index(std::size_t image) {
    auto it = images_.find(image);
    if (it != images_.end()) return it->second;
    images_[image] = image_json_.size();
    image_json_.push_back({{"uri", appearance_.image_files[image]}});
    return image_json_.size() - 1;
  }

  const LevelAppearance& appearance_;
  bool has_uv_;
  std::map<std::size_t, std::size_t> images_;
  std::map<std::tuple<int, int, int, int>, std::size_t> samplers_;
  std::map<std::pair<std::size_t, std::size_t>, std::size_t> textures_;
  json image_json_ = json::array(), sampler_json_ = json::array(), texture_json_ = json::array();
};

// A factor as the validator accepts it: finite and inside the spec's range.
double factor(double v, double lo, double hi, double fallback) {
  return std::isfinite(v) ? std::clamp(v, lo, hi) : fallback;
}

Result<json> material_json(const Material& m, TextureTable& textures, bool& emissive_strength_used) {
  json pbr = {{"baseColorFactor", json::array()},
              {"metallicFactor", factor(m.metallic_factor, 0, 1, 1)},
              {"roughnessFactor", factor(m.roughness_factor, 0, 1, 1)}};
  for (double c : m.base_color_factor) pbr["baseColorFactor"].push_back(factor(c, 0, 1, 1));
  json mat = json::object();
  const std::string name = io::printable(m.name);
  if (!name.empty()) mat["name"] = name;
  // Sets into[key] = {"index": ...} when the slot has a texture.
  auto slot = [&](const TextureRef& t, const char* key, json& into) -> Status {
    if (!t.valid()) return Status::success();
    Result<json> ref = textures.add(t, key);
    if (!ref) return ref.error();
    into[key] = std::move(ref.value());
    return Status::success();
  };
  if (Status s = slot(m.base_color_texture, "baseColorTexture", pbr); !s) return s.error();
  if (Status s = slot(m.metallic_roughness_texture, "metallicRoughnessTexture", pbr); !s) return s.error();
  mat["pbrMetallicRoughness"] = std::move(pbr);
  if (Status s = slot(m.normal_texture, "normalTexture", mat); !s) return s.error();
  if (mat.contains("normalTexture"))
    mat["normalTexture"]["scale"] = std::isfinite(m.normal_scale) ? m.normal_scale : 1.0;
  if (Status s = slot(m.occlusion_texture, "occlusionTexture", mat); !s) return s.error();
  if (mat.contains("occlusionTexture"))
    mat["occlusionTexture"]["strength"] = factor(m.occlusion_strength, 0, 1, 1);
  if (Status s = slot(m.emissive_texture, "emissiveTexture", mat); !s) return s.error();
  const std::array<double, 3> emissive = {factor(m.emissive_factor[0], 0, 1, 0),
                                          factor(m.emissive_factor[1], 0, 1, 0),
                                          factor(m.emissive_factor[2], 0, 1, 0)};
  const bool emits = emissive[0] > 0 || emissive[1] > 0 || emissive[2] > 0;
  if (emits) mat["emissiveFactor"] = emissive;
  const double strength = std::isfinite(m.emissive_strength) ? std::max(0.0, m.emissive_strength) : 1.0;
  if (emits && strength != 1) {
    mat["extensions"]["KHR_materials_emissive_strength"] = {{"emissiveStrength", strength}};
    emissive_strength_used = true;
  }
  if (m.alpha_mode == AlphaMode::mask) {
    mat["alphaMode"] = "MASK";
    mat["alphaCutoff"] = std::isfinite(m.alpha_cutoff) ? std::max(0.0, m.alpha_cutoff) : 0.5;
  } else if (m.alpha_mode == AlphaMode::blend) {
    mat["alphaMode"] = "BLEND";
  }
  if (m.double_sided) mat["doubleSided"] = true;
  return mat;
}

template <class T>
Status check_count(const std::vector<T>* attribute, std::size_t vertices, const char* what) {
  if (attribute && attribute->size() != vertices) {
    return make_error(ErrorKind::invalid_input, "level_attribute_count",
                      std::string("the level's ") + what + " are not one per vertex");
  }
  return Status::success();
}

}  // namespace

Result<std::vector<std::uint8_t>> write_level_glb(const TriangleMesh& mesh, const LevelAppearance& appearance,
                                                  const WriteOptions& options) {
  const bool draco = options.compression == Compression::draco;
  if (draco) {
    if (Status s = glb::check_draco_options(options); !s) return s.error();
  }
  if (Status s = glb::check_mesh_to_write(mesh); !s) return s.error();
  const std::size_t n = mesh.positions.size();
  if (Status s = check_count(appearance.uv, n, "UVs"); !s) return s.error();
  if (Status s = check_count(appearance.tangents, n, "tangents"); !s) return s.error();
  if (Status s = check_count(appearance.colors, n, "colours"); !s) return s.error();

  // The material first: a texture the file cannot carry is refused before any encoding work.
  const Material material = appearance.material ? *appearance.material : default_material();
  TextureTable textures(appearance, appearance.uv != nullptr);
  bool emissive_strength_used = false;
  Result<json> material_doc = material_json(material, textures, emissive_strength_used);
  if (!material_doc) return material_doc.error();

  const std::vector<float> xyz = glb::to_float3(mesh.positions);
  const bool with_normals = options.write_normals && mesh.normals.size() == n;
  const std::vector<float> normals = with_normals ? glb::unit_normals(mesh.normals) : std::vector<float>{};
  std::vector<float> uv, tangents, colors;
  if (appearance.uv) {
    Result<std::vector<float>> r = uv_floats(*appearance.uv);
    if (!r) return r.error();
    uv = std::move(r.value());
  }
  // glTF defines TANGENT only beside NORMAL (the bitangent is their cross product times w).
  const bool with_tangents = appearance.tangents && with_normals;
  if (with_tangents) {
    Result<std::vector<float>> r = tangent_floats(*appearance.tangents, normals);
    if (!r) return r.error();
    tangents = std::move(r.value());
  }
  if (appearance.colors) {
    Result<std::vector<float>> r = color_floats(*appearance.colors);
    if (!r) return r.error();
    colors = std::move(r.value());
  }

  // POSITION and NORMAL first, in write_glb's order: a level without appearance encodes to the
  // very Draco stream it did before levels had materials.
  using Kind = glb::DracoAttribute::Kind;
  struct Slot {
    const char* name;
    const char* type;
    glb::DracoAttribute draco;
  };
  std::vector<Slot> slots = {
      {"POSITION", "VEC3", {Kind::position, 3, &xyz, options.position_quantization_bits}}};
  if (with_normals)
    slots.push_back({"NORMAL", "VEC3", {Kind::normal, 3, &normals, options.normal_quantization_bits}});
  if (with_tangents) {
    slots.push_back({"TANGENT", "VEC4", {Kind::generic, 4, &tangents, options.tangent_quantization_bits}});
  }
  if (appearance.uv) {
    slots.push_back({"TEXCOORD_0", "VEC2", {Kind::texcoord, 2, &uv, options.texcoord_quantization_bits}});
  }
  if (appearance.colors) {
    slots.push_back({"COLOR_0", "VEC4", {Kind::color, 4, &colors, options.color_quantization_bits}});
  }

  glb::GlbParts parts;
  json primitive = {{"mode", 4}, {"material", 0}};
  if (draco) {
    std::vector<glb::DracoAttribute> attributes;
    for (const Slot& s : slots) attributes.push_back(s.draco);
    Result<std::vector<std::uint8_t>> encoded = glb::draco_encode(mesh, attributes, options);
    if (!encoded) return encoded.error();
    const std::size_t view = parts.add_view(*encoded, 0);
    json ids = json::object();
    for (std::size_t i = 0; i < slots.size(); ++i) {
      ids[slots[i].name] = attributes[i].unique_id;
      parts.accessors.push_back({{"componentType", glb::kFloat}, {"count", n}, {"type", slots[i].type}});
      primitive["attributes"][slots[i].name] = parts.accessors.size() - 1;
    }
    primitive["extensions"]["KHR_draco_mesh_compression"] = {{"bufferView", view}, {"attributes", ids}};
    parts.accessors.push_back(
        {{"componentType", glb::kUnsignedInt}, {"count", mesh.faces.size() * 3}, {"type", "SCALAR"}});
  } else {
    for (const Slot& s : slots)
      primitive["attributes"][s.name] = parts.add_float_accessor(*s.draco.values, n, s.type);
    parts.add_index_accessor(mesh);
  }
  primitive["indices"] = parts.accessors.size() - 1;
  json& position = parts.accessors[primitive["attributes"]["POSITION"].get<std::size_t>()];
  position["min"] = glb::min_max(xyz, false);
  position["max"] = glb::min_max(xyz, true);

  json doc;
  doc["asset"] = {{"version", "2.0"}, {"generator", "pdemesh"}};
  doc["scene"] = 0;
  doc["scenes"] = json::array({{{"nodes", json::array({0})}}});
  doc["nodes"] = json::array({{{"name", "level"}, {"mesh", 0}}});
  doc["meshes"] = json::array({{{"name", "level"}, {"primitives", json::array({primitive})}}});
  doc["materials"] = json::array({std::move(material_doc.value())});
  textures.store(doc);
  json used = json::array();
  if (draco) used.push_back("KHR_draco_mesh_compression");
  if (emissive_strength_used) used.push_back("KHR_materials_emissive_strength");
  if (!used.empty()) doc["extensionsUsed"] = used;
  if (draco) doc["extensionsRequired"] = json::array({"KHR_draco_mesh_compression"});
  return glb::assemble_glb(doc, parts);
}

}  // namespace pdemesh
