// Appearance of an input mesh (issue 16): what a reader found besides the geometry, so that the
// levels can carry it (core/bake.h). Plain data, like TriangleMesh: the readers fill it, cleaning
// keeps the link from every cleaned face corner to the raw vertex it came from (CleanResult), and
// the baker samples it at original surface points.
//
// Conventions (glTF 2.0): colours and factors are linear RGBA; base-colour and emissive textures
// are sRGB-encoded, metallic-roughness, normal and occlusion textures are linear; UV (0, 0) is the
// top-left of an image, v growing downwards.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/vec2.h"
#include "core/vec3.h"

namespace pdemesh {

// A decoded image: 8-bit channels, rows top to bottom, no padding.
struct Image {
  int width = 0;
  int height = 0;
  int channels = 4;                  // 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA)
  std::vector<std::uint8_t> pixels;  // width * height * channels
  std::string mime_type;             // as found: "image/png" or "image/jpeg"
  bool empty() const { return width <= 0 || height <= 0 || pixels.empty(); }
};

enum class TextureWrap : std::uint8_t { repeat, clamp_to_edge, mirrored_repeat };
enum class TextureFilter : std::uint8_t { nearest, linear };

// A texture as a material uses it: which image, which UV set, the sampler and KHR_texture_transform.
struct TextureRef {
  int image = -1;    // index into Appearance::images; -1 = no texture (or it could not be read)
  int texcoord = 0;  // 0 = TEXCOORD_0, 1 = TEXCOORD_1 (KHR_texture_transform may override it)
  TextureWrap wrap_s = TextureWrap::repeat;
  TextureWrap wrap_t = TextureWrap::repeat;
  TextureFilter mag_filter = TextureFilter::linear;
  TextureFilter min_filter = TextureFilter::linear;  // mipmapping is the sampler's choice of footprint
  // KHR_texture_transform: uv' = T(offset) * R(rotation) * S(scale) * uv, as the extension defines.
  Vec2 offset{0, 0};
  double rotation = 0;  // radians
  Vec2 scale{1, 1};
  bool valid() const { return image >= 0; }
};

enum class AlphaMode : std::uint8_t { opaque, mask, blend };

// A glTF metallic-roughness material (other formats map onto it: OBJ's Kd / map_Kd is a base
// colour; a mesh without any material gets Material{} with metallic 0, see default_material()).
struct Material {
  std::string name;
  std::array<double, 4> base_color_factor{1, 1, 1, 1};
  TextureRef base_color_texture;
  double metallic_factor = 1;
  double roughness_factor = 1;
  TextureRef metallic_roughness_texture;  // G = roughness, B = metallic
  TextureRef normal_texture;
  double normal_scale = 1;
  TextureRef occlusion_texture;  // R = occlusion
  double occlusion_strength = 1;
  std::array<double, 3> emissive_factor{0, 0, 0};
  TextureRef emissive_texture;
  double emissive_strength = 1;  // KHR_materials_emissive_strength
  AlphaMode alpha_mode = AlphaMode::opaque;
  double alpha_cutoff = 0.5;
  bool double_sided = false;
};

// What a level gets when the input had no material: a plain, non-metallic grey (glTF's own default
// is metallic 1, which renders almost black without an environment map).
Material default_material();

// Per raw vertex (the indexing of ReadResult::mesh.positions); each vector is empty when absent.
struct VertexAttributes {
  std::vector<Vec2> uv0;                       // TEXCOORD_0
  std::vector<Vec2> uv1;                       // TEXCOORD_1
  std::vector<std::array<float, 4>> color0;    // COLOR_0, linear RGBA (RGB inputs get alpha 1)
  std::vector<Vec3> normals;                   // NORMAL (world space, unit)
  std::vector<std::array<float, 4>> tangents;  // TANGENT xyz (world space) + w (bitangent sign)
};

struct Appearance {
  std::vector<Material> materials;
  std::vector<Image> images;
  // Per raw face: index into materials; empty = every face uses materials[0] when there is one.
  std::vector<std::uint32_t> face_material;
  VertexAttributes attributes;
  // What could not be carried, said in our words (an image that did not decode, an unsupported
  // texture format): the geometry is fine, so the job goes on untextured there and the report
  // lists these.
  std::vector<std::string> warnings;

  // True when there is anything to bake: a texture, vertex colours, or more than one material.
  bool worth_baking() const;
};

}  // namespace pdemesh
