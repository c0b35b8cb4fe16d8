// Quality figures of the output levels (PIPELINE.md §6, issue 6): two-sided surface distance to
// the original (Hausdorff and RMS, also as % of the original's bounding-box diagonal), triangle
// shape quality Q (paper eq. 6), and normal deviation.
//
// The distance follows the usual sampled two-sided scheme (as Metro, Cignoni et al. 1998): points
// sampled area-weighted on each surface (plus its vertices) are projected onto the other surface
// with exact point-triangle distances, found through a bounding-volume hierarchy.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

// The measurements behind these defaults: docs/decisions/metrics.md.
struct MetricsOptions {
  // Random points per side, area-weighted and stratified (plus every vertex of that side), one
  // exact BVH query each (~0.5-1 us). 100k gives the RMS a sampling error well below 0.3 %; the
  // pipeline uses fewer (pipeline_level_metrics_options). 1M samples moved the RMS by < 1 %.
  std::size_t samples_per_side = 100000;
  // Also bound every vertex (of a face) of each side in the maximum. A vertex gets an exact
  // distance only when the tree cannot show it closer than the maximum of the samples, so the
  // maximum is the same as with every vertex measured exactly, at a fraction of the cost.
  bool include_vertices = true;
  // The candidate's vertices are points of the reference surface (the pipeline's surface fit puts
  // every level point on the original): their forward distance is rounding, so their bound is
  // skipped (bunny_hr level 5: 102k queries that cannot raise the maximum). The reference's
  // vertices are still bounded against the candidate.
  bool candidate_vertices_on_reference = false;
  std::uint64_t seed = 1;  // sampling is deterministic for a given seed
  int threads = 2;         // query threads (std::thread); 1 = run on the caller's thread
  bool normals = true;     // also measure the normal deviation (one query per face)
  // Normal deviation on at most this many faces spread evenly over the face list (0 = all); the
  // maximum is then over those faces only.
  std::size_t max_normal_faces = 0;
  // Local searches of the one-sided maximum, started at the largest samples of each side (on
  // distinct faces): the sampled maximum is a lower bound of the Hausdorff distance, and a
  // pattern search inside the faces of the largest samples brings it up to the local peak for
  // ~100 queries each. 0 = plain sampled maximum.
  std::size_t refine_maxima = 32;
  // Faces whose doubled area is below (this * reference diagonal)^2 count as degenerate in the
  // quality figures and are left out of the normal deviation: SOURCES.md's 1e-9 threshold.
  double degenerate_relative_size = 1e-9;
};

struct DistanceFigures {
  double hausdorff = 0;          // max(forward_max, backward_max), absolute
  double rms = 0;                // over the area-weighted samples of both sides, absolute
  double hausdorff_percent = 0;  // of the reference bounding-box diagonal
  double rms_percent = 0;
  double forward_max = 0;  // candidate samples -> reference surface
  double forward_rms = 0;
  double backward_max = 0;  // reference samples -> candidate surface
  double backward_rms = 0;
  // Area-weighted samples (in RMS and max) and vertices (in the max only: counting them in the RMS
  // would bias it by the vertex density; with 200k vs 1M samples it moved the RMS by 7 %). The
  // points of the local searches (refine_maxima) count in the max only and are not counted here.
  std::size_t forward_samples = 0;
  std::size_t backward_samples = 0;
  std::size_t forward_vertices = 0;
  std::size_t backward_vertices = 0;
};

struct QualityFigures {
  double min_quality = 0;  // over all faces (a degenerate face has Q ~ 0)
  double mean_quality = 0;
  std::size_t degenerate_faces = 0;
  std::size_t faces = 0;
};

struct NormalFigures {
  double mean_degrees = 0;         // angle between a candidate face's normal and the reference
  double max_degrees = 0;          // face normal at the closest point of its centroid
  std::size_t faces_measured = 0;  // degenerate faces (no normal) are skipped
};

struct LevelMetrics {
  DistanceFigures distance;
  QualityFigures quality;
  NormalFigures normals;
  double reference_diagonal = 0;
  double seconds = 0;
};

// The sampling run_pipeline uses for a level of `faces` faces (`finest`: the last level).
MetricsOptions pipeline_level_metrics_options(std::size_t faces, bool finest, int threads);

// Q statistics of any mesh; faces whose doubled area is at most `degenerate_doubled_area`
// (absolute) are counted as degenerate.
QualityFigures triangle_quality_figures(const TriangleMesh& mesh, double degenerate_doubled_area);

// The reference (original) surface with its BVH built once, measured against every level.
// measure() is const and may be called from several threads at once.
class SurfaceDistance {
 public:
  explicit SurfaceDistance(const TriangleMesh& reference);
  ~SurfaceDistance();
  SurfaceDistance(SurfaceDistance&&) noexcept;
  SurfaceDistance& operator=(SurfaceDistance&&) noexcept;

  double reference_diagonal() const;
  // Errors: metrics_empty_reference, metrics_empty_candidate, metrics_bad_index (invalid_input);
  // metrics_bad_option (invalid_option).
  Result<LevelMetrics> measure(const TriangleMesh& candidate, const MetricsOptions& options = {}) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pdemesh
