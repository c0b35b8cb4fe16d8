// run_pipeline: the only place that chains the stages (STYLE.md habit 6). The CLI (`pdemesh
// remesh`) and the server's job worker both call it, so a local run and a server job take the same
// code path. It reads top to bottom in three steps:
//
//   build:  raw mesh -> clean (§0) -> [opt-in: tiny handles removed, core/handles.h] ->
//           decimate to a base mesh (§1) -> patch layout by exact geodesics (§2) -> mean-value
//           parameterization (§3) -> boundary curves + PDE patches (§4-5) ->
//           subdivision-connectivity levels 0..L (§6)
//   finish: every level encoded into its file (core/level_encoder.h) while the metrics measure it
//   report: a typed PipelineReport (core/pipeline_report.h), report.json by its to_json()
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/appearance.h"
#include "core/decimate.h"
#include "core/features.h"
#include "core/layout.h"
#include "core/level_encoder.h"
#include "core/mesh.h"
#include "core/pde_patch.h"
#include "core/pipeline_report.h"
#include "core/status.h"

namespace pdemesh {

enum class Fit {
  pde,      // the paper: grid points evaluated on the Bloor-Wilson PDE patch
  surface,  // grid points mapped through the inverse parameterization onto the original surface
  // the surface fit, then every new vertex of level k+1 moved along the normal of its prediction
  // from level k onto the original (core/normal_fit.h): a normal mesh, one scalar per detail
  normal,
};
const char* to_string(Fit fit);
std::optional<Fit> fit_from_string(std::string_view name);

// The ranges validate() enforces. proto/job_options.cpp builds the service's and the CLI's option
// table from these, so no caller can accept what the pipeline would refuse.
inline constexpr int kMaxLevels = 8;          // level 8 of 2,000 base faces is 131M faces
inline constexpr int kMinBaseFaces = 4;       // a tetrahedron; 0 means "chosen from the input"
inline constexpr int kMaxBaseFaces = 100000;  // level 0 of a base this big is already a dense mesh
inline constexpr int kMinQuantizationBits = 1;
inline constexpr int kMaxQuantizationBits = 30;  // Draco's limit for position quantization

// Appearance (issue 16): whether the levels get the input's materials baked into one texture set.
enum class TextureMode {
  automatic,  // bake when the input has a texture, vertex colours or more than one material
  none,       // plain levels with default_material() (core/appearance.h)
};
const char* to_string(TextureMode mode);
std::optional<TextureMode> texture_mode_from_string(std::string_view name);

inline constexpr int kMinTextureSize = 64;
inline constexpr int kMaxTextureSize = 4096;

// Error-driven levels (issue 20): a tolerance in percent of the bounding-box diagonal; 0 = off.
inline constexpr double kMinTolerancePercent = 0.001;
inline constexpr double kMaxTolerancePercent = 100;
// Range of feature_angle_deg besides 0 (off): below 1 degree every tessellated curve is a crease.
inline constexpr double kMinFeatureAngleDeg = 1;
inline constexpr double kMaxFeatureAngleDeg = 180;
// Range of remove_handles_percent besides 0 (off), in % of the bounding-box diagonal: below 0.01 %
// a loop is shorter than any edge of a mesh an atlas would take; above 25 % the balls span a
// quarter of the model and the repair would remove real handles wholesale.
inline constexpr double kMinRemoveHandlesPercent = 0.01;
inline constexpr double kMaxRemoveHandlesPercent = 25;
// Range of decimation.quadric_weight as a job option (error_weight), DecimateOptions' own.
inline constexpr double kMinQuadricWeight = 0;
inline constexpr double kMaxQuadricWeight = 1;

struct AppearanceOptions {
  TextureMode textures = TextureMode::automatic;
  // Atlas width = height in texels (a power of two, kMinTextureSize..kMaxTextureSize); 0 = chosen
  // from the input's textures (their used texel area, capped at kMaxTextureSize).
  int texture_size = 0;
};

struct PipelineOptions {
  int levels = 4;      // finest level L (0..kMaxLevels); level k has base_faces * 4^k faces
  int base_faces = 0;  // target base-mesh faces; 0 = chosen from the input (see decimate.h)
  // surface by default: it stays closer to the original than the PDE patches (bunny_hr level 5:
  // Hausdorff 0.19 % vs 0.53 %) and has no polar-centre artifacts; pde is the paper's fit.
  Fit fit = Fit::surface;
  EncodeOptions output;         // file format of every level (GLB with Draco by default)
  int threads = 0;              // worker threads for per-patch and per-level work; 0 = all cores
  bool compute_metrics = true;  // two-sided distance / quality per level
  // Stage options for experts and experiments; base_faces above overrides decimation.target_faces.
  DecimateOptions decimation;
  // Turns on the decimation's base-quality options (flip_between_levels, move_within_trees) when
  // the layout traces exact geodesics: every level inherits the base faces' shapes (bunny_hr,
  // level 5: min Q 0.114 -> 0.218). Measured worse with edge-graph paths, so off above the
  // geodesic limit (docs/decisions/pipeline.md).
  bool improve_base = true;
  LayoutOptions layout;
  // Above this many original faces the layout uses edge-graph paths on the cut surface instead of
  // exact geodesics (still a valid layout by construction): exact paths cost ~5 s on bunny_hr and
  // minutes on the 871k-face dragon. 0 = geodesics whatever the size. The report says which ran.
  std::size_t geodesic_face_limit = 250000;
  PdePatchOptions pde;
  AppearanceOptions appearance;
  // > 0: the levels stop at the first whose two-sided Hausdorff distance to the cleaned input is at
  // most this percentage of its bounding-box diagonal; `levels` is then the most written. The
  // distance is the pipeline's own estimate (core/metrics.h: within 0.05 % of a 1M-sample
  // figure), so it needs compute_metrics. 0 = every level up to `levels`.
  double tolerance_percent = 0;
  // Sharp features (issue 20; core/features.h): edges whose faces' normals differ by more than this
  // many degrees are creases that the base keeps (corners as base vertices, the curves as chains
  // of base edges) and the patch boundaries follow, so every level has vertices on them and none
  // across. 0 = off. The default and its measurements: docs/decisions/features.md.
  double feature_angle_deg = kDefaultFeatureAngleDeg;
  // Topological noise (issue 20; core/handles.h): > 0 removes handles and tunnels whose short loop
  // is under this percentage of the bounding-box diagonal before decimation (the levels then have
  // the repaired genus; distances are still measured to the cleaned input). 0 = the paper's
  // default: the input's topology is kept. Measurements: docs/decisions/handles.md.
  double remove_handles_percent = 0;
};

// Refuses what the pipeline cannot run (invalid_option: invalid_levels, invalid_base_faces,
// invalid_threads, invalid_quantization, invalid_texture_size, invalid_tolerance,
// invalid_feature_angle, invalid_remove_handles, tolerance_needs_metrics), before any work.
Status validate(const PipelineOptions& options);

// One finished level, as it will be served and written to OUTDIR/<file>.
struct LevelArtifact {
  int level = 0;
  std::string file;                 // level_file_name(level, format), e.g. "level_3.glb"
  std::vector<std::uint8_t> bytes;  // the encoded file
  std::size_t vertices = 0;
  std::size_t faces = 0;
  double hausdorff_percent = -1;  // two-sided Hausdorff distance to the original, % of bbox diagonal
  double rms_percent = -1;        // two-sided RMS distance, % of bbox diagonal
  double min_quality = -1;        // triangle quality Q, min over faces
  double mean_quality = -1;
  std::size_t stream_end = 0;  // bytes of PipelineResult::stream that complete this level; 0 = none
};

// The progressive stream of all levels (core/stream.h), written beside the level files.
struct StreamArtifact {
  std::string file;  // kStreamFileName, or empty when there is none
  std::vector<std::uint8_t> bytes;
};

// A file every level shares (a baked texture): stored once per job, named by the level files'
// relative URIs.
struct SharedFile {
  std::string file;        // e.g. "texture_base_color.jpg"
  std::string media_type;  // "image/jpeg", "image/png"
  std::string role;        // "base_color", "orm", "emissive", "normal_level_<k>"
  std::vector<std::uint8_t> bytes;
};

struct PipelineContext {
  // Overall progress: the stage name (e.g. "decimate", "layout", "level_3") and 0..100.
  std::function<void(const std::string& stage, double percent)> on_progress;
  // Called once per level, coarse to fine, as soon as its file is encoded and measured.
  std::function<void(const LevelArtifact& level)> on_level_ready;
  // Set to true from any thread to stop the run; run_pipeline then returns ErrorKind::canceled
  // promptly (checked between stages, between patches and between levels).
  const std::atomic<bool>* cancel = nullptr;
  // Called once, before the first on_level_ready, with the texture files every level refers to
  // (PipelineResult::textures; not called without baking): a server stores them first, so a level
  // handed out early never names a file that is not there yet.
  std::function<void(const std::vector<SharedFile>& textures)> on_textures_ready;
};

struct PipelineResult {
  std::vector<LevelArtifact> levels;  // 0..L
  std::vector<SharedFile> textures;   // empty without baking
  StreamArtifact stream;
  PipelineReport report;  // report.json: report.to_json()
};

// The input as read (ReadResult::mesh and ::appearance): raw, not yet cleaned.
struct PipelineInput {
  const TriangleMesh* mesh = nullptr;
  const Appearance* appearance = nullptr;  // nullptr or empty: geometry only, default_material()
};

Result<PipelineResult> run_pipeline(const PipelineInput& input, const PipelineOptions& options,
                                    PipelineContext& context);
// Geometry only (no appearance): run_pipeline({&raw_mesh, nullptr}, ...).
Result<PipelineResult> run_pipeline(const TriangleMesh& raw_mesh, const PipelineOptions& options,
                                    PipelineContext& context);

}  // namespace pdemesh
