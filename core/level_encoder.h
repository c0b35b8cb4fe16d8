// Encoding of finished levels into files: the one place that knows the output formats and how a
// level's file is named (level_<k>.<ext>). run_pipeline encodes with it, the server names and
// serves the files with it, and `pdemesh download` writes them back under the same names.
//
// Adding a format: a value in OutputFormat, its name/extension/media type below, and its writer
// in encode_level().
//
// Textured levels (issue 16) are GLB only: each level file carries TEXCOORD_0, NORMAL, TANGENT
// and COLOR_0 as given, one material, and its textures as relative URIs to files next to it
// (texture_<role>.png|jpg, named by texture_file_name()): the texture files are written once per
// job (PipelineResult::textures), and each level still opens alone in any glTF viewer.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/appearance.h"
#include "core/mesh.h"
#include "core/mesh_io.h"
#include "core/status.h"
#include "core/vec2.h"

namespace pdemesh {

enum class OutputFormat {
  glb,  // glTF 2.0 binary, Draco-compressed by default: what viewers and the web read
  obj,  // Wavefront OBJ text, vertex order kept: what learning pipelines read
  ply,  // binary PLY, vertex order kept: compact and exact (float32) for tools
};

const char* to_string(OutputFormat format);  // "glb", "obj", "ply": also the file extension
std::optional<OutputFormat> output_format_from_string(std::string_view name);
const char* media_type(OutputFormat format);  // the Content-Type the server answers with

// "level_<k>.<ext>"; every writer and reader of OUTDIR and of the job store uses this.
std::string level_file_name(int level, OutputFormat format);
// The level (>= 0) a name like "level_3.obj" stands for, or nullopt; used to recognise files.
std::optional<int> level_from_file_name(std::string_view name, OutputFormat format);

// "texture_<role>.png" or ".jpg" by the media type ("image/png", "image/jpeg"); role as in
// SharedFile::role ("base_color", "orm", "emissive", "normal_level_<k>").
std::string texture_file_name(std::string_view role, std::string_view media_type);
// Whether a name is one a texture file may have: ^texture_[a-z0-9_]{1,64}\.(png|jpg)$, never a
// path. Every writer of OUTDIR and of the job store checks names from elsewhere with it.
bool is_texture_file_name(std::string_view name);
// "image/png" or "image/jpeg" for a texture file name, nullptr for anything else.
const char* texture_media_type(std::string_view name);

// What a level carries besides its geometry. Attributes are per vertex of the mesh it is encoded
// with (for a baked level, TexturedLevel::mesh of core/bake.h, whose vertices are split at chart
// seams); a null pointer leaves the attribute out.
struct LevelAppearance {
  const std::vector<Vec2>* uv = nullptr;                        // TEXCOORD_0 (glTF: v down)
  const std::vector<std::array<float, 4>>* tangents = nullptr;  // TANGENT: xyz unit, w = +-1
  const std::vector<std::array<float, 4>>* colors = nullptr;    // COLOR_0, linear RGBA in 0..1
  // nullptr: default_material() (non-metallic grey), also for untextured levels. Its textures use
  // TEXCOORD_0 without KHR_texture_transform (the baked atlas); anything else is refused.
  const Material* material = nullptr;
  // The relative URI of each image a texture of `material` names (by TextureRef::image), e.g.
  // "texture_base_color.jpg"; each must pass is_texture_file_name(). Images the material does
  // not use may be listed (every level gets the same list; normal maps differ per level).
  std::vector<std::string> image_files;
};

struct EncodeOptions {
  OutputFormat format = OutputFormat::glb;
  WriteOptions glb;  // GLB only: Draco or plain, quantization, normals
};

// One level's file bytes. Errors: the writer's (internal; too_large for a mesh a format cannot
// index); out_of_memory (too_large) when the encoder runs out of memory.
Result<std::vector<std::uint8_t>> encode_level(const TriangleMesh& level_mesh, int level,
                                               const EncodeOptions& options);
// A level with its appearance. GLB only: an OBJ or PLY level stays geometry only, in the nested
// vertex order (core/resample.h), which a mesh split at chart seams would break, so UVs, tangents
// or colours given with format obj/ply are refused (invalid_option "appearance_needs_glb"); a
// material alone is ignored there. Errors besides encode_level's: write_level_glb's.
Result<std::vector<std::uint8_t>> encode_level(const TriangleMesh& level_mesh, int level,
                                               const LevelAppearance& appearance,
                                               const EncodeOptions& options);

// One level's GLB (a single node and mesh "level"; io_write.cpp). Errors: write_glb's, and
// invalid_input "level_attribute_count" (an attribute whose size is not the vertex count),
// "non_finite_attribute"; invalid_option "level_texture_without_uv", "level_texture_file" (a
// texture whose image has no valid file name), "level_texture_unsupported" (a texture on
// TEXCOORD_1 or with a transform).
Result<std::vector<std::uint8_t>> write_level_glb(const TriangleMesh& mesh, const LevelAppearance& appearance,
                                                  const WriteOptions& options = {});

}  // namespace pdemesh
