// The normal-mesh fit (core/normal_fit.h): new vertices on the original along their prediction's
// normal, levels still nested with the same connectivity; on a sphere and through the pipeline.
#include "core/normal_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "core/mesh_io.h"
#include "core/pipeline.h"
#include "core/resample.h"
#include "core/stream_refine.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

TEST(NormalFit, NewVerticesLieOnTheSurfaceAlongThePredictionsNormal) {
  const TriangleMesh sphere = test::icosphere(5);
  const std::vector<Vec3> corners = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  const std::vector<Triangle> faces = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                                       {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  LevelEvaluator e;
  e.vertex = [&](VertexId v) { return corners[v]; };
  e.edge = [&](VertexId a, VertexId b, double t) {
    return normalized(corners[a] * (1 - t) + corners[b] * t);
  };
  e.interior = [&](FaceId f, const std::array<double, 3>& w) {
    const Triangle& t = faces[f];
    return normalized(corners[t[0]] * w[0] + corners[t[1]] * w[1] + corners[t[2]] * w[2]);
  };
  ResampleOptions o;
  o.levels = 3;
  Result<ResampleResult> r = resample_levels(corners.size(), faces, e, o);
  ASSERT_TRUE(r);
  std::vector<TriangleMesh> levels = r->levels;
  Result<NormalFitResult> fit = normal_fit_levels(levels, sphere);
  ASSERT_TRUE(fit) << fit.error().message;
  ASSERT_EQ(fit->levels.size(), 3u);
  for (int k = 1; k <= 3; ++k) {
    const NormalFitLevel& l = fit->levels[k - 1];
    EXPECT_EQ(l.new_vertices, levels[k].vertex_count() - levels[k - 1].vertex_count());
    EXPECT_EQ(l.on_line, l.new_vertices) << "level " << k;
    EXPECT_EQ(levels[k].faces, r->levels[k].faces);
    Result<std::vector<RefineStencil>> st = refine_stencils(levels[k - 1].faces, levels[k - 1].vertex_count(),
                                                            levels[k].faces, levels[k].vertex_count());
    ASSERT_TRUE(st);
    for (std::size_t i = 0; i < st->size(); ++i) {
      const Vec3& p = levels[k].positions[levels[k - 1].vertex_count() + i];
      EXPECT_NEAR(norm(p), 1.0, 2e-3);  // on the icosphere (its faces sit inside the unit sphere)
      const PredictedFrame f = predict_refined((*st)[i], levels[k].positions);
      const Vec3 d = p - f.prediction;
      EXPECT_NEAR(norm(d - f.normal * dot(d, f.normal)), 0, 1e-9);  // on the normal line
    }
    for (std::size_t i = 0; i < levels[k - 1].vertex_count(); ++i)
      EXPECT_EQ(levels[k - 1].positions[i], levels[k].positions[i]);  // nested
  }
}

TEST(NormalFit, PipelineKeepsTopologyAndPlacesMostVerticesOnTheLine) {
  PDEMESH_SHARED_OR_SKIP(path, "converted/rocker-arm.glb");
  Result<ReadResult> input = read_mesh_file(path);
  ASSERT_TRUE(input);
  PipelineOptions options;
  options.levels = 3;
  options.fit = Fit::normal;
  PipelineContext context;
  Result<PipelineResult> r = run_pipeline(input->mesh, options, context);
  ASSERT_TRUE(r) << r.error().message;
  const PipelineReport& rep = r->report;
  ASSERT_EQ(rep.normal_fit.size(), 3u);
  for (const NormalFitLevelReport& l : rep.normal_fit) {
    EXPECT_EQ(l.on_line + l.missed + l.folded, l.new_vertices);
    EXPECT_GT(l.on_line, 0.9 * static_cast<double>(l.new_vertices)) << "level " << l.level;
  }
  for (const LevelReport& l : rep.levels) {
    EXPECT_EQ(l.genus, rep.levels[0].genus);
    EXPECT_EQ(l.components, 1u);
    EXPECT_EQ(l.boundary_loops, 0u);
    EXPECT_EQ(l.non_manifold_edges, 0u);
    ASSERT_TRUE(l.distance);
    EXPECT_LT(l.distance->hausdorff_percent, l.level == 0 ? 10.0 : 4.0);
  }
  EXPECT_EQ(rep.options.fit, "normal");
}

}  // namespace
}  // namespace pdemesh
