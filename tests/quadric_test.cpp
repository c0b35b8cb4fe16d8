// Quadric error in the decimation (issue 20, item 4: coarse levels as close as the best peer's):
// DecimateOptions::quadric_weight and quadric_level_share on the real meshes, and their checks.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "core/decimate.h"
#include "core/mesh_io.h"
#include "core/pipeline.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

TriangleMesh read_or_fail(const std::string& path) {
  Result<ReadResult> r = read_mesh_file(path);
  EXPECT_TRUE(r.ok()) << path;
  return r.ok() ? r->mesh : TriangleMesh{};
}

PipelineResult remesh_with_quadrics(const std::string& path, int levels, double level_share) {
  PipelineOptions o;
  o.levels = levels;
  o.base_faces = 200;
  o.decimation.quadric_weight = 0.9;
  o.decimation.quadric_level_share = level_share;
  PipelineContext context;
  Result<PipelineResult> r = run_pipeline(read_or_fail(path), o, context);
  EXPECT_TRUE(r.ok()) << (r.ok() ? std::string() : r.error().message);
  if (r.ok()) {
    for (const LevelReport& l : r->report.levels)
      std::printf("%s level %d: hausdorff %.3f %%, min Q %.3f, mean Q %.3f\n", path.c_str(), l.level,
                  l.distance ? l.distance->hausdorff_percent : -1.0, l.min_quality, l.mean_quality);
  }
  return r.ok() ? std::move(r.value()) : PipelineResult{};
}

TEST(Quadric, OptionsAreChecked) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  m.faces = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};
  for (double w : {-0.1, 1.5}) {
    DecimateOptions o;
    o.quadric_weight = w;
    EXPECT_EQ(decimate(m, o).error().code, "decimate_bad_option") << w;
  }
  DecimateOptions o;
  o.quadric_level_share = 0;
  EXPECT_EQ(decimate(m, o).error().code, "decimate_bad_option");
  o = DecimateOptions{};
  o.move_quadric_weight = -1;
  EXPECT_EQ(decimate(m, o).error().code, "decimate_bad_option");
}

// The split decimation carries each half's accumulated quadrics into the glued pass: same target,
// an original vertex per base vertex, and every removed vertex's tree ends at a base vertex.
TEST(Quadric, SplitDecimationKeepsTheRules) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  const TriangleMesh m = read_or_fail(path);
  DecimateOptions o;
  o.target_faces = 200;
  o.quadric_weight = 0.9;
  o.split_min_faces = 1;
  o.threads = 2;
  Result<DecimateResult> r = decimate(m, o);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->halves, 2u);
  EXPECT_EQ(r->stop_reason, "target_reached");
  EXPECT_LE(r->base_mesh.faces.size(), 200u);
  for (std::size_t b = 0; b < r->base_to_original.size(); ++b)
    EXPECT_EQ(r->original_to_base[r->base_to_original[b]], b);
  for (std::size_t x = 0; x < m.positions.size(); ++x) EXPECT_NE(r->forest_root_base[x], kInvalidId) << x;
}

// bunny_hr at 200 base faces, meshjudge 50k samples: levels 1 / 2 at 3.52 / 1.53 % with the
// paper's weight, 2.06 / 1.17 % with quadric_weight 0.9 and level share 0.5 (SSP: 1.85 / 1.36). Our metrics
// agree with meshjudge within ~1.5 %; the bounds leave room for that and for small changes elsewhere.
TEST(Quadric, BunnyCoarseLevelsCloser) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  const PipelineResult r = remesh_with_quadrics(path, 2, 0.5);
  ASSERT_EQ(r.report.levels.size(), 3u);
  ASSERT_TRUE(r.report.levels[1].distance.has_value());
  EXPECT_LE(r.report.levels[1].distance->hausdorff_percent, 2.5);
  EXPECT_LE(r.report.levels[2].distance->hausdorff_percent, 1.36);
  for (const LevelReport& l : r.report.levels) {
    EXPECT_GE(l.min_quality, 0.15) << "level " << l.level;
    EXPECT_GE(l.mean_quality, 0.75) << "level " << l.level;
  }
}

// camelhead: levels 1 / 2 at 4.69 / 1.57 % with the paper's weight (the neck's boundary loop kept
// only 3 base vertices), 2.22 / 1.31 % with quadrics; min Q 0.184 / 0.173 / 0.144 -> 0.184 / 0.172 /
// 0.169 over levels 0-2.
TEST(Quadric, CamelheadCoarseLevelsCloser) {
  PDEMESH_SHARED_OR_SKIP(path, "original/camelhead/camelhead.off");
  const PipelineResult r = remesh_with_quadrics(path, 2, 0.5);
  ASSERT_EQ(r.report.levels.size(), 3u);
  ASSERT_TRUE(r.report.levels[1].distance.has_value());
  EXPECT_LE(r.report.levels[1].distance->hausdorff_percent, 2.7);
  EXPECT_LE(r.report.levels[2].distance->hausdorff_percent, 1.5);
  for (const LevelReport& l : r.report.levels) EXPECT_GE(l.min_quality, 0.15) << "level " << l.level;
}

// The default level share (0.4) trades some of that distance for the floors: camelhead's levels
// 0-5 all reach min Q 0.15 (0.152 at level 5; the paper's weight: 0.116) and mean Q 0.75.
TEST(Quadric, CamelheadFloorsAtTheDefaultShare) {
  PDEMESH_SHARED_OR_SKIP(path, "original/camelhead/camelhead.off");
  const PipelineResult r = remesh_with_quadrics(path, 5, DecimateOptions{}.quadric_level_share);
  ASSERT_EQ(r.report.levels.size(), 6u);
  EXPECT_LE(r.report.levels[1].distance->hausdorff_percent, 3.6);  // 4.69 with the paper's weight
  for (const LevelReport& l : r.report.levels) {
    EXPECT_GE(l.min_quality, 0.15) << "level " << l.level;
    EXPECT_GE(l.mean_quality, 0.75) << "level " << l.level;
  }
}

}  // namespace
}  // namespace pdemesh
