// The whole pipeline (run_pipeline) on real meshes: structure, nesting, topology, the report, the
// quality thresholds of issue 6 on the bunny (as regression bounds with a margin), cancellation.
#include "core/pipeline.h"
#include "core/resample.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "core/mesh_io.h"
#include "core/output_dir.h"
#include "core/topology.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

using nlohmann::json;

TriangleMesh read_raw(const std::string& path) {
  Result<ReadResult> r = read_mesh_file(path);
  EXPECT_TRUE(r.ok()) << path << ": " << (r.ok() ? "" : r.error().code);
  return r.ok() ? r->mesh : TriangleMesh{};
}

TriangleMesh decode_level(const LevelArtifact& level) {
  Result<ReadResult> r = read_mesh(level.bytes);
  EXPECT_TRUE(r.ok()) << "level " << level.level << ": " << (r.ok() ? "" : r.error().code);
  return r.ok() ? r->mesh : TriangleMesh{};
}

struct PipelineRun {
  PipelineResult result;
  json report;
};

Result<PipelineRun> run(const TriangleMesh& raw, PipelineOptions options) {
  PipelineContext context;
  Result<PipelineResult> r = run_pipeline(raw, options, context);
  if (!r) return r.error();
  PipelineRun out;
  out.report = json::parse(r->report.to_json());
  out.result = std::move(r.value());
  return out;
}

// Topology of every level equals the cleaned input's; faces = base faces * 4^k; each level is
// manifold and consistently oriented.
void expect_level_structure(const PipelineRun& r, const std::string& what) {
  const json& input = r.report["input"]["repaired"];  // the mesh the pipeline remeshed
  const std::size_t base_faces = r.report["decimation"]["base_faces"];
  for (const LevelArtifact& level : r.result.levels) {
    const TriangleMesh m = decode_level(level);
    const MeshTopology t = analyze_topology(m);
    const std::string at = what + " level " + std::to_string(level.level);
    EXPECT_EQ(m.face_count(), base_faces << (2 * level.level)) << at;
    EXPECT_EQ(level.faces, m.face_count()) << at;
    EXPECT_EQ(t.non_manifold_edges, 0u) << at;
    EXPECT_EQ(t.non_manifold_vertices, 0u) << at;
    EXPECT_EQ(t.orientation_conflict_edges, 0u) << at;
    EXPECT_EQ(t.boundary_loops, input["boundary_loops"].get<std::size_t>()) << at;
    EXPECT_EQ(t.components, input["components"].get<std::size_t>()) << at;
    ASSERT_TRUE(t.genus.has_value()) << at;
    EXPECT_EQ(*t.genus, input["genus"].get<int>()) << at;
  }
}

TEST(Pipeline, SampleTorusLevelsNestAndKeepTheTopology) {
  const TriangleMesh raw = read_raw(test::sample_model());
  PipelineOptions options;
  options.levels = 3;
  options.output.glb.compression = Compression::none;  // plain GLB keeps vertex order and float bits
  Result<PipelineRun> r = run(raw, options);
  ASSERT_TRUE(r.ok()) << r.error().code << ": " << r.error().message;
  ASSERT_EQ(r->result.levels.size(), 4u);
  expect_level_structure(*r, "torus");
  // Nesting: level k's vertices are the first vertices of level k+1, at identical positions.
  for (int k = 0; k < 3; ++k) {
    const TriangleMesh coarse = decode_level(r->result.levels[k]);
    const TriangleMesh fine = decode_level(r->result.levels[k + 1]);
    ASSERT_LT(coarse.vertex_count(), fine.vertex_count());
    for (std::size_t v = 0; v < coarse.vertex_count(); ++v) {
      ASSERT_EQ(coarse.positions[v], fine.positions[v]) << "level " << k << " vertex " << v;
    }
  }
  // The report carries what the issues promise.
  const json& layout = r->report["layout"];
  for (const char* key :
       {"patches", "paths", "geodesic_paths", "fallback_paths", "boundary_paths", "points_inserted",
        "non_disk_patches", "inverted_parameter_triangles", "area_relative_error", "seconds"}) {
    EXPECT_TRUE(layout.contains(key)) << key;
  }
  EXPECT_EQ(layout["non_disk_patches"], 0);
  EXPECT_EQ(layout["inverted_parameter_triangles"], 0);
  EXPECT_LE(layout["area_relative_error"].get<double>(), 1e-9);
  EXPECT_EQ(layout["patches"], r->report["decimation"]["base_faces"]);
  EXPECT_GE(r->report["stages"].size(), 6u);
  // What the grid relaxation did (core/resample.h); every finest-level point is evaluated once.
  const json& resample = r->report["resample"];
  EXPECT_EQ(resample["relax_iterations"], ResampleOptions{}.relax_iterations);
  EXPECT_GE(resample["evaluations"].get<std::size_t>(), r->result.levels.back().vertices);
  EXPECT_TRUE(resample.contains("relax_moves"));
  EXPECT_TRUE(resample.contains("relax_refused"));
  // Error falls as the levels refine.
  const auto& levels = r->result.levels;
  EXPECT_LT(levels[3].hausdorff_percent, levels[0].hausdorff_percent);
  EXPECT_LT(levels[3].rms_percent, 0.05);
}

TEST(Pipeline, OutputDirHasTheDocumentedLayout) {
  const TriangleMesh raw = read_raw(test::sample_model());
  PipelineOptions options;
  options.levels = 1;
  options.compute_metrics = false;
  Result<PipelineRun> r = run(raw, options);
  ASSERT_TRUE(r.ok());
  const auto dir = std::filesystem::temp_directory_path() / "pdemesh_pipeline_test_outdir";
  std::filesystem::remove_all(dir);
  ASSERT_TRUE(write_output_dir(dir.string(), r->result).ok());
  std::ifstream in(dir / "manifest.json");
  const json manifest = json::parse(in);
  ASSERT_EQ(manifest["levels"].size(), 2u);
  for (const json& l : manifest["levels"]) {
    const std::string file = l["file"];
    EXPECT_EQ(file, "level_" + std::to_string(l["level"].get<int>()) + ".glb");
    EXPECT_EQ(std::filesystem::file_size(dir / file), l["bytes"].get<std::size_t>());
    EXPECT_TRUE(l["hausdorff_percent"].is_null());  // not measured: null, never a fake 0
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "report.json"));
  std::filesystem::remove_all(dir);
}

// OBJ and PLY levels (the encoder's other formats): the same meshes as the plain GLB's, in the same
// vertex and face order (so the nesting survives for tools that read OBJ), float32-exact.
TEST(Pipeline, ObjAndPlyLevelsAreTheGlbLevelsInTheSameOrder) {
  const TriangleMesh raw = read_raw(test::sample_model());
  PipelineOptions options;
  options.levels = 2;
  options.compute_metrics = false;
  options.output.glb.compression = Compression::none;
  Result<PipelineRun> glb = run(raw, options);
  ASSERT_TRUE(glb.ok());
  for (OutputFormat format : {OutputFormat::obj, OutputFormat::ply}) {
    options.output.format = format;
    Result<PipelineRun> r = run(raw, options);
    ASSERT_TRUE(r.ok()) << to_string(format);
    ASSERT_EQ(r->result.levels.size(), 3u);
    EXPECT_EQ(r->report["options"]["format"], to_string(format));
    for (int k = 0; k <= 2; ++k) {
      const LevelArtifact& level = r->result.levels[k];
      EXPECT_EQ(level.file, "level_" + std::to_string(k) + "." + to_string(format));
      const TriangleMesh m = decode_level(level);
      const TriangleMesh reference = decode_level(glb->result.levels[k]);
      ASSERT_EQ(m.vertex_count(), reference.vertex_count()) << to_string(format) << " level " << k;
      ASSERT_EQ(m.faces, reference.faces) << to_string(format) << " level " << k;
      // OBJ text holds the shortest decimal of each float32: it reads back to the same float.
      auto as_float = [](const Vec3& p) {
        return std::array<float, 3>{static_cast<float>(p.x), static_cast<float>(p.y),
                                    static_cast<float>(p.z)};
      };
      for (std::size_t v = 0; v < m.vertex_count(); ++v) {
        ASSERT_EQ(as_float(m.positions[v]), as_float(reference.positions[v]))
            << to_string(format) << " level " << k << " vertex " << v;
      }
      // Normals are written too (our readers keep positions only, so look at the file itself).
      const std::string text(level.bytes.begin(), level.bytes.end());
      if (format == OutputFormat::obj) {
        std::size_t vn = 0;
        for (std::size_t at = text.find("\nvn "); at != std::string::npos; at = text.find("\nvn ", at + 1))
          ++vn;
        EXPECT_EQ(vn, m.vertex_count()) << "level " << k;
      } else {
        EXPECT_NE(text.find("property float nx\n"), std::string::npos) << "level " << k;
      }
    }
    expect_level_structure(*r, std::string("torus ") + to_string(format));
  }
}

TEST(Pipeline, RejectsBadOptionsWithStableCodes) {
  const TriangleMesh raw = read_raw(test::sample_model());
  PipelineOptions options;
  options.levels = 9;
  PipelineContext context;
  auto r = run_pipeline(raw, options, context);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "invalid_levels");
  options.levels = 2;
  options.base_faces = 2;
  r = run_pipeline(raw, options, context);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "invalid_base_faces");
  options.base_faces = 0;
  options.output.glb.position_quantization_bits = 31;  // refused before the run, not at the first encode
  r = run_pipeline(raw, options, context);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "invalid_quantization");
  EXPECT_EQ(r.error().kind, ErrorKind::invalid_option);
}

// Error-driven levels (issue 20): the levels stop at the first within the tolerance.
TEST(Pipeline, ToleranceStopsAtTheFirstLevelWithinIt) {
  const TriangleMesh raw = read_raw(test::sample_model());
  PipelineOptions options;
  options.levels = 4;
  PipelineContext context;
  Result<PipelineResult> all = run_pipeline(raw, options, context);
  ASSERT_TRUE(all.ok()) << all.error().code;
  EXPECT_FALSE(all->report.tolerance.has_value());
  std::vector<double> hausdorff;
  for (const LevelReport& l : all->report.levels) hausdorff.push_back(l.distance->hausdorff_percent);
  ASSERT_EQ(hausdorff.size(), 5u);
  // A tolerance between levels 1 and 2's distances: levels 0-2 are written, and the figures are the
  // same as without a tolerance (same levels, same samples).
  ASSERT_GT(hausdorff[1], hausdorff[2]);
  options.tolerance_percent = 0.5 * (hausdorff[1] + hausdorff[2]);
  std::vector<int> handed_out;
  context.on_level_ready = [&](const LevelArtifact& a) { handed_out.push_back(a.level); };
  Result<PipelineResult> r = run_pipeline(raw, options, context);
  ASSERT_TRUE(r.ok()) << r.error().code;
  ASSERT_TRUE(r->report.tolerance.has_value());
  const ToleranceReport& t = *r->report.tolerance;
  ASSERT_TRUE(t.met_at_level.has_value());
  EXPECT_EQ(*t.met_at_level, 2);
  EXPECT_EQ(t.finest_level, 2);
  EXPECT_EQ(r->levels.size(), 3u);
  EXPECT_EQ(handed_out, (std::vector<int>{0, 1, 2}));
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(r->levels[k].bytes, all->levels[k].bytes) << k;
    EXPECT_DOUBLE_EQ(r->report.levels[k].distance->hausdorff_percent, hausdorff[k]) << k;
  }
  EXPECT_LE(t.finest_hausdorff_percent, options.tolerance_percent);
  const nlohmann::json j = nlohmann::json::parse(r->report.to_json());
  EXPECT_EQ(j["tolerance"]["met_at_level"], 2);
  EXPECT_EQ(j["options"]["tolerance"], options.tolerance_percent);
  // Out of reach: every level, and the report says it was not met.
  options.tolerance_percent = 0.001;
  handed_out.clear();
  r = run_pipeline(raw, options, context);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_FALSE(r->report.tolerance->met_at_level.has_value());
  EXPECT_EQ(r->levels.size(), 5u);
  EXPECT_EQ(handed_out.size(), 5u);
  // A tolerance needs the metrics; bad values are refused before the run.
  options.compute_metrics = false;
  r = run_pipeline(raw, options, context);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "tolerance_needs_metrics");
  options.compute_metrics = true;
  options.tolerance_percent = -1;
  r = run_pipeline(raw, options, context);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "invalid_tolerance");
}

TEST(Pipeline, CancellationMidRunReturnsPromptly) {
  const TriangleMesh raw = read_raw(test::sample_model());
  PipelineOptions options;
  options.levels = 5;
  std::atomic<bool> cancel{false};
  PipelineContext context;
  context.cancel = &cancel;
  std::string stage_at_cancel;
  context.on_progress = [&](const std::string& stage, double) {
    if (stage == "parameterize" && !cancel) {
      stage_at_cancel = stage;
      cancel = true;
    }
  };
  bool level_seen = false;
  context.on_level_ready = [&](const LevelArtifact&) { level_seen = true; };
  auto r = run_pipeline(raw, options, context);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().kind, ErrorKind::canceled);
  EXPECT_EQ(r.error().code, "canceled");
  EXPECT_EQ(stage_at_cancel, "parameterize");
  EXPECT_FALSE(level_seen);  // stopped before any level was produced
}

// Issue 6's thresholds on bunny_hr, 200 base faces, level 5 (as regression bounds).
TEST(PipelineShared, BunnyLevel5MeetsTheQualityThresholds) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  const TriangleMesh raw = read_raw(path);
  for (Fit fit : {Fit::surface, Fit::pde}) {
    PipelineOptions options;
    options.levels = 5;
    options.base_faces = 200;
    options.fit = fit;
    Result<PipelineRun> r = run(raw, options);
    ASSERT_TRUE(r.ok()) << r.error().code << ": " << r.error().message;
    const LevelArtifact& finest = r->result.levels.back();
    const std::string what = std::string("bunny_hr fit ") + to_string(fit);
    if (fit == Fit::surface) {
      EXPECT_LE(finest.hausdorff_percent, 0.3) << what;
      EXPECT_LE(finest.rms_percent, 0.01) << what;
    } else {
      EXPECT_LE(finest.hausdorff_percent, 1.0) << what;
      EXPECT_LE(finest.rms_percent, 0.1) << what;
    }
    for (const LevelArtifact& l : r->result.levels) {
      EXPECT_GE(l.min_quality, 0.1) << what << " level " << l.level;
      EXPECT_GE(l.mean_quality, 0.75) << what << " level " << l.level;
    }
    expect_level_structure(*r, what);
  }
}

// camelhead.glb decimates (in its own vertex order) to a 109-face base that puts the tip of an
// ear inside one patch: level 3 then misses it by 15.7 % of the diagonal. The lost-part check
// builds the levels again from a larger base; the report says so, and the finest level is close
// to the original both ways. The same mesh as OFF needs no second attempt.
TEST(PipelineShared, LostPartIsBuiltAgainFromALargerBase) {
  PDEMESH_SHARED_OR_SKIP(path, "converted/camelhead.glb");
  PDEMESH_SHARED_OR_SKIP(off_path, "original/camelhead/camelhead.off");
  PipelineOptions options;
  options.levels = 3;
  Result<PipelineRun> r = run(read_raw(path), options);
  ASSERT_TRUE(r.ok()) << r.error().code << ": " << r.error().message;
  const json& retries = r->report["decimation"]["retries"];
  ASSERT_GE(retries.size(), 1u);
  EXPECT_GT(retries[0]["backward_max_percent"].get<double>(), 5.0);
  EXPECT_GT(r->report["decimation"]["base_faces"].get<std::size_t>(),
            retries[0]["base_faces"].get<std::size_t>());
  const json& finest = r->report["levels"].back();
  EXPECT_LT(finest["backward_max_percent"].get<double>(), 3.0);
  EXPECT_LT(finest["hausdorff_percent"].get<double>(), 3.0);
  expect_level_structure(*r, "camelhead.glb");

  Result<PipelineRun> off = run(read_raw(off_path), options);
  ASSERT_TRUE(off.ok()) << off.error().code;
  EXPECT_TRUE(off->report["decimation"]["retries"].empty());
  EXPECT_LT(off->report["levels"].back()["hausdorff_percent"].get<double>(), 3.0);
}

// Every closed or boundary model of the shared originals completes with its topology kept.
TEST(PipelineShared, EveryReferenceModelCompletesWithItsTopology) {
  for (const char* rel :
       {"original/torus/torus.obj", "original/3holes/3holes.off", "original/camelhead/camelhead.off",
        "original/fandisk/fandisk.obj", "original/rocker-arm/rocker-arm.obj",
        "original/stanford-bunny/bunny.off", "original/cube/cube.obj", "original/test-sphere/test_sphere.obj",
        "original/stanford-bunny/bun_zipper.ply", "converted/bunny.draco.glb",
        "converted/camelhead.draco.glb"}) {
    PDEMESH_SHARED_OR_SKIP(path, rel);
    const TriangleMesh raw = read_raw(path);
    PipelineOptions options;
    options.levels = 2;
    options.compute_metrics = false;
    Result<PipelineRun> r = run(raw, options);
    ASSERT_TRUE(r.ok()) << rel << ": " << r.error().code << ": " << r.error().message;
    expect_level_structure(*r, rel);
  }
}

// A CAD model (Khronos sample): 96 components, genus 157, 962 boundary loops (the Draco version
// 134, 161, 706), slivers that stop the decimation at ~20k base faces. On the improved base the
// layout's paths squeezed between each other until 3.0M points were inserted, and the locator of
// a 725k-face patch of uv slivers segfaulted. Now the layout gives up early (layout_too_complex)
// and the levels are built on a base without the level flips, with the topology kept.
TEST(PipelineShared, CadEngineCompletesWithItsTopology) {
  for (const char* rel : {"gltf/2CylinderEngine/glTF-Binary/2CylinderEngine.glb",
                          "gltf/2CylinderEngine/glTF-Draco/2CylinderEngine.gltf"}) {
    PDEMESH_SHARED_OR_SKIP(path, rel);
    PipelineOptions options;
    options.levels = 1;
    options.compute_metrics = false;
    Result<PipelineRun> r = run(read_raw(path), options);
    ASSERT_TRUE(r.ok()) << rel << ": " << r.error().code << ": " << r.error().message;
    expect_level_structure(*r, rel);
    const std::size_t vertices = r->report["input"]["repaired"]["vertices"];
    EXPECT_LT(r->report["layout"]["points_inserted"].get<std::size_t>(), 16 * vertices) << rel;
  }
}

// Dirty inputs complete after repair or fail with a clear, stable code: never a crash.
TEST(PipelineShared, DirtyModelsCompleteOrFailWithACode) {
  for (const char* rel : {"dirty/beetle.obj", "dirty/deg_faces.obj", "dirty/extra_vertex.obj",
                          "dirty/multiple_isolated_triangles.obj", "dirty/multiple_tetrahedrons.obj",
                          "dirty/non_manifold_wrap.obj", "dirty/teapot.obj", "dirty/test_nm.obj",
                          "dirty/truck.obj", "original/suzanne/suzanne.obj"}) {
    PDEMESH_SHARED_OR_SKIP(path, rel);
    const TriangleMesh raw = read_raw(path);
    PipelineOptions options;
    options.levels = 2;
    options.compute_metrics = false;
    Result<PipelineRun> r = run(raw, options);
    if (r.ok()) {
      EXPECT_EQ(r->result.levels.size(), 3u) << rel;
      expect_level_structure(*r, rel);  // the repaired input's topology, at every level
    } else {
      EXPECT_FALSE(r.error().code.empty()) << rel;
      EXPECT_NE(r.error().kind, ErrorKind::internal)
          << rel << ": " << r.error().code << ": " << r.error().message;
    }
  }
}

}  // namespace
}  // namespace pdemesh
