// run_pipeline: the only place that chains the stages (STYLE.md habit 6). The CLI (`pdemesh
// remesh`) and the server's job worker both call it, so a local run and a server job take the same
// code path.
//
//   raw mesh -> clean (§0) -> decimate to a base mesh (§1) -> patch layout by exact geodesics (§2)
//   -> mean-value parameterization (§3) -> boundary curves + PDE patches (§4-5)
//   -> subdivision-connectivity levels 0..L (§6) -> metrics -> GLB per level + report
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/decimate.h"
#include "core/layout.h"
#include "core/mesh.h"
#include "core/mesh_io.h"
#include "core/pde_patch.h"
#include "core/status.h"

namespace pdemesh {

enum class Fit {
  pde,      // the paper: grid points evaluated on the Bloor-Wilson PDE patch
  surface,  // grid points mapped through the inverse parameterization onto the original surface
};
const char* to_string(Fit fit);

struct PipelineOptions {
  int levels = 4;          // finest level L (0..8); level k has base_faces * 4^k faces
  int base_faces = 0;      // target base-mesh faces; 0 = chosen from the input (see decimate.h)
  // surface by default: it stays closer to the original than the PDE patches (bunny_hr level 5:
  // Hausdorff 0.22 % vs 0.90 %) and has no polar-centre artifacts; pde is the paper's fit.
  Fit fit = Fit::surface;
  WriteOptions output;     // GLB encoding of every level (Draco by default)
  int threads = 0;         // worker threads for per-patch work; 0 = all cores
  bool compute_metrics = true;  // two-sided distance / quality per level (costs a few % of the run)
  // Stage options for experts and experiments; base_faces above overrides decimation.target_faces.
  DecimateOptions decimation;
  // Turn on the decimation's base-quality options (flip_between_levels, move_within_trees: no
  // vertex is created, base vertices stay original vertices) whenever the layout traces exact
  // geodesics (up to geodesic_face_limit faces). Every level inherits the base faces' shapes; with
  // the layout's re-cuts of thin corners, bunny_hr at 200 base faces, level 5: mean Q 0.70 -> 0.84,
  // min Q 0.114 -> 0.218, Hausdorff 0.22 -> 0.19 %, decimation 0.09 -> 0.18 s. Above the limit
  // (edge-path layout) they were measured worse: dragon level-4 Hausdorff 0.27 -> 0.49 %, +1.5 s.
  bool improve_base = true;
  LayoutOptions layout;
  // Exact-geodesic paths cost ~5 s on bunny_hr (60k faces) here and minutes on the 871k-face
  // dragon; above this many original faces the layout uses edge-graph paths on the cut surface
  // instead (still a valid layout by construction; the dragon then takes ~25 s end to end).
  // 0 = geodesics whatever the size. The report says which was used.
  std::size_t geodesic_face_limit = 250000;
  PdePatchOptions pde;
};

// One finished level, as it will be served and written to OUTDIR/level_<k>.glb.
struct LevelArtifact {
  int level = 0;
  std::vector<std::uint8_t> glb;
  std::size_t vertices = 0;
  std::size_t faces = 0;
  double hausdorff_percent = -1;  // two-sided Hausdorff distance to the original, % of bbox diagonal
  double rms_percent = -1;        // two-sided RMS distance, % of bbox diagonal
  double min_quality = -1;        // triangle quality Q, min over faces
  double mean_quality = -1;
};

struct PipelineContext {
  // Overall progress: the stage name (e.g. "decimate", "layout", "level_3") and 0..100.
  std::function<void(const std::string& stage, double percent)> on_progress;
  // Called once per level, coarse to fine, as soon as its GLB is encoded.
  std::function<void(const LevelArtifact& level)> on_level_ready;
  // Set to true from any thread to stop the run; run_pipeline then returns ErrorKind::canceled
  // promptly (checked between stages and between patches).
  const std::atomic<bool>* cancel = nullptr;
};

struct PipelineResult {
  std::vector<LevelArtifact> levels;  // 0..L
  std::string report_json;            // the report.json document (see README "report.json")
};

Result<PipelineResult> run_pipeline(const TriangleMesh& raw_mesh, const PipelineOptions& options,
                                    PipelineContext& context);

// Writes OUTDIR/level_<k>.glb, OUTDIR/manifest.json and OUTDIR/report.json, each atomically
// (temporary file + rename), creating OUTDIR if needed. Shared by `pdemesh remesh`,
// `pdemesh download` and the server's job store, so all three produce the same layout.
Status write_output_dir(const std::string& out_dir, const PipelineResult& result);

// The manifest document: {"levels": [{level, file, vertices, faces, bytes, hausdorff_percent,
// rms_percent, min_quality}]}.
std::string manifest_json(const PipelineResult& result);

}  // namespace pdemesh
