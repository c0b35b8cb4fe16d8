// run_pipeline: the stages of PIPELINE.md chained in one function that reads top to bottom:
// build the levels, finish them (encode + measure), report. Every stage is a sibling
// (core/<stage>.h) taking and returning plain data; only this file knows their order and how the
// data of one becomes the input of the next.
#include "core/pipeline.h"
#include "core/pipeline_internal.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <new>
#include <optional>
#include <stdexcept>
#include <thread>
#include <utility>

#include "core/bake.h"
#include "core/clean.h"
#include "core/decimate.h"
#include "core/geodesic.h"
#include "core/handles.h"
#include "core/image_io.h"
#include "core/layout.h"
#include "core/mesh_info.h"
#include "core/metrics.h"
#include "core/normal_fit.h"
#include "core/normals.h"
#include "core/parallel.h"
#include "core/parameter_triangle.h"
#include "core/parameterize.h"
#include "core/pde_patch.h"
#include "core/resample.h"
#include "core/stream.h"
#include "core/surface_map.h"
#include "core/topology.h"

namespace pdemesh {

const char* to_string(Fit fit) {
  switch (fit) {
    case Fit::pde: return "pde";
    case Fit::surface: return "surface";
    case Fit::normal: return "normal";
  }
  return "surface";
}

std::optional<Fit> fit_from_string(std::string_view name) {
  if (name == "pde") return Fit::pde;
  if (name == "surface") return Fit::surface;
  if (name == "normal") return Fit::normal;
  return std::nullopt;
}

const char* to_string(TextureMode mode) { return mode == TextureMode::none ? "none" : "auto"; }

std::optional<TextureMode> texture_mode_from_string(std::string_view name) {
  if (name == "auto") return TextureMode::automatic;
  if (name == "none") return TextureMode::none;
  return std::nullopt;
}

Status validate(const PipelineOptions& options) {
  if (options.levels < 0 || options.levels > kMaxLevels) {
    return make_error(ErrorKind::invalid_option, "invalid_levels",
                      "levels must be between 0 and " + std::to_string(kMaxLevels));
  }
  if (options.base_faces != 0 && (options.base_faces < kMinBaseFaces || options.base_faces > kMaxBaseFaces)) {
    return make_error(ErrorKind::invalid_option, "invalid_base_faces",
                      "base_faces must be 0 (automatic) or between " + std::to_string(kMinBaseFaces) +
                          " and " + std::to_string(kMaxBaseFaces));
  }
  if (options.threads < 0) {
    return make_error(ErrorKind::invalid_option, "invalid_threads", "threads must be >= 0");
  }
  // Checked here, not only when the first level is encoded after the whole run.
  const int bits = options.output.glb.position_quantization_bits;
  if (bits < kMinQuantizationBits || bits > kMaxQuantizationBits) {
    return make_error(ErrorKind::invalid_option, "invalid_quantization",
                      "position quantization bits must be between " + std::to_string(kMinQuantizationBits) +
                          " and " + std::to_string(kMaxQuantizationBits));
  }
  const double tol = options.tolerance_percent;
  if (!std::isfinite(tol) || (tol != 0 && (tol < kMinTolerancePercent || tol > kMaxTolerancePercent))) {
    return make_error(ErrorKind::invalid_option, "invalid_tolerance",
                      "tolerance must be 0 (off) or a percentage from 0.001 to 100");
  }
  const double fa = options.feature_angle_deg;
  if (!std::isfinite(fa) || (fa != 0 && (fa < kMinFeatureAngleDeg || fa > kMaxFeatureAngleDeg))) {
    return make_error(ErrorKind::invalid_option, "invalid_feature_angle",
                      "feature_angle must be 0 (off) or an angle from 1 to 180 degrees");
  }
  const double rh = options.remove_handles_percent;
  if (!std::isfinite(rh) || (rh != 0 && (rh < kMinRemoveHandlesPercent || rh > kMaxRemoveHandlesPercent))) {
    return make_error(
        ErrorKind::invalid_option, "invalid_remove_handles",
        "remove_handles must be 0 (off) or a percentage of the bounding-box diagonal from 0.01 to 25");
  }
  if (tol > 0 && !options.compute_metrics) {
    return make_error(ErrorKind::invalid_option, "tolerance_needs_metrics",
                      "a tolerance needs the level metrics (they measure the distance it stops at)");
  }
  const int size = options.appearance.texture_size;
  if (size != 0 && (size < kMinTextureSize || size > kMaxTextureSize || (size & (size - 1)) != 0)) {
    return make_error(ErrorKind::invalid_option, "invalid_texture_size",
                      "texture_size must be 0 (from the input) or a power of two from " +
                          std::to_string(kMinTextureSize) + " to " + std::to_string(kMaxTextureSize));
  }
  return Status::success();
}

namespace {

using namespace pipeline_internal;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Progress bookkeeping: each stage owns a slice of 0..100, so the bar never runs backwards.
class Progress {
 public:
  explicit Progress(PipelineContext& context) : context_(context) {}
  void report(const std::string& stage, double percent) {
    percent = std::clamp(percent, last_, 100.0);
    last_ = percent;
    if (context_.on_progress) context_.on_progress(stage, percent);
  }

 private:
  PipelineContext& context_;
  double last_ = 0;
};

// A point of a layout path at arc fraction t (0 at path.vertices.front()).
Vec3 point_on_path(const TriangleMesh& cut_mesh, const LayoutPath& path, double t) {
  const auto& f = path.arc_fraction;
  const auto it = std::upper_bound(f.begin(), f.end(), t);
  std::size_t hi = static_cast<std::size_t>(it - f.begin());
  if (hi == 0) return cut_mesh.positions[path.vertices.front()];
  if (hi >= f.size()) return cut_mesh.positions[path.vertices.back()];
  const std::size_t lo = hi - 1;
  const double span = f[hi] - f[lo];
  const double s = span > 0 ? (t - f[lo]) / span : 0.0;
  return cut_mesh.positions[path.vertices[lo]] * (1.0 - s) + cut_mesh.positions[path.vertices[hi]] * s;
}

// Lost-part check (build_checked_levels): a finest level whose backward distance exceeds this
// percentage of the diagonal and this multiple of the forward one is built again from a base this
// much larger (at least 8 faces more), at most kBaseRetries times. In the sweep of every
// reference, converted and dirty model only camelhead.glb met it (15.7 % backward vs 2.0 %
// forward); the next largest backward distance at level 3 was 3.7 % (truck, forward 2.8 %).
constexpr double kLostPartPercent = 5.0;
constexpr double kLostPartRatio = 2.0;
constexpr double kRetryGrowth = 1.25;
constexpr int kBaseRetries = 2;

// The layout's exact-geodesic solver depends only on the original: it is built on the second core
// while the (sequential) decimation runs (bunny_hr: ~25 ms off the layout). get() waits for it.
class SolverPrefetch {
 public:
  SolverPrefetch(const TriangleMesh& original, bool wanted, int threads) {
    if (!wanted || threads < 2) return;
    thread_ = std::thread([this, &original] {
      try {
        solver_ = std::make_unique<GeodesicSolver>(original);
      } catch (const std::bad_alloc&) {
        solver_.reset();  // the layout then builds its own (and reports what fails)
      }
    });
  }
  ~SolverPrefetch() { join(); }
  SolverPrefetch(const SolverPrefetch&) = delete;
  SolverPrefetch& operator=(const SolverPrefetch&) = delete;
  void join() {
    if (thread_.joinable()) thread_.join();
  }
  GeodesicSolver* get() {
    join();
    return solver_.get();
  }

 private:
  std::thread thread_;
  std::unique_ptr<GeodesicSolver> solver_;
};

// What one build step needs besides the original mesh: the stage options as planned by
// run_pipeline, and where stage timings go.
struct BuildInput {
  const TriangleMesh& original;
  const PipelineOptions& options;
  DecimateOptions decimation;
  LayoutOptions layout;
  SolverPrefetch& solver;
  int threads = 1;
};

// §3 Mean-value parameterization of every patch (independent: all cores). A folded map would
// place grid points on the wrong part of the surface: refused, never a wrong mesh.
Result<std::vector<PatchParameterization>> parameterize_patches(const PatchLayout& layout, int threads,
                                                                PipelineContext& context,
                                                                BuiltLevels& built) {
  const std::size_t patch_count = layout.patches.size();
  std::vector<std::optional<PatchParameterization>> params(patch_count);
  std::vector<std::optional<Error>> errors(patch_count);
  const bool complete = parallel_for(
      patch_count, threads,
      [&](std::size_t i) {
        Result<PatchParameterization> p = parameterize_patch(layout.patches[i]);
        if (p)
          params[i] = std::move(p.value());
        else
          errors[i] = p.error();
      },
      1, context.cancel);
  if (!complete) return canceled_error();
  std::vector<PatchParameterization> out;
  out.reserve(patch_count);
  for (std::size_t i = 0; i < patch_count; ++i) {
    if (errors[i]) {
      Error e = *errors[i];
      e.message = "patch " + std::to_string(i) + ": " + e.message;
      if (e.kind == ErrorKind::invalid_input) e.kind = ErrorKind::cannot_process;
      return e;
    }
    built.inverted += params[i]->inverted_triangles;
    built.degenerate_uv += params[i]->degenerate_triangles;
    built.edges_split += params[i]->edges_split;
    built.faces_split += params[i]->faces_split;
    out.push_back(std::move(*params[i]));
  }
  if (built.inverted > 0) {
    return make_error(ErrorKind::cannot_process, "parameterization_inverted",
                      std::to_string(built.inverted) + " parameter triangles are inverted");
  }
  return out;
}

// §4-5 PDE patches (fit = pde): boundary-condition curves sampled through the inverse map.
Result<std::vector<PdePatch>> fit_pde_patches(const std::vector<PatchParameterization>& params,
                                              const PdePatchOptions& pde_options, int threads,
                                              PipelineContext& context, PdeReport& report) {
  const auto t0 = Clock::now();
  const std::size_t patch_count = params.size();
  std::vector<std::optional<PdePatchResult>> fits(patch_count);
  std::vector<std::optional<Error>> errors(patch_count);
  const bool complete = parallel_for(
      patch_count, threads,
      [&](std::size_t i) {
        const PatchParameterization& param = params[i];
        // The sampler is the inverse parameterization: on u = 1 it interpolates the side
        // vertices, which are the shared path's points at their arc fractions.
        auto sampler = [&param](const Vec2& p) { return param.locate(p).position; };
        Result<PdePatchResult> r = fit_pde_patch(sampler, pde_options);
        if (r)
          fits[i] = std::move(r.value());
        else
          errors[i] = r.error();
      },
      1, context.cancel);
  if (!complete) return canceled_error();
  std::vector<PdePatch> patches;
  patches.reserve(patch_count);
  double rms_sum = 0;
  std::size_t blended_nodes = 0, nodes = 0;
  report.modes = pde_options.modes;
  report.modes_used_min = pde_options.modes;
  report.a = pde_options.a;
  report.u1 = pde_options.u1;
  report.u2 = pde_options.u2;
  report.samples = pde_options.samples;
  report.guard_level = pde_options.guard_level;
  for (std::size_t i = 0; i < patch_count; ++i) {
    if (errors[i]) return *errors[i];
    const PdePatchResult& f = *fits[i];
    patches.push_back(f.patch);
    report.max_fit_residual_relative = std::max(report.max_fit_residual_relative, f.max_residual);
    report.max_curve_residual_relative = std::max(report.max_curve_residual_relative, f.curve_residual);
    rms_sum += f.rms_residual * f.rms_residual;
    report.modes_used_min = std::min(report.modes_used_min, f.modes_used);
    report.guard_blended_patches += f.patch.blended();
    report.guard_refused_faces += f.guard_refused_faces;
    blended_nodes += f.guard_blended_nodes;
    nodes += f.guard_nodes;
    report.guard_unresolved_faces += f.guard_unresolved_faces;
  }
  report.rms_fit_residual_relative =
      patch_count ? std::sqrt(rms_sum / static_cast<double>(patch_count)) : 0.0;
  report.guard_blended_node_fraction =
      nodes ? static_cast<double>(blended_nodes) / static_cast<double>(nodes) : 0.0;
  report.seconds = seconds_since(t0);
  return patches;
}

// One attempt at the levels: decimation to the base mesh, layout, parameterization, PDE patches
// and resampling (§1-§6), with the given decimation target.
Result<BuiltLevels> build_levels(const BuildInput& in, const DecimateOptions& decimation,
                                 PipelineContext& context, Progress& progress,
                                 std::vector<StageTiming>& stages) {
  BuiltLevels built;
  const int threads = in.threads;
  progress.report("decimate", 5);
  auto t0 = Clock::now();
  Result<DecimateResult> decimated = decimate(in.original, decimation);
  in.solver.join();
  if (!decimated) return decimated.error();
  built.decimated = std::move(decimated.value());
  const DecimateResult& d = built.decimated;
  const TriangleMesh& base = d.base_mesh;
  stages.push_back({"decimate", seconds_since(t0)});
  if (canceled(context)) return canceled_error();

  // §2 Patch layout: one path per base edge on the original surface, one patch per base face.
  progress.report("layout", 15);
  t0 = Clock::now();
  LayoutInput layout_input;
  layout_input.original = &in.original;
  layout_input.base_faces.reserve(base.faces.size());
  for (const Triangle& f : base.faces) {
    layout_input.base_faces.push_back(
        {d.base_to_original[f[0]], d.base_to_original[f[1]], d.base_to_original[f[2]]});
  }
  layout_input.collapsed_into = d.collapsed_into;
  layout_input.fixed_paths = d.feature_paths;
  layout_input.geodesic_solver = in.layout.use_geodesics ? in.solver.get() : nullptr;
  Result<PatchLayout> layout = build_layout(layout_input, in.layout);
  if (!layout) return layout.error();
  built.layout = std::move(layout.value());
  stages.push_back({"layout", seconds_since(t0)});
  if (canceled(context)) return canceled_error();

  progress.report("parameterize", 35);
  t0 = Clock::now();
  Result<std::vector<PatchParameterization>> params =
      parameterize_patches(built.layout, threads, context, built);
  if (!params) return params.error();
  built.params = std::move(params.value());
  stages.push_back({"parameterize", seconds_since(t0)});

  std::vector<PdePatch> pde;
  if (in.options.fit == Fit::pde) {
    progress.report("pde", 50);
    t0 = Clock::now();
    built.pde.emplace();
    Result<std::vector<PdePatch>> fitted =
        fit_pde_patches(built.params, in.options.pde, threads, context, *built.pde);
    if (!fitted) return fitted.error();
    pde = std::move(fitted.value());
    stages.push_back({"pde", seconds_since(t0)});
  }

  // §6 Subdivision-connectivity levels: one uniform mask per base face, evaluated at the finest
  // level only and subsampled for the coarser ones (so the levels nest bit-exactly).
  progress.report("resample", 60);
  t0 = Clock::now();
  // Base edge (a, b) in original ids (a < b) -> layout path.
  std::map<std::pair<VertexId, VertexId>, std::uint32_t> path_of_edge;
  for (std::uint32_t p = 0; p < built.layout.paths.size(); ++p) {
    path_of_edge[{built.layout.paths[p].base_a, built.layout.paths[p].base_b}] = p;
  }
  const TriangleMesh& cut_mesh = built.layout.cut_mesh;
  LevelEvaluator evaluator;
  evaluator.vertex = [&](VertexId b) { return base.positions[b]; };
  evaluator.edge = [&](VertexId a, VertexId b, double t) {
    VertexId oa = d.base_to_original[a], ob = d.base_to_original[b];
    const bool reversed = oa > ob;
    if (reversed) std::swap(oa, ob);
    const auto it = path_of_edge.find({oa, ob});
    if (it == path_of_edge.end()) throw std::runtime_error("base edge without a layout path");
    return point_on_path(cut_mesh, built.layout.paths[it->second], reversed ? 1.0 - t : t);
  };
  const std::vector<PatchParameterization>& param = built.params;
  evaluator.interior = [&](FaceId f, const std::array<double, 3>& bary) {
    const Vec2 p = parameter_triangle::from_barycentric(bary);
    if (in.options.fit == Fit::pde) {
      // The guarded PDE surface: blended toward the inverse map where the PDE would fold.
      return pde[f].position(p, [&](const Vec2& q) { return param[f].locate(q).position; });
    }
    return param[f].locate(p).position;
  };
  ResampleOptions resample_options;
  resample_options.levels = in.options.levels;
  resample_options.threads = threads;
  resample_options.cancel = context.cancel;
  Result<ResampleResult> levels =
      resample_levels(base.positions.size(), base.faces, evaluator, resample_options);
  if (!levels) return levels.error();
  built.levels = std::move(levels.value());
  built.relax_iterations = resample_options.relax_iterations;
  stages.push_back({"resample", seconds_since(t0)});
  if (in.options.fit == Fit::normal) {
    progress.report("normal_fit", 62);
    NormalFitOptions normal_options;
    normal_options.threads = threads;
    normal_options.cancel = context.cancel;
    Result<NormalFitResult> fitted = normal_fit_levels(built.levels.levels, in.original, normal_options);
    if (!fitted) return fitted.error();
    stages.push_back({"normal_fit", fitted->seconds});
    built.normal_fit = std::move(fitted->levels);
  }
  return built;
}

// The levels with the lost-part check: with the automatic base size, a protrusion (an ear, a
// handle's tip) can end up inside one patch, whose parameterization then shrinks it below every
// level's samples, so the finest level misses it by far (camelhead.glb, 109 base faces: 15.7 % of
// the diagonal at level 3, while the same mesh as OFF kept 130 faces and 1.8 %). Seen as a finest
// level whose original-to-level distance (backward) is both large and much larger than the
// level-to-original one. Then the levels are built again from a larger base, and the better
// attempt is kept. Checked before any level is handed out, so streaming sees only the kept one.
struct CheckedLevels {
  BuiltLevels built;
  std::vector<BaseRetry> retries;
  std::optional<LevelMetrics> finest_metrics;  // measured by the check, reused by finish_levels
  double metrics_seconds = 0;
};

Result<CheckedLevels> build_checked_levels(const BuildInput& in, const SurfaceDistance* reference,
                                           PipelineContext& context, Progress& progress,
                                           std::vector<StageTiming>& stages) {
  Result<BuiltLevels> first = build_levels(in, in.decimation, context, progress, stages);
  if (!first) return first.error();
  CheckedLevels out{std::move(first.value()), {}, std::nullopt, 0};
  if (!reference || in.options.base_faces != 0 || in.options.levels < 1) return out;

  // The finest level's normals are set here once (finish_levels keeps them).
  auto measure_finest = [&](BuiltLevels& b) {
    const auto tm = Clock::now();
    TriangleMesh& finest = b.levels.levels.back();
    finest.normals = compute_vertex_normals(finest);
    MetricsOptions metrics_options = pipeline_level_metrics_options(finest.face_count(), true, in.threads);
    metrics_options.candidate_vertices_on_reference = in.options.fit != Fit::pde;
    Result<LevelMetrics> r = reference->measure(finest, metrics_options);
    out.metrics_seconds += seconds_since(tm);
    return r;
  };
  Result<LevelMetrics> m = measure_finest(out.built);
  if (!m) return m.error();
  for (int attempt = 0; attempt < kBaseRetries; ++attempt) {
    const double backward = 100.0 * m->distance.backward_max / m->reference_diagonal;
    const double forward = 100.0 * m->distance.forward_max / m->reference_diagonal;
    if (!(backward > kLostPartPercent && backward > kLostPartRatio * forward)) break;
    if (canceled(context)) return canceled_error();
    const std::size_t faces = out.built.decimated.base_mesh.face_count();
    out.retries.push_back({faces, backward, forward});
    DecimateOptions larger = in.decimation;
    larger.target_faces = std::max(faces + 8, static_cast<std::size_t>(std::ceil(kRetryGrowth * faces)));
    Result<BuiltLevels> again = build_levels(in, larger, context, progress, stages);
    if (!again) break;  // a larger base that cannot be laid out: keep the first
    Result<LevelMetrics> m_again = measure_finest(*again);
    if (!m_again) return m_again.error();
    if (!(m_again->distance.backward_max < m->distance.backward_max)) break;
    out.built = std::move(again.value());
    m = std::move(m_again);
  }
  out.finest_metrics = std::move(*m);
  return out;
}

// Why the base stopped above its target (DecimationReport::target_missed), or "" when it did not.
std::string target_missed_reason(const DecimateResult& d, std::optional<int> genus, bool handles_removed) {
  if (d.stop_reason == "target_reached" || d.base_mesh.face_count() <= d.target_faces) return "";
  std::string why =
      "the base stopped at " + std::to_string(d.base_mesh.face_count()) + " faces, above its target of " +
      std::to_string(d.target_faces) +
      ": no collapse was left that keeps the topology and the shape bounds (refused over the run: " +
      std::to_string(d.refusals.quality) + " by the quality floor, " + std::to_string(d.refusals.normal) +
      " by the normal bounds, " + std::to_string(d.refusals.link) + " by the link condition)";
  const int g = genus.value_or(0);
  // Heawood's bound: a closed surface of genus g needs ceil((7 + sqrt(1 + 48 g)) / 2) vertices (4
  // for g = 0; 10 for g = 2, its one exception), so 2 V + 4 g - 4 triangles; a target below that
  // is out of reach whatever the decimation does.
  const int min_vertices = g == 0   ? 4
                           : g == 2 ? 10
                                    : static_cast<int>(std::ceil((7.0 + std::sqrt(1.0 + 48.0 * g)) / 2.0));
  const std::size_t min_faces = static_cast<std::size_t>(2 * min_vertices + 4 * g - 4);
  if (d.target_faces < min_faces) {
    why += "; a closed surface of genus " + std::to_string(g) + " has at least " + std::to_string(min_faces) +
           " triangles";
  }
  if (g > 0 && !handles_removed) {
    why += "; the surface has genus " + std::to_string(g) +
           ": if its handles are scan noise much smaller than a base face, they pin the faces around them "
           "(--remove-handles SIZE removes those shorter than SIZE % of the diagonal)";
  } else if (handles_removed) {
    why += "; the repaired surface has genus " + std::to_string(g) +
           ", so the shape bounds around small features (slivers, spikes, zero-area triangles) hold it";
  } else {
    why += "; thin parts, sharp features or boundaries hold the faces near them";
  }
  return why;
}

// What finish_levels() made: the files and every level's report entry.
struct FinishedLevels {
  std::vector<LevelArtifact> artifacts;
  std::vector<LevelReport> reports;
  double metrics_seconds = 0;
  double encode_seconds = 0;
};

void fill_distance(const LevelMetrics& m, const MetricsOptions& metrics_options, LevelArtifact& artifact,
                   LevelReport& report) {
  artifact.hausdorff_percent = m.distance.hausdorff_percent;
  artifact.rms_percent = m.distance.rms_percent;
  artifact.min_quality = m.quality.min_quality;
  artifact.mean_quality = m.quality.mean_quality;
  report.min_quality = m.quality.min_quality;
  report.mean_quality = m.quality.mean_quality;
  LevelDistanceReport& d = report.distance.emplace();
  d.hausdorff_percent = m.distance.hausdorff_percent;
  d.rms_percent = m.distance.rms_percent;
  d.forward_max_percent = 100.0 * m.distance.forward_max / m.reference_diagonal;
  d.backward_max_percent = 100.0 * m.distance.backward_max / m.reference_diagonal;
  d.samples_per_side = metrics_options.samples_per_side;
  d.degenerate_faces = m.quality.degenerate_faces;
  if (metrics_options.normals) {
    d.normal_deviation_mean_deg = m.normals.mean_degrees;
    d.normal_deviation_max_deg = m.normals.max_degrees;
    d.normal_deviation_faces = m.normals.faces_measured;
  }
}

// Encodes and measures every level and hands each to on_level_ready, coarse to fine. Encoding
// (Draco is single-threaded) runs on a thread of its own, level after level, while this thread
// measures them with the metrics' own threads: the two share nothing but the read-only level
// meshes, and a level is handed out once both are done with it.
Result<FinishedLevels> finish_levels(std::vector<TriangleMesh>& levels, const BakedLevels* baked,
                                     const PipelineOptions& options, const SurfaceDistance* reference,
                                     const std::vector<std::optional<LevelMetrics>>& measured,
                                     const std::vector<std::size_t>& stream_end, int threads,
                                     PipelineContext& context, Progress& progress) {
  const int count = static_cast<int>(levels.size());
  const int finest = count - 1;
  FinishedLevels out;
  out.artifacts.resize(count);
  out.reports.resize(count);
  for (int k = 0; k < count; ++k) {
    // The finest level's normals were set by the lost-part check when it ran.
    if (levels[k].normals.size() != levels[k].positions.size())
      levels[k].normals = compute_vertex_normals(levels[k]);
    LevelArtifact& a = out.artifacts[k];
    a.level = k;
    a.file = level_file_name(k, options.output.format);
    a.vertices = levels[k].vertex_count();
    a.faces = levels[k].face_count();
    if (static_cast<std::size_t>(k) < stream_end.size()) a.stream_end = stream_end[k];
    LevelReport& r = out.reports[k];
    r.level = k;
    r.vertices = a.vertices;
    r.faces = a.faces;
  }

  // The encoder thread publishes how many levels it has encoded; errors stop both sides.
  std::mutex mutex;
  std::condition_variable encoded_cv;
  int encoded = 0;
  bool encoder_done = false;
  std::optional<Error> encode_error;
  std::atomic<bool> stop{false};
  std::thread encoder([&] {
    const auto te = Clock::now();
    for (int k = 0; k < count && !stop.load(); ++k) {
      if (canceled(context)) break;
      auto encode = [&]() -> Result<std::vector<std::uint8_t>> {
        if (!baked) return encode_level(levels[k], k, options.output);
        // The level split at chart seams; metrics and topology use the level itself.
        const TexturedLevel& t = baked->levels[k];
        LevelAppearance appearance;
        appearance.uv = &t.uv;
        appearance.tangents = &t.tangents;
        appearance.material = &baked->materials[k];
        appearance.image_files = baked->image_files;
        return encode_level(t.mesh, k, appearance, options.output);
      };
      Result<std::vector<std::uint8_t>> bytes = encode();
      std::lock_guard lock(mutex);
      if (!bytes) {
        encode_error = bytes.error();
        encoded_cv.notify_all();
        break;
      }
      out.artifacts[k].bytes = std::move(bytes.value());
      out.reports[k].bytes = out.artifacts[k].bytes.size();
      encoded = k + 1;
      encoded_cv.notify_all();
    }
    std::lock_guard lock(mutex);
    out.encode_seconds = seconds_since(te);
    encoder_done = true;  // also wakes a waiter after a cancel
    encoded_cv.notify_all();
  });
  // Joined on every way out, including an exception from the metrics below.
  struct JoinOnExit {
    std::thread& thread;
    std::atomic<bool>& stop;
    ~JoinOnExit() {
      stop.store(true);
      if (thread.joinable()) thread.join();
    }
  } join_encoder{encoder, stop};

  for (int k = 0; k < count; ++k) {
    if (canceled(context)) return canceled_error();
    progress.report("level_" + std::to_string(k), 70 + 30.0 * k / count);
    const TriangleMesh& level_mesh = levels[k];
    LevelArtifact& artifact = out.artifacts[k];
    LevelReport& report = out.reports[k];
    if (reference) {
      const auto tm = Clock::now();
      // Fewer samples than a stand-alone measurement: the local search of the maxima keeps the
      // Hausdorff figure within 0.05 % of a 1M-sample estimate and the RMS within ~1 % (see
      // pipeline_level_metrics_options and bench_metrics).
      MetricsOptions metrics_options =
          pipeline_level_metrics_options(level_mesh.face_count(), k == finest, threads);
      // The surface and normal fits put every level point on the original (core/metrics.h).
      metrics_options.candidate_vertices_on_reference = options.fit != Fit::pde;
      Result<LevelMetrics> m = k < static_cast<int>(measured.size()) && measured[k]
                                   ? Result<LevelMetrics>(*measured[k])
                                   : reference->measure(level_mesh, metrics_options);
      out.metrics_seconds += seconds_since(tm);
      if (!m) return m.error();
      fill_distance(*m, metrics_options, artifact, report);
    } else {
      const QualityFigures q = triangle_quality_figures(level_mesh, 0.0);
      artifact.min_quality = report.min_quality = q.min_quality;
      artifact.mean_quality = report.mean_quality = q.mean_quality;
    }
    const MeshTopology topo = analyze_topology(level_mesh);
    report.components = topo.components;
    report.boundary_loops = topo.boundary_loops;
    report.genus = topo.genus;
    report.non_manifold_edges = topo.non_manifold_edges;
    report.non_manifold_vertices = topo.non_manifold_vertices;
    {
      std::unique_lock lock(mutex);
      encoded_cv.wait(lock, [&] { return encoded > k || encode_error || encoder_done; });
      if (encode_error) return *encode_error;
      if (encoded <= k) return canceled_error();
    }
    if (context.on_level_ready) context.on_level_ready(artifact);
  }
  return out;
}

}  // namespace

Result<PipelineResult> run_pipeline(const TriangleMesh& raw_mesh, const PipelineOptions& options,
                                    PipelineContext& context) {
  return run_pipeline(PipelineInput{&raw_mesh, nullptr}, options, context);
}

Result<PipelineResult> run_pipeline(const PipelineInput& input, const PipelineOptions& options,
                                    PipelineContext& context) {
  const auto t_start = Clock::now();
  if (!input.mesh) return make_error(ErrorKind::invalid_input, "empty_input", "no mesh given");
  const TriangleMesh& raw_mesh = *input.mesh;
  if (Status s = validate(options); !s) return s.error();
  Progress progress(context);
  PipelineResult result;
  PipelineReport& report = result.report;
  const int threads = resolve_thread_count(options.threads);

  // §0 Clean: weld, drop degenerate/duplicate faces, orient, repair non-manifold elements.
  progress.report("clean", 0);
  auto t0 = Clock::now();
  Result<CleanResult> cleaned = clean_mesh(raw_mesh);
  if (!cleaned) return cleaned.error();
  report.stages.push_back({"clean", seconds_since(t0)});
  if (canceled(context)) return canceled_error();

  // Topological noise (opt-in): the stages from decimation on run on the repaired surface; the
  // metrics still measure the levels against the cleaned input.
  std::optional<HandleResult> handles;
  if (options.remove_handles_percent > 0) {
    progress.report("handles", 2);
    t0 = Clock::now();
    HandleOptions handle_options;
    handle_options.size_percent = options.remove_handles_percent;
    handle_options.threads = threads;
    Result<HandleResult> h = remove_handles(cleaned->mesh, handle_options, &cleaned->topology);
    if (!h) return h.error();
    handles = std::move(h.value());
    report.stages.push_back({"handles", seconds_since(t0)});
    HandlesReport& hr = report.handles.emplace();
    hr.size_percent = options.remove_handles_percent;
    hr.genus_before = handles->genus_before;
    hr.genus_after = handles->genus_after;
    hr.removed = handles->handles_removed;
    hr.cuts = handles->cuts;
    hr.band_cuts = handles->band_cuts;
    hr.enclosed_cuts = handles->enclosed_cuts;
    hr.refused_separating = handles->refused_separating;
    hr.refused_boundary = handles->refused_boundary;
    hr.seeds = handles->seeds;
    hr.passes = handles->passes;
    hr.faces_removed = handles->faces_removed;
    hr.faces_added = handles->faces_added;
    hr.vertices_added = handles->vertices_added;
    hr.seconds = handles->seconds;
    if (canceled(context)) return canceled_error();
  }
  const TriangleMesh& original = handles ? handles->mesh : cleaned->mesh;

  // The stages' options as this run uses them.
  DecimateOptions decimation = options.decimation;
  decimation.target_faces = static_cast<std::size_t>(options.base_faces);
  if (decimation.threads == 0) decimation.threads = threads;
  decimation.feature_angle_deg = options.feature_angle_deg;
  LayoutOptions layout = options.layout;
  if (layout.threads == 0) layout.threads = threads;
  const bool geodesics_skipped_for_size = layout.use_geodesics && options.geodesic_face_limit > 0 &&
                                          original.faces.size() > options.geodesic_face_limit;
  if (geodesics_skipped_for_size) layout.use_geodesics = false;
  if (options.improve_base && layout.use_geodesics) {
    decimation.flip_between_levels = true;
    decimation.move_within_trees = true;
  }

  // Build: the levels, checked for a lost part.
  SolverPrefetch solver(original, layout.use_geodesics, threads);
  std::optional<SurfaceDistance> reference;
  double metrics_seconds = 0;
  if (options.compute_metrics) {
    const auto tm = Clock::now();
    reference.emplace(cleaned->mesh);
    metrics_seconds += seconds_since(tm);
  }
  BuildInput build_input{original, options, decimation, layout, solver, threads};
  Result<CheckedLevels> checked =
      build_checked_levels(build_input, reference ? &*reference : nullptr, context, progress, report.stages);
  // A base from the improving options can send the layout's paths squeezing between each other
  // until it gives up (layout_too_complex). Another base then usually lays out, which one is not
  // predictable: 2CylinderEngine.glb on the base with neither option (0.5M layout points, 12 s,
  // level-2 Hausdorff distance 2.3 %; with both: 3.0M points, 266 s, 3.7 %) or the tree moves
  // alone (3.0 %), its Draco version only on the latter. So the level flips go first, then the
  // moves; the report's options.improve_base says the improved base was not kept.
  for (const bool moves : {true, false}) {
    if (checked || checked.error().code != "layout_too_complex") break;
    if (moves && !decimation.move_within_trees) continue;
    if (!decimation.flip_between_levels && decimation.move_within_trees == moves) continue;  // just tried
    decimation.flip_between_levels = false;
    decimation.move_within_trees = moves;
    build_input.decimation = decimation;
    checked = build_checked_levels(build_input, reference ? &*reference : nullptr, context, progress,
                                   report.stages);
  }
  if (!checked) return checked.error();
  metrics_seconds += checked->metrics_seconds;
  BuiltLevels& built = checked->built;

  // Levels measured before finish (the lost-part check's finest, the tolerance's), reused there.
  std::vector<std::optional<LevelMetrics>> measured(built.levels.levels.size());
  if (checked->finest_metrics) measured.back() = std::move(checked->finest_metrics);
  // Error-driven levels: measured coarse to fine until one is within the tolerance; the finer
  // ones are dropped before anything is baked or handed out.
  if (options.tolerance_percent > 0 && reference) {
    progress.report("tolerance", 62);
    const auto tm = Clock::now();
    ToleranceReport& tr = report.tolerance.emplace();
    tr.percent = options.tolerance_percent;
    std::vector<TriangleMesh>& levels = built.levels.levels;
    for (std::size_t k = 0; k < levels.size(); ++k) {
      if (canceled(context)) return canceled_error();
      if (!measured[k]) {
        const bool finest = k + 1 == levels.size();
        levels[k].normals = compute_vertex_normals(levels[k]);
        MetricsOptions mo = pipeline_level_metrics_options(levels[k].face_count(), finest, threads);
        mo.candidate_vertices_on_reference = options.fit != Fit::pde;
        Result<LevelMetrics> m = reference->measure(levels[k], mo);
        if (!m) return m.error();
        measured[k] = std::move(m.value());
      }
      if (measured[k]->distance.hausdorff_percent <= tr.percent) {
        tr.met_at_level = static_cast<int>(k);
        break;
      }
    }
    if (tr.met_at_level && static_cast<std::size_t>(*tr.met_at_level) + 1 < levels.size()) {
      levels.resize(*tr.met_at_level + 1);
      measured.resize(levels.size());
      measured.back().reset();  // measured as a coarse level: the finest's figures (normals) differ
    }
    tr.finest_level = static_cast<int>(levels.size()) - 1;
    metrics_seconds += seconds_since(tm);
  }

  // Bake: the input's materials, textures and colours onto one atlas every level shares.
  std::optional<BakedLevels> baked;
  BakeReport& bake_report = report.bake;
  bake_report.reason = bake_skip_reason(input.appearance, options);
  if (input.appearance) {
    const Appearance& app = *input.appearance;
    bake_report.input_materials = app.materials.size();
    bake_report.input_images = app.images.size();
    bake_report.input_uv = !app.attributes.uv0.empty();
    bake_report.input_colors = !app.attributes.color0.empty();
    bake_report.input_normals = !app.attributes.normals.empty();
    bake_report.input_tangents = !app.attributes.tangents.empty();
    bake_report.warnings = app.warnings;
  }
  if (bake_report.reason.empty()) {
    progress.report("bake", 65);
    t0 = Clock::now();
    // The repaired surface's faces carry the raw corners of the input face they are (a fill face:
    // of an input face on its hole's rim).
    const CleanResult* bake_source = &*cleaned;
    CleanResult repaired;
    if (handles && handles->cuts > 0) {
      repaired.mesh = handles->mesh;
      repaired.raw_corners.reserve(handles->face_origin.size());
      repaired.raw_face.reserve(handles->face_origin.size());
      for (const FaceId f : handles->face_origin) {
        repaired.raw_corners.push_back(cleaned->raw_corners[f]);
        repaired.raw_face.push_back(cleaned->raw_face[f]);
      }
      bake_source = &repaired;
    }
    Result<std::optional<BakedLevels>> b =
        bake_levels(raw_mesh, *input.appearance, *bake_source, built, options, threads, context, bake_report);
    if (!b) return b.error();
    bake_report.seconds = seconds_since(t0);
    report.stages.push_back({"bake", bake_report.seconds});
    if (*b) {
      bake_report.baked = true;
      bake_report.reason = "baked";
      baked = std::move(**b);
      result.textures = baked->files;
      if (context.on_textures_ready) context.on_textures_ready(result.textures);
    } else {
      // The geometry is fine: the levels go out untextured, and the report says why.
      bake_report.reason = "atlas_too_small";
      bake_report.warnings.push_back("the base mesh has " +
                                     std::to_string(built.decimated.base_mesh.face_count()) +
                                     " faces, more charts than a " + std::to_string(kMaxTextureSize) +
                                     " atlas holds: levels are untextured [atlas_too_small]");
    }
  }

  // The progressive stream of the levels as they will be handed out (issue 21), before any is:
  // each level's artifact says where in it that level is complete.
  {
    t0 = Clock::now();
    Result<EncodedStream> stream = encode_stream(built.levels.levels);
    if (!stream) return stream.error();
    StreamReport& sr = report.stream.emplace();
    sr.file = kStreamFileName;
    sr.bytes = stream->bytes.size();
    sr.position_bits = stream->position_bits;
    sr.tangent_shift = StreamOptions{}.tangent_shift;
    sr.step_percent = 100.0 * std::ldexp(1.0, -sr.position_bits);
    sr.level_end = stream->level_end;
    sr.seconds = seconds_since(t0);
    report.stages.push_back({"stream", sr.seconds});
    result.stream.file = kStreamFileName;
    result.stream.bytes = std::move(stream->bytes);
  }

  // Finish: every level encoded and measured, handed out coarse to fine.
  Result<FinishedLevels> finished = finish_levels(built.levels.levels, baked ? &*baked : nullptr, options,
                                                  reference ? &*reference : nullptr, measured,
                                                  report.stream->level_end, threads, context, progress);
  if (!finished) return finished.error();
  report.stages.push_back({"metrics", metrics_seconds + finished->metrics_seconds});
  report.stages.push_back({"encode", finished->encode_seconds});
  result.levels = std::move(finished->artifacts);

  // Report.
  report.input_json = mesh_info_json(*cleaned);
  report.options = {options.levels,
                    options.base_faces,
                    to_string(options.fit),
                    to_string(options.output.format),
                    to_string(options.output.glb.compression),
                    to_string(options.appearance.textures),
                    options.appearance.texture_size,
                    options.tolerance_percent,
                    threads,
                    decimation.flip_between_levels && decimation.move_within_trees};
  const DecimateResult& d = built.decimated;
  DecimationReport& dr = report.decimation;
  dr.base_vertices = d.base_mesh.vertex_count();
  dr.base_faces = d.base_mesh.face_count();
  dr.target_faces = d.target_faces;
  dr.components = d.components;
  dr.quadric_weight = decimation.quadric_weight;
  dr.quadric_level_share = decimation.quadric_weight > 0 ? decimation.quadric_level_share : 0;
  dr.collapses = d.collapses;
  dr.freezing_levels = d.freezing_levels;
  dr.collapses_per_level = d.collapses_per_level;
  dr.stop_reason = d.stop_reason;
  dr.level_flips = d.level_flips;
  dr.base_flips = d.quality_flips;
  dr.tree_moves = d.tree_moves;
  dr.halves = d.halves;
  dr.seam_vertices = d.seam_vertices;
  dr.boundary_corners = d.boundary_corners;
  dr.features = d.features;
  dr.seam_pass_faces = d.seam_pass_faces;
  dr.retries = checked->retries;
  dr.refusals = d.refusals;
  dr.target_missed =
      target_missed_reason(d, handles ? handles->genus_after : cleaned->topology.genus, handles.has_value());
  dr.seconds = d.seconds;
  report.layout = {built.layout.stats, built.inverted,    built.degenerate_uv,
                   built.edges_split,  built.faces_split, geodesics_skipped_for_size};
  report.pde = built.pde;
  report.resample = {built.relax_iterations, built.levels.relax_moves, built.levels.relax_refused,
                     built.levels.evaluations};
  report.levels = std::move(finished->reports);
  for (const NormalFitLevel& l : built.normal_fit)
    report.normal_fit.push_back({l.level, l.new_vertices, l.on_line, l.missed, l.folded});
  if (report.tolerance && !report.levels.empty() && report.levels.back().distance) {
    report.tolerance->finest_hausdorff_percent = report.levels.back().distance->hausdorff_percent;
  }
  report.seconds = seconds_since(t_start);
  progress.report("done", 100);
  return result;
}

}  // namespace pdemesh
