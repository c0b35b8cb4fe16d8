// run_pipeline: the stages of PIPELINE.md chained in one function that reads top to bottom.
// Every stage is a sibling (core/<stage>.h) taking and returning plain data; only this file knows
// their order and how the data of one becomes the input of the next.
#include "core/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <new>
#include <stdexcept>
#include <thread>
#include <utility>

#include "core/clean.h"
#include "core/decimate.h"
#include "core/geodesic.h"
#include "core/layout.h"
#include "core/metrics.h"
#include "core/parallel.h"
#include "core/parameter_triangle.h"
#include "core/parameterize.h"
#include "core/pde_patch.h"
#include "core/resample.h"

namespace pdemesh {

const char* to_string(Fit fit) { return fit == Fit::pde ? "pde" : "surface"; }

namespace {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr int kMaxLevels = 8;  // level 8 of 2,000 base faces is 131M faces: beyond any real use

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Appends a stage's entry to the report's `stages`: its name and the seconds since t0.
void stage_done(json& stages, const char* name, Clock::time_point t0) {
  stages.push_back({{"name", name}, {"seconds", seconds_since(t0)}});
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

bool canceled(const PipelineContext& context) {
  return context.cancel && context.cancel->load(std::memory_order_relaxed);
}

Error canceled_error() {
  return make_error(ErrorKind::canceled, "canceled", "the run was canceled");
}

Status validate(const PipelineOptions& options) {
  if (options.levels < 0 || options.levels > kMaxLevels) {
    return make_error(ErrorKind::invalid_option, "invalid_levels",
                      "levels must be between 0 and " + std::to_string(kMaxLevels));
  }
  if (options.base_faces < 0 || (options.base_faces > 0 && options.base_faces < 4)) {
    return make_error(ErrorKind::invalid_option, "invalid_base_faces",
                      "base_faces must be 0 (automatic) or at least 4");
  }
  if (options.threads < 0) {
    return make_error(ErrorKind::invalid_option, "invalid_threads", "threads must be >= 0");
  }
  // Checked here, not only when the first level is encoded after the whole run.
  if (options.output.position_quantization_bits < 1 || options.output.position_quantization_bits > 30) {
    return make_error(ErrorKind::invalid_option, "invalid_quantization",
                      "position quantization bits must be between 1 and 30");
  }
  return Status::success();
}

json genus_json(const MeshTopology& t) { return t.genus ? json(*t.genus) : json(nullptr); }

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
  return cut_mesh.positions[path.vertices[lo]] * (1.0 - s) +
         cut_mesh.positions[path.vertices[hi]] * s;
}

// Lost-part check (run_pipeline): a finest level whose backward distance exceeds this percentage
// of the diagonal and this multiple of the forward one is built again from a base this much
// larger (at least 8 faces more), at most kBaseRetries times. In the sweep of every reference,
// converted and dirty model only camelhead.glb met it (15.7 % backward vs 2.0 % forward); the
// next largest backward distance at level 3 was 3.7 % (truck, forward 2.8 %).
constexpr double kLostPartPercent = 5.0;
constexpr double kLostPartRatio = 2.0;
constexpr double kRetryGrowth = 1.25;
constexpr int kBaseRetries = 2;

// What build_levels() made: the base mesh and its levels, with what the report needs.
struct LevelsBuild {
  DecimateResult decimated;
  PatchLayout layout;
  json pde_report = nullptr;
  ResampleResult levels;
  std::size_t inverted = 0, degenerate_uv = 0, edges_split = 0, faces_split = 0;
  int relax_iterations = 0;
};

// One attempt at the levels: decimation to the base mesh, layout, parameterization, PDE patches
// and resampling (§1-§6), with the given decimation target. `solver_builder` (building
// `geodesic_solver` on the second core during the decimation) is joined after the decimation.
Result<LevelsBuild> build_levels(const TriangleMesh& original, const PipelineOptions& options,
                                 const DecimateOptions& decimate_options, const LayoutOptions& layout_options,
                                 std::thread& solver_builder, const std::unique_ptr<GeodesicSolver>& geodesic_solver, int threads,
                                 PipelineContext& context, Progress& progress, json& stages) {
  progress.report("decimate", 5);
  auto t0 = Clock::now();
  Result<DecimateResult> decimated = decimate(original, decimate_options);
  if (solver_builder.joinable()) solver_builder.join();
  if (!decimated) return decimated.error();
  const TriangleMesh& base = decimated->base_mesh;
  stage_done(stages, "decimate", t0);
  if (canceled(context)) return canceled_error();

  // §2 Patch layout: one path per base edge on the original surface, one patch per base face.
  progress.report("layout", 15);
  t0 = Clock::now();
  LayoutInput layout_input;
  layout_input.original = &original;
  layout_input.base_faces.reserve(base.faces.size());
  for (const Triangle& f : base.faces) {
    layout_input.base_faces.push_back({decimated->base_to_original[f[0]],
                                       decimated->base_to_original[f[1]],
                                       decimated->base_to_original[f[2]]});
  }
  layout_input.collapsed_into = decimated->collapsed_into;
  layout_input.geodesic_solver = geodesic_solver.get();
  Result<PatchLayout> layout = build_layout(layout_input, layout_options);
  if (!layout) return layout.error();
  stage_done(stages, "layout", t0);
  if (canceled(context)) return canceled_error();

  // §3 Mean-value parameterization of every patch (independent: both cores).
  progress.report("parameterize", 35);
  t0 = Clock::now();
  const std::size_t patch_count = layout->patches.size();
  std::vector<std::optional<PatchParameterization>> params(patch_count);
  std::vector<std::optional<Error>> param_errors(patch_count);
  const bool params_complete = parallel_for(
      patch_count, threads,
      [&](std::size_t i) {
        Result<PatchParameterization> p = parameterize_patch(layout->patches[i]);
        if (p) params[i] = std::move(p.value());
        else param_errors[i] = p.error();
      },
      1, context.cancel);
  if (!params_complete) return canceled_error();
  std::size_t inverted = 0, degenerate_uv = 0, edges_split = 0, faces_split = 0;
  for (std::size_t i = 0; i < patch_count; ++i) {
    if (param_errors[i]) {
      Error e = *param_errors[i];
      e.message = "patch " + std::to_string(i) + ": " + e.message;
      if (e.kind == ErrorKind::invalid_input) e.kind = ErrorKind::cannot_process;
      return e;
    }
    inverted += params[i]->inverted_triangles;
    degenerate_uv += params[i]->degenerate_triangles;
    edges_split += params[i]->edges_split;
    faces_split += params[i]->faces_split;
  }
  stage_done(stages, "parameterize", t0);
  if (inverted > 0) {
    // A folded map would place grid points on the wrong part of the surface: refuse, never a
    // wrong mesh.
    return make_error(ErrorKind::cannot_process, "parameterization_inverted",
                      std::to_string(inverted) + " parameter triangles are inverted");
  }

  // §4-5 PDE patches (fit = pde): boundary-condition curves sampled through the inverse map.
  std::vector<std::optional<PdePatch>> pde(patch_count);
  json pde_report = nullptr;
  if (options.fit == Fit::pde) {
    progress.report("pde", 50);
    t0 = Clock::now();
    std::vector<std::optional<PdePatchResult>> fits(patch_count);
    std::vector<std::optional<Error>> fit_errors(patch_count);
    const PdePatchOptions& pde_options = options.pde;
    const bool fits_complete = parallel_for(
        patch_count, threads,
        [&](std::size_t i) {
          const PatchParameterization& param = *params[i];
          // The sampler is the inverse parameterization: on u = 1 it interpolates the side
          // vertices, which are the shared path's points at their arc fractions.
          auto sampler = [&param](const Vec2& p) { return param.locate(p).position; };
          Result<PdePatchResult> r = fit_pde_patch(sampler, pde_options);
          if (r) fits[i] = std::move(r.value());
          else fit_errors[i] = r.error();
        },
        1, context.cancel);
    if (!fits_complete) return canceled_error();
    double max_residual = 0, rms_sum = 0, curve_residual = 0;
    // Fold guard (PdePatchOptions::guard_level): where the PDE was blended toward the surface.
    std::size_t guard_blended_patches = 0, guard_refused_faces = 0, guard_blended_nodes = 0,
                guard_nodes = 0, guard_unresolved_faces = 0;
    int modes_used_min = pde_options.modes;
    for (std::size_t i = 0; i < patch_count; ++i) {
      if (fit_errors[i]) return *fit_errors[i];
      pde[i] = fits[i]->patch;
      max_residual = std::max(max_residual, fits[i]->max_residual);
      curve_residual = std::max(curve_residual, fits[i]->curve_residual);
      rms_sum += fits[i]->rms_residual * fits[i]->rms_residual;
      modes_used_min = std::min(modes_used_min, fits[i]->modes_used);
      guard_blended_patches += fits[i]->patch.blended();
      guard_refused_faces += fits[i]->guard_refused_faces;
      guard_blended_nodes += fits[i]->guard_blended_nodes;
      guard_nodes += fits[i]->guard_nodes;
      guard_unresolved_faces += fits[i]->guard_unresolved_faces;
    }
    pde_report = {{"modes", pde_options.modes},
                  {"modes_used_min", modes_used_min},
                  {"a", pde_options.a},
                  {"u1", pde_options.u1},
                  {"u2", pde_options.u2},
                  {"samples", pde_options.samples},
                  {"max_fit_residual_relative", max_residual},
                  {"rms_fit_residual_relative",
                   patch_count ? std::sqrt(rms_sum / static_cast<double>(patch_count)) : 0.0},
                  {"max_curve_residual_relative", curve_residual},
                  {"guard_level", pde_options.guard_level},
                  {"guard_blended_patches", guard_blended_patches},
                  {"guard_refused_faces", guard_refused_faces},
                  {"guard_blended_node_fraction",
                   guard_nodes ? static_cast<double>(guard_blended_nodes) / static_cast<double>(guard_nodes) : 0.0},
                  {"guard_unresolved_faces", guard_unresolved_faces},
                  {"seconds", seconds_since(t0)}};
    stage_done(stages, "pde", t0);
  }

  // §6 Subdivision-connectivity levels: one uniform mask per base face, evaluated at the finest
  // level only and subsampled for the coarser ones (so the levels nest bit-exactly).
  progress.report("resample", 60);
  t0 = Clock::now();
  // Base edge (a, b) in base ids -> layout path (original ids, base_a < base_b).
  std::map<std::pair<VertexId, VertexId>, std::uint32_t> path_of_edge;
  for (std::uint32_t p = 0; p < layout->paths.size(); ++p) {
    path_of_edge[{layout->paths[p].base_a, layout->paths[p].base_b}] = p;
  }
  const TriangleMesh& cut_mesh = layout->cut_mesh;
  LevelEvaluator evaluator;
  evaluator.vertex = [&](VertexId b) { return base.positions[b]; };
  evaluator.edge = [&](VertexId a, VertexId b, double t) {
    VertexId oa = decimated->base_to_original[a], ob = decimated->base_to_original[b];
    bool reversed = false;
    if (oa > ob) {
      std::swap(oa, ob);
      reversed = true;
    }
    const auto it = path_of_edge.find({oa, ob});
    if (it == path_of_edge.end()) {
      throw std::runtime_error("base edge without a layout path");
    }
    return point_on_path(cut_mesh, layout->paths[it->second], reversed ? 1.0 - t : t);
  };
  evaluator.interior = [&](FaceId f, const std::array<double, 3>& bary) {
    const Vec2 p = parameter_triangle::from_barycentric(bary);
    if (options.fit == Fit::pde) {
      // The guarded PDE surface: blended toward the inverse map where the PDE would fold.
      return pde[f]->position(p, [&](const Vec2& q) { return params[f]->locate(q).position; });
    }
    return params[f]->locate(p).position;
  };
  ResampleOptions resample_options;
  resample_options.levels = options.levels;
  resample_options.threads = threads;
  resample_options.cancel = context.cancel;
  Result<ResampleResult> levels =
      resample_levels(base.positions.size(), base.faces, evaluator, resample_options);
  if (!levels) return levels.error();
  stage_done(stages, "resample", t0);

  LevelsBuild built{std::move(decimated.value()), std::move(layout.value()), std::move(pde_report),
                    std::move(levels.value()), inverted, degenerate_uv, edges_split, faces_split,
                    resample_options.relax_iterations};
  return built;
}

}  // namespace

Result<PipelineResult> run_pipeline(const TriangleMesh& raw_mesh, const PipelineOptions& options,
                                    PipelineContext& context) {
  const auto t_start = Clock::now();
  if (Status s = validate(options); !s) return s.error();
  Progress progress(context);
  json stages = json::array();
  const int threads = resolve_thread_count(options.threads);

  // §0 Clean: weld, drop degenerate/duplicate faces, orient, repair non-manifold elements.
  progress.report("clean", 0);
  auto t0 = Clock::now();
  Result<CleanResult> cleaned = clean_mesh(raw_mesh);
  if (!cleaned) return cleaned.error();
  const TriangleMesh& original = cleaned->mesh;
  stage_done(stages, "clean", t0);
  if (canceled(context)) return canceled_error();

  // §1 Base mesh by decimation.
  DecimateOptions decimate_options = options.decimation;
  decimate_options.target_faces = static_cast<std::size_t>(options.base_faces);
  if (decimate_options.threads == 0) decimate_options.threads = threads;
  LayoutOptions layout_options = options.layout;
  if (layout_options.threads == 0) layout_options.threads = threads;
  const bool geodesics_skipped_for_size = layout_options.use_geodesics &&
                                          options.geodesic_face_limit > 0 &&
                                          original.faces.size() > options.geodesic_face_limit;
  if (geodesics_skipped_for_size) layout_options.use_geodesics = false;
  if (options.improve_base && layout_options.use_geodesics) {
    decimate_options.flip_between_levels = true;
    decimate_options.move_within_trees = true;
  }
  // The layout's exact-geodesic solver depends only on the original: it is built on the second
  // core while the (sequential) decimation runs (bunny_hr: ~25 ms off the layout).
  std::unique_ptr<GeodesicSolver> geodesic_solver;
  std::thread solver_builder;
  if (layout_options.use_geodesics && threads > 1)
    solver_builder = std::thread([&] {
      try {
        geodesic_solver = std::make_unique<GeodesicSolver>(original);
      } catch (const std::bad_alloc&) {
        geodesic_solver.reset();  // the layout then builds its own (and reports what fails)
      }
    });
  Result<LevelsBuild> built = build_levels(original, options, decimate_options, layout_options, solver_builder,
                                           geodesic_solver, threads, context, progress, stages);
  // A base from the improving options can send the layout's paths squeezing between each other
  // until it gives up (layout_too_complex). Another base then usually lays out, which one is not
  // predictable: 2CylinderEngine.glb on the base with neither option (0.5M layout points, 12 s,
  // level-2 Hausdorff distance 2.3 %; with both: 3.0M points, 266 s, 3.7 %) or the tree moves
  // alone (3.0 %), its Draco version only on the latter. So the level flips go first, then the
  // moves; the report's options.improve_base says the improved base was not kept.
  for (const bool moves : {true, false}) {
    if (built || built.error().code != "layout_too_complex") break;
    if (moves && !decimate_options.move_within_trees) continue;
    if (!decimate_options.flip_between_levels && decimate_options.move_within_trees == moves) continue;  // just tried
    decimate_options.flip_between_levels = false;
    decimate_options.move_within_trees = moves;
    built = build_levels(original, options, decimate_options, layout_options, solver_builder, geodesic_solver,
                         threads, context, progress, stages);
  }
  if (!built) return built.error();

  std::optional<SurfaceDistance> reference;
  double metrics_seconds = 0, encode_seconds = 0;
  if (options.compute_metrics) {
    const auto tm = Clock::now();
    reference.emplace(original);
    metrics_seconds += seconds_since(tm);
  }
  // A base that lost a part of the surface: with the automatic base size, a protrusion (an ear, a
  // handle's tip) can end up inside one patch, whose parameterization then shrinks it below every
  // level's samples, so the finest level misses it by far (camelhead.glb, 109 base faces: 15.7 %
  // of the diagonal at level 3, while the same mesh as OFF kept 130 faces and 1.8 %). Seen as a
  // finest level whose original-to-level distance (backward) is both large and much larger than
  // the level-to-original one. Then the levels are built again from a larger base, and the
  // better attempt is kept. Checked before any level is handed out, so streaming sees only the
  // kept one; the finest level's figures are measured once and reused below.
  json base_retries = json::array();
  std::optional<LevelMetrics> finest_metrics;
  if (reference && options.base_faces == 0 && options.levels >= 1) {
    // The finest level's normals are set here once (the level loop below keeps them).
    auto measure_finest = [&](LevelsBuild& b) {
      const auto tm = Clock::now();
      TriangleMesh& finest = b.levels.levels.back();
      finest.normals = compute_vertex_normals(finest);
      Result<LevelMetrics> r =
          reference->measure(finest, pipeline_level_metrics_options(finest.face_count(), true, threads));
      metrics_seconds += seconds_since(tm);
      return r;
    };
    Result<LevelMetrics> m = measure_finest(*built);
    if (!m) return m.error();
    for (int attempt = 0; attempt < kBaseRetries; ++attempt) {
      const double backward = 100.0 * m->distance.backward_max / m->reference_diagonal;
      const double forward = 100.0 * m->distance.forward_max / m->reference_diagonal;
      if (!(backward > kLostPartPercent && backward > kLostPartRatio * forward)) break;
      if (canceled(context)) return canceled_error();
      const std::size_t faces = built->decimated.base_mesh.face_count();
      base_retries.push_back(
          {{"base_faces", faces}, {"backward_max_percent", backward}, {"forward_max_percent", forward}});
      DecimateOptions larger = decimate_options;
      larger.target_faces = std::max(faces + 8, static_cast<std::size_t>(std::ceil(kRetryGrowth * faces)));
      Result<LevelsBuild> again = build_levels(original, options, larger, layout_options, solver_builder,
                                               geodesic_solver, threads, context, progress, stages);
      if (!again) break;  // a larger base that cannot be laid out: keep the first
      Result<LevelMetrics> m_again = measure_finest(*again);
      if (!m_again) return m_again.error();
      if (!(m_again->distance.backward_max < m->distance.backward_max)) break;
      built = std::move(again);
      m = std::move(m_again);
    }
    finest_metrics = std::move(*m);
  }
  const DecimateResult& d = built->decimated;
  const TriangleMesh& base = d.base_mesh;

  // Metrics and encoding, coarse to fine, so each level can be served as soon as it is ready.
  // A level's GLB is encoded on its own thread while the metrics (on `threads` threads) measure
  // it: Draco is single-threaded, and the two share nothing but the (read-only) level mesh. The
  // stage seconds are each stage's own elapsed time, so they overlap.
  PipelineResult result;
  json levels_report = json::array();
  for (int k = 0; k <= options.levels; ++k) {
    if (canceled(context)) return canceled_error();
    progress.report("level_" + std::to_string(k), 70 + 30.0 * k / (options.levels + 1));
    TriangleMesh& level_mesh = built->levels.levels[k];
    if (!(k == options.levels && finest_metrics)) level_mesh.normals = compute_vertex_normals(level_mesh);
    LevelArtifact artifact;
    artifact.level = k;
    artifact.vertices = level_mesh.vertex_count();
    artifact.faces = level_mesh.face_count();
    json level_json = {{"level", k}, {"vertices", artifact.vertices}, {"faces", artifact.faces}};
    std::optional<Result<std::vector<std::uint8_t>>> glb;
    std::thread encoder([&] {
      const auto te = Clock::now();
      try {
        glb.emplace(write_glb(std::span<const TriangleMesh>(&level_mesh, 1), options.output));
      } catch (const std::bad_alloc&) {
        glb.emplace(make_error(ErrorKind::too_large, "out_of_memory", "out of memory while encoding a level"));
      } catch (...) {
        glb.emplace(make_error(ErrorKind::internal, "encode_failed", "the level encoder threw"));
      }
      encode_seconds += seconds_since(te);
    });
    // Joined on every way out, including an exception from the metrics below.
    struct JoinOnExit {
      std::thread& thread;
      ~JoinOnExit() {
        if (thread.joinable()) thread.join();
      }
    } join_encoder{encoder};
    Status measured = Status::success();
    if (reference) {
      const auto tm = Clock::now();
      // Fewer samples than a stand-alone measurement: the local search of the maxima keeps the
      // Hausdorff figure within 0.05 % of a 1M-sample estimate and the RMS within ~1 % (see
      // pipeline_level_metrics_options and bench_metrics).
      const MetricsOptions metrics_options =
          pipeline_level_metrics_options(level_mesh.face_count(), k == options.levels, threads);
      Result<LevelMetrics> m = k == options.levels && finest_metrics
                                   ? Result<LevelMetrics>(*finest_metrics)
                                   : reference->measure(level_mesh, metrics_options);
      if (m) {
        artifact.hausdorff_percent = m->distance.hausdorff_percent;
        artifact.rms_percent = m->distance.rms_percent;
        artifact.min_quality = m->quality.min_quality;
        artifact.mean_quality = m->quality.mean_quality;
        level_json["hausdorff_percent"] = m->distance.hausdorff_percent;
        level_json["rms_percent"] = m->distance.rms_percent;
        level_json["forward_max_percent"] = 100.0 * m->distance.forward_max / m->reference_diagonal;
        level_json["backward_max_percent"] = 100.0 * m->distance.backward_max / m->reference_diagonal;
        level_json["samples_per_side"] = metrics_options.samples_per_side;
        level_json["min_quality"] = m->quality.min_quality;
        level_json["mean_quality"] = m->quality.mean_quality;
        level_json["degenerate_faces"] = m->quality.degenerate_faces;
        if (metrics_options.normals) {
          level_json["normal_deviation_mean_deg"] = m->normals.mean_degrees;
          level_json["normal_deviation_max_deg"] = m->normals.max_degrees;
          level_json["normal_deviation_faces"] = m->normals.faces_measured;
        }
      } else {
        measured = m.error();
      }
      metrics_seconds += seconds_since(tm);
    } else {
      const QualityFigures q = triangle_quality_figures(level_mesh, 0.0);
      artifact.min_quality = q.min_quality;
      artifact.mean_quality = q.mean_quality;
      level_json["min_quality"] = q.min_quality;
      level_json["mean_quality"] = q.mean_quality;
    }
    const MeshTopology topo = analyze_topology(level_mesh);
    encoder.join();
    if (!measured) return measured.error();
    if (!*glb) return glb->error();
    level_json["components"] = topo.components;
    level_json["boundary_loops"] = topo.boundary_loops;
    level_json["genus"] = genus_json(topo);
    level_json["non_manifold_edges"] = topo.non_manifold_edges;
    level_json["non_manifold_vertices"] = topo.non_manifold_vertices;
    artifact.glb = std::move(glb->value());
    level_json["bytes"] = artifact.glb.size();
    levels_report.push_back(level_json);
    if (context.on_level_ready) context.on_level_ready(artifact);
    result.levels.push_back(std::move(artifact));
  }
  stages.push_back({{"name", "metrics"}, {"seconds", metrics_seconds}});
  stages.push_back({{"name", "encode"}, {"seconds", encode_seconds}});

  const LayoutStats& ls = built->layout.stats;
  json report = {
      {"input", json::parse(mesh_info_json(*cleaned))},
      {"options",
       {{"levels", options.levels},
        {"base_faces", options.base_faces},
        {"fit", to_string(options.fit)},
        {"compression", to_string(options.output.compression)},
        {"threads", threads},
        {"improve_base", decimate_options.flip_between_levels && decimate_options.move_within_trees}}},
      {"stages", stages},
      {"decimation",
       {{"base_vertices", base.vertex_count()},
        {"base_faces", base.face_count()},
        {"target_faces", d.target_faces},
        {"components", d.components},
        {"collapses", d.collapses},
        {"freezing_levels", d.freezing_levels},
        {"collapses_per_level", d.collapses_per_level},
        {"stop_reason", d.stop_reason},
        {"level_flips", d.level_flips},
        {"base_flips", d.quality_flips},
        {"tree_moves", d.tree_moves},
        {"halves", d.halves},
        {"seam_vertices", d.seam_vertices},
        {"seam_pass_faces", d.seam_pass_faces},
        {"retries", base_retries},
        {"refusals",
         {{"link", d.refusals.link},
          {"quality", d.refusals.quality},
          {"normal", d.refusals.normal},
          {"boundary", d.refusals.boundary},
          {"valence", d.refusals.valence},
          {"topology_minimum", d.refusals.topology_minimum}}},
        {"seconds", d.seconds}}},
      {"layout",
       {{"patches", ls.patches},
        {"paths", ls.paths},
        {"geodesic_paths", ls.geodesic_paths},
        {"fallback_paths", ls.fallback_paths},
        {"straightened_paths", ls.straightened_paths},
        {"recut_paths", ls.recut_paths},
        {"recut_wide_corners", ls.recut_wide_corners},
        {"recut_bulging_sides", ls.recut_bulging_sides},
        {"boundary_paths", ls.boundary_paths},
        {"points_inserted", ls.points_inserted},
        {"non_disk_patches", ls.non_disk_patches},
        {"inverted_parameter_triangles", built->inverted},
        {"degenerate_parameter_triangles", built->degenerate_uv},
        {"parameterization_edges_split", built->edges_split},
        {"parameterization_faces_split", built->faces_split},
        {"area_relative_error", ls.area_relative_error},
        {"geodesics_skipped_for_size", geodesics_skipped_for_size},
        {"geodesic_refused_cut", ls.geodesic_refused_cut},
        {"geodesic_refused_sector", ls.geodesic_refused_sector},
        {"geodesic_refused_topology", ls.geodesic_refused_topology},
        {"seconds", ls.seconds}}},
      {"pde", built->pde_report},
      {"resample",
       {{"relax_iterations", built->relax_iterations},
        {"relax_moves", built->levels.relax_moves},
        {"relax_refused", built->levels.relax_refused},
        {"evaluations", built->levels.evaluations}}},
      {"levels", levels_report},
      {"seconds", seconds_since(t_start)}};
  result.report_json = report.dump(2) + "\n";
  progress.report("done", 100);
  return result;
}

}  // namespace pdemesh
