// Baking the input's appearance onto the levels (issue 16; ../shared/design/APPEARANCE.md): one
// texture atlas serves every level, because levels nest. Each base face gets a place in a chart
// (pairs of base faces across a base edge share a square chart), a level vertex's UV is the affine
// image of its origin on the base mesh (ResampleResult::origins), and every texel maps back, by the
// inverse of that affine map, to a parameter point of one base face, then through the inverse
// parameterization to a point of the original surface, where the original material is sampled.
//
//   atlas:  build_atlas(base mesh)                       -> Atlas (charts, UV of a base point)
//   levels: texture_level(level, origins, atlas)          -> TexturedLevel (split at chart seams)
//   bake:   bake_appearance(original, appearance, map, atlas, levels) -> BakeResult (images, material)
//
// This stage knows nothing of files or encoders: images come out decoded (core/appearance.h) and
// the encoder writes them (core/level_encoder.h).
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/appearance.h"
#include "core/mesh.h"
#include "core/status.h"
#include "core/vec2.h"

namespace pdemesh {

// ---- atlas ------------------------------------------------------------------------------------

struct AtlasOptions {
  int size = 1024;  // atlas width = height in texels (a power of two, 64..4096)
  int gutter = 4;   // texels of dilated border around every chart (>= 2^m keeps m mip levels clean)
};

// Where one base face lies in the atlas: UV = origin + bary[1] * axis_u + bary[2] * axis_v
// (bary[0] is implied), UV in [0, 1]^2 with (0, 0) the top-left texel corner (glTF convention).
struct ChartPlacement {
  std::uint32_t chart = 0;  // index of the chart (a square; one or two base faces)
  Vec2 origin{0, 0};        // UV of the face's corner 0
  Vec2 axis_u{0, 0};        // UV step from corner 0 to corner 1
  Vec2 axis_v{0, 0};        // UV step from corner 0 to corner 2
};

struct Atlas {
  int size = 0;
  int gutter = 0;
  std::vector<ChartPlacement> faces;  // per base face
  std::size_t charts = 0;
  std::size_t paired_faces = 0;  // base faces sharing a square chart with a neighbour
  double texel_utilisation = 0;  // fraction of atlas texels inside some face
  // UV of a point of base face f given by its barycentric weights (of f's corners, in order).
  Vec2 uv(FaceId f, const std::array<double, 3>& bary) const;
};

// Errors: invalid_option "bake_bad_option" (size not a power of two in 64..4096, negative gutter).
Result<Atlas> build_atlas(const TriangleMesh& base, const AtlasOptions& options = {});

// A level ready for a textured file: vertices split where a level vertex lies in several charts
// (so each copy has one UV), with the level's own vertex normals and tangents (the frame the
// normal map of this level is baked in; written as TANGENT so viewers need not recompute it).
struct TexturedLevel {
  TriangleMesh mesh;                           // positions, faces (same order as the level), normals
  std::vector<Vec2> uv;                        // per vertex of mesh (TEXCOORD_0)
  std::vector<std::array<float, 4>> tangents;  // per vertex: xyz unit, w = +-1 (glTF TANGENT)
  std::vector<VertexId> level_vertex;          // per vertex of mesh: the level vertex it copies
};

// `level`: a level of ResampleResult (face t of level k lies in base face t >> 2k); `origins`:
// ResampleResult::origins (its first level.vertex_count() entries are this level's).
// Errors: internal "bake_bad_origin" when an origin names no face of the base.
Result<TexturedLevel> texture_level(const TriangleMesh& level, const std::vector<SurfacePoint>& origins,
                                    const TriangleMesh& base, const Atlas& atlas);

// ---- bake -------------------------------------------------------------------------------------

// A point of the cleaned original mesh: a face and the barycentric weights of its three corners.
struct OriginalPoint {
  FaceId face = kInvalidId;  // kInvalidId: the parameter point maps nowhere (the texel stays empty)
  std::array<double, 3> barycentric{};
};
// The inverse parameterization as the baker needs it: base face f, barycentric weights in f ->
// the original surface point (run_pipeline builds it from the patch parameterizations and the
// layout's cut faces: make_base_to_original, core/surface_map.h). Must be thread-safe.
using BaseToOriginal = std::function<OriginalPoint(FaceId base_face, const std::array<double, 3>& bary)>;

struct BakeOptions {
  // Texel samples per axis (2 = 4 samples a texel): anti-aliasing. 0 = auto: 2 where the atlas has
  // fewer than 8 texels per original face, else 1 (a texel then lies within one original
  // triangle; the source textures are filtered at the texel's footprint either way). Changed from
  // a fixed 2: at 4096^2 (bunny_hr: 222 texels a face) 4 samples cost 4x and change nothing visible.
  int supersample = 0;
  bool normal_maps = true;  // one tangent-space normal map per level (run_pipeline: every level)
  // A level whose faces are already this many times the original's needs no normal map: its own
  // geometry carries the shading (saves a map the size of the atlas for the finest level).
  double normal_map_face_ratio = 1.0;
  // Largest side of a normal map (a power of two; the atlas's size when that is smaller): the maps
  // share the atlas's layout at this resolution. Added with the implementation: at 4096^2 five
  // normal maps cost twice the colour maps (bunny_hr levels 0-4: 3.8 of 7.3 s CPU), while 2048^2
  // still gives the original's faces ~55 texels each.
  int normal_map_size = 2048;
  int threads = 0;  // 0 = all cores
};

struct BakeInput {
  const TriangleMesh* original = nullptr;  // cleaned
  const Appearance* appearance = nullptr;  // as read (raw vertex indexing)
  // Per cleaned original face: the raw vertex of each corner (CleanResult::raw_corners) and the
  // raw face it came from (CleanResult::raw_face, for Appearance::face_material).
  const std::vector<std::array<VertexId, 3>>* raw_corners = nullptr;
  const std::vector<FaceId>* raw_face = nullptr;
  BaseToOriginal base_to_original;
  const Atlas* atlas = nullptr;
  std::vector<const TexturedLevel*> levels;  // 0..L, for the per-level normal maps
};

struct BakedMapFigures {
  std::string name;  // "base_color", "orm", "emissive", "normal_level_<k>"
  std::size_t texels_written = 0;
  std::size_t texels_empty = 0;  // inside charts but mapping nowhere (filled by dilation)
  double seconds = 0;
};

struct BakeResult {
  // One material for every level; textures refer to the images below by index into `images`.
  Material material;
  // Base colour (sRGB RGBA, atlas size), orm (linear RGB: R occlusion, G roughness, B metallic;
  // the material's metallic-roughness AND occlusion texture), emissive (sRGB RGB, only when some
  // input emits; emissive_factor / emissive_strength carry its scale), then the normal maps
  // (linear RGB, at most BakeOptions::normal_map_size a side). Textures use TEXCOORD_0 and
  // clamp_to_edge.
  std::vector<Image> images;
  // Per level: index into images, -1 = none for that level. The material leaves normal_texture
  // empty: a level's file sets it to its own map (same UVs, glTF TANGENT semantics: bitangent =
  // cross(normal, tangent) * w, pointing up the image).
  std::vector<int> normal_map;
  bool has_vertex_colors = false;  // the input had COLOR_0 (baked into the base colour)
  std::vector<BakedMapFigures> maps;
  std::vector<std::string> warnings;
  double seconds = 0;
};

// Errors: invalid_input "bake_bad_input" (a pointer missing, sizes that do not match);
// canceled when `cancel` becomes true.
Result<BakeResult> bake_appearance(const BakeInput& input, const BakeOptions& options,
                                   const std::atomic<bool>* cancel = nullptr);

}  // namespace pdemesh
