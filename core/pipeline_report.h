// The report of one run_pipeline call (report.json): what each stage did, how long it took, and
// the figures of every level. A typed struct filled as the run goes, serialised by one to_json(),
// so a new figure is one field plus one line there. The keys are a contract (README, report.json):
// extend, never rename.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "core/decimate.h"
#include "core/layout.h"

namespace pdemesh {

struct StageTiming {
  std::string name;  // "clean", "decimate", "layout", "parameterize", "pde", "resample", "metrics", "encode"
  double seconds = 0;
};

// One extra base attempt after the lost-part check (run_pipeline).
struct BaseRetry {
  std::size_t base_faces = 0;       // the base that lost a part
  double backward_max_percent = 0;  // its finest level's original-to-level distance
  double forward_max_percent = 0;
};

struct DecimationReport {
  std::size_t base_vertices = 0;
  std::size_t base_faces = 0;
  std::size_t target_faces = 0;
  std::size_t components = 0;
  std::size_t collapses = 0;
  int freezing_levels = 0;
  std::vector<std::size_t> collapses_per_level;
  std::string stop_reason;
  std::size_t level_flips = 0;
  std::size_t base_flips = 0;
  std::size_t tree_moves = 0;
  std::size_t halves = 1;
  std::size_t seam_vertices = 0;
  std::size_t boundary_corners = 0;
  std::size_t seam_pass_faces = 0;
  std::vector<BaseRetry> retries;
  DecimateResult::Refusals refusals;
  DecimateResult::Features features;  // sharp features found and kept (PipelineOptions::feature_angle_deg)
  double quadric_weight = 0;          // DecimateOptions::quadric_weight used (job option error_weight)
  double quadric_level_share = 0;     // its level share; 0 when the weight is 0 (not used)
  // Empty when the base reached its target; else why not, in a sentence (stop_reason says which
  // rule stopped it, this what in the input is behind it and what may help).
  std::string target_missed;
  double seconds = 0;
};

// Topological noise removal (PipelineOptions::remove_handles_percent; core/handles.h).
struct HandlesReport {
  double size_percent = 0;
  std::optional<int> genus_before, genus_after;
  std::size_t removed = 0;  // genus decrease
  std::size_t cuts = 0, band_cuts = 0, enclosed_cuts = 0;
  std::size_t refused_separating = 0, refused_boundary = 0;
  std::size_t seeds = 0;
  int passes = 0;
  std::size_t faces_removed = 0, faces_added = 0, vertices_added = 0;
  double seconds = 0;
};

struct LayoutReport {
  LayoutStats stats;
  // From the parameterization of the patches (§3).
  std::size_t inverted_parameter_triangles = 0;
  std::size_t degenerate_parameter_triangles = 0;
  std::size_t parameterization_edges_split = 0;
  std::size_t parameterization_faces_split = 0;
  bool geodesics_skipped_for_size = false;
};

struct PdeReport {
  int modes = 0;
  int modes_used_min = 0;
  double a = 0, u1 = 0, u2 = 0;
  int samples = 0;
  double max_fit_residual_relative = 0;
  double rms_fit_residual_relative = 0;
  double max_curve_residual_relative = 0;
  int guard_level = 0;
  std::size_t guard_blended_patches = 0;
  std::size_t guard_refused_faces = 0;
  double guard_blended_node_fraction = 0;
  std::size_t guard_unresolved_faces = 0;
  double seconds = 0;
};

struct ResampleReport {
  int relax_iterations = 0;
  std::size_t relax_moves = 0;
  std::size_t relax_refused = 0;
  std::size_t evaluations = 0;
};

struct LevelDistanceReport {
  double hausdorff_percent = 0;
  double rms_percent = 0;
  double forward_max_percent = 0;
  double backward_max_percent = 0;
  std::size_t samples_per_side = 0;
  std::size_t degenerate_faces = 0;
  // Normal deviation: measured on the finest level only.
  std::optional<double> normal_deviation_mean_deg, normal_deviation_max_deg;
  std::optional<std::size_t> normal_deviation_faces;
};

struct LevelReport {
  int level = 0;
  std::size_t vertices = 0;
  std::size_t faces = 0;
  std::size_t bytes = 0;
  double min_quality = 0;
  double mean_quality = 0;
  std::optional<LevelDistanceReport> distance;  // absent with compute_metrics off
  std::size_t components = 0;
  std::size_t boundary_loops = 0;
  std::optional<int> genus;  // nullopt: non-manifold
  std::size_t non_manifold_edges = 0;
  std::size_t non_manifold_vertices = 0;
};

// One baked texture file (PipelineResult::textures).
struct TextureFileReport {
  std::string file;
  std::string role;  // "base_color", "orm", "emissive", "normal_level_<k>"
  std::string media_type;
  int width = 0, height = 0;
  std::size_t bytes = 0;
};

struct BakedMapReport {
  std::string name;
  std::size_t texels_written = 0;
  std::size_t texels_empty = 0;
  double seconds = 0;
};

// Appearance (issue 16): what the input carried and what the levels got.
struct BakeReport {
  bool baked = false;
  // Why (not): "baked", "textures_none" (option), "nothing_to_bake" (no texture, colours or second
  // material), "format_not_glb" (obj/ply levels are geometry only).
  std::string reason;
  std::size_t input_materials = 0, input_images = 0;
  bool input_uv = false, input_colors = false, input_normals = false, input_tangents = false;
  int texture_size = 0;
  bool texture_size_automatic = false;
  std::size_t charts = 0, paired_faces = 0;
  double texel_utilisation = 0;
  std::vector<BakedMapReport> maps;
  std::vector<TextureFileReport> textures;
  std::size_t texture_bytes = 0;
  // Constant maps folded into material factors instead of a file (e.g. an untextured metallic-
  // roughness: "orm").
  std::vector<std::string> folded_maps;
  std::vector<std::string> warnings;  // the reader's and the baker's: what could not be carried
  double seconds = 0;                 // atlas + textured levels + bake + image encoding
};

// Error-driven levels (PipelineOptions::tolerance_percent).
struct ToleranceReport {
  double percent = 0;
  std::optional<int> met_at_level;  // the first level within the tolerance; nullopt: none up to `levels`
  int finest_level = 0;             // the finest level written
  double finest_hausdorff_percent = 0;
};

struct OptionsReport {
  int levels = 0;
  int base_faces = 0;
  std::string fit;
  std::string format;
  std::string compression;
  std::string textures;
  int texture_size = 0;  // as given: 0 = automatic (BakeReport::texture_size says what ran)
  double tolerance = 0;  // percent; 0 = off
  int threads = 0;
  bool improve_base = false;
};

// fit = normal (core/normal_fit.h): where the new vertices of one level went.
struct NormalFitLevelReport {
  int level = 0;
  std::size_t new_vertices = 0, on_line = 0, missed = 0, folded = 0;
};

// The progressive stream (core/stream.h).
struct StreamReport {
  std::string file;
  std::size_t bytes = 0;
  int position_bits = 0, tangent_shift = 0;
  double step_percent = 0;  // quantization step, % of the finest level's bbox diagonal
  std::vector<std::size_t> level_end;
  double seconds = 0;
};

struct PipelineReport {
  std::string input_json;  // `pdemesh info --json` of the cleaned input (core/mesh_info.h)
  OptionsReport options;
  std::vector<StageTiming> stages;
  std::optional<HandlesReport> handles;  // null without --remove-handles
  DecimationReport decimation;
  LayoutReport layout;
  std::optional<PdeReport> pde;  // fit = pde only (null otherwise)
  ResampleReport resample;
  BakeReport bake;
  std::optional<ToleranceReport> tolerance;  // null without a tolerance
  std::vector<LevelReport> levels;
  std::vector<NormalFitLevelReport> normal_fit;  // fit = normal only (null otherwise)
  std::optional<StreamReport> stream;
  double seconds = 0;

  // The report.json document, pretty-printed, with a final newline.
  std::string to_json() const;
};

}  // namespace pdemesh
