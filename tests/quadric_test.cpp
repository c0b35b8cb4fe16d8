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

PipelineResult remesh_with_quadrics(const std::string& path, int levels) {
  PipelineOptions o;
  o.levels = levels;
  o.base_faces = 200;
  o.decimation.quadric_weight = 0.9;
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

// bunny_hr at 200 base faces, meshjudge 50k samples: levels 1 / 2 at 3.52 / 1.53 % with the
// paper's weight, 2.06 / 1.17 % with quadric_weight 0.9 (SSP: 1.85 / 1.36). Our metrics agree with
// meshjudge within ~1.5 %; the bounds leave room for that and for small changes elsewhere.
TEST(Quadric, BunnyCoarseLevelsCloser) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  const PipelineResult r = remesh_with_quadrics(path, 2);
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
  const PipelineResult r = remesh_with_quadrics(path, 2);
  ASSERT_EQ(r.report.levels.size(), 3u);
  ASSERT_TRUE(r.report.levels[1].distance.has_value());
  EXPECT_LE(r.report.levels[1].distance->hausdorff_percent, 2.7);
  EXPECT_LE(r.report.levels[2].distance->hausdorff_percent, 1.5);
  for (const LevelReport& l : r.report.levels) EXPECT_GE(l.min_quality, 0.15) << "level " << l.level;
}

}  // namespace
}  // namespace pdemesh
