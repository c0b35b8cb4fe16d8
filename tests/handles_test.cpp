// Topological noise removal (core/handles.h): tiny handles go, large ones stay, the result is a
// closed manifold of the expected Euler characteristic.
#include "core/handles.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <queue>
#include <set>

#include "core/appearance.h"
#include "core/clean.h"
#include "core/mesh_io.h"
#include "core/pipeline.h"
#include "core/topology.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

// A sphere with a thin tube between two faces `hops` faces apart: genus 1, its short loop the
// perimeter of one face (icosphere(5): ~3.3 % of the bounding-box diagonal).
TriangleMesh sphere_with_tiny_handle(int subdivisions, int hops) {
  TriangleMesh m = test::icosphere(subdivisions);
  const FaceId a = 0;
  // Faces by hops across edges from face a; the first at `hops` sharing no vertex with a.
  std::vector<int> depth(m.faces.size(), -1);
  std::queue<FaceId> queue;
  depth[a] = 0;
  queue.push(a);
  std::vector<std::set<FaceId>> vertex_faces(m.positions.size());
  for (FaceId f = 0; f < m.faces.size(); ++f) {
    for (VertexId v : m.faces[f]) vertex_faces[v].insert(f);
  }
  FaceId b = kInvalidId;
  while (!queue.empty() && b == kInvalidId) {
    const FaceId f = queue.front();
    queue.pop();
    for (int k = 0; k < 3; ++k) {
      const VertexId p = m.faces[f][k], q = m.faces[f][(k + 1) % 3];
      for (FaceId g : vertex_faces[p]) {
        if (g == f || !vertex_faces[q].count(g) || depth[g] >= 0) continue;
        depth[g] = depth[f] + 1;
        queue.push(g);
        if (depth[g] == hops) b = g;
      }
    }
  }
  const Triangle ta = m.faces[a], tb = m.faces[b];
  std::vector<Triangle> faces;
  for (FaceId f = 0; f < m.faces.size(); ++f) {
    if (f != a && f != b) faces.push_back(m.faces[f]);
  }
  // Quad i holds a_i -> a_i+1 and b_k -> b_k+1 (the removed faces' own half-edges), k = -i mod 3,
  // so neighbouring quads share their sides with opposite orientation.
  for (int i = 0; i < 3; ++i) {
    const int k = (3 - i) % 3;
    const VertexId p0 = ta[i], p1 = ta[(i + 1) % 3], p2 = tb[k], p3 = tb[(k + 1) % 3];
    faces.push_back({p0, p1, p2});
    faces.push_back({p0, p2, p3});
  }
  m.faces = std::move(faces);
  return m;
}

void expect_closed_manifold(const TriangleMesh& mesh, int genus) {
  const MeshTopology t = analyze_topology(mesh);
  EXPECT_EQ(t.non_manifold_edges, 0u);
  EXPECT_EQ(t.non_manifold_vertices, 0u);
  EXPECT_EQ(t.orientation_conflict_edges, 0u);
  EXPECT_EQ(t.boundary_loops, 0u);
  EXPECT_EQ(t.components, 1u);
  ASSERT_TRUE(t.genus.has_value());
  EXPECT_EQ(*t.genus, genus);
  // Euler characteristic V - E + F = 2 - 2g for one closed component.
  EXPECT_EQ(
      static_cast<long long>(t.vertices) - static_cast<long long>(t.edges) + static_cast<long long>(t.faces),
      2 - 2 * genus);
}

TEST(Handles, SyntheticTinyHandleIsRemoved) {
  const TriangleMesh m = sphere_with_tiny_handle(5, 6);
  ASSERT_EQ(analyze_topology(m).genus.value_or(-1), 1);
  HandleOptions options;
  options.size_percent = 5;
  Result<HandleResult> r = remove_handles(m, options);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->genus_before.value_or(-1), 1);
  EXPECT_EQ(r->genus_after.value_or(-1), 0);
  EXPECT_EQ(r->handles_removed, 1u);
  EXPECT_EQ(r->cuts, 1u);
  EXPECT_GT(r->faces_added, 0u);
  expect_closed_manifold(r->mesh, 0);
  // The way back: kept faces are input faces in order, fill faces name an input face.
  ASSERT_EQ(r->face_origin.size(), r->mesh.faces.size());
  for (std::size_t f = 0; f < r->face_origin.size(); ++f) {
    EXPECT_LT(r->face_origin[f], m.faces.size());
    if (f > 0 && f < r->fill_face_begin) {
      EXPECT_LT(r->face_origin[f - 1], r->face_origin[f]);
    }
  }
  ASSERT_EQ(r->vertex_origin.size(), r->mesh.positions.size());
  for (std::size_t v = 0; v < r->vertex_origin.size(); ++v) {
    if (r->vertex_origin[v] == kInvalidId) continue;
    EXPECT_EQ(r->mesh.positions[v], m.positions[r->vertex_origin[v]]);
  }
  // The fill is shaped like the surface around it: no fill triangle is much worse than the worst
  // input triangle (the tube's long, thin ones: a rim that thin allows little better).
  double input_worst = 1;
  for (const Triangle& t : m.faces)
    input_worst =
        std::min(input_worst, triangle_quality(m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]));
  double worst = 1;
  for (std::size_t f = r->fill_face_begin; f < r->mesh.faces.size(); ++f) {
    const Triangle& t = r->mesh.faces[f];
    worst = std::min(
        worst, triangle_quality(r->mesh.positions[t[0]], r->mesh.positions[t[1]], r->mesh.positions[t[2]]));
  }
  EXPECT_GT(worst, 0.3 * input_worst);
}

TEST(Handles, HandleLongerThanTheSizeIsKept) {
  const TriangleMesh m = sphere_with_tiny_handle(5, 6);
  HandleOptions options;
  options.size_percent = 1;  // the short loop is ~3.3 % long
  Result<HandleResult> r = remove_handles(m, options);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->handles_removed, 0u);
  expect_closed_manifold(r->mesh, 1);
  EXPECT_EQ(r->mesh.faces.size(), m.faces.size());
}

TEST(Handles, OffLeavesTheMeshAlone) {
  const TriangleMesh m = sphere_with_tiny_handle(3, 4);
  Result<HandleResult> r = remove_handles(m, HandleOptions{});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->mesh.faces, m.faces);
  EXPECT_EQ(r->mesh.positions, m.positions);
  EXPECT_EQ(r->cuts, 0u);
  EXPECT_EQ(r->genus_after, r->genus_before);
}

void expect_genus_kept(const std::string& path, int genus) {
  Result<ReadResult> read = read_mesh_file(path);
  ASSERT_TRUE(read) << read.error().message;
  Result<CleanResult> cleaned = clean_mesh(read->mesh);
  ASSERT_TRUE(cleaned);
  for (const double size : {2.0, 5.0}) {
    HandleOptions options;
    options.size_percent = size;
    Result<HandleResult> r = remove_handles(cleaned->mesh, options);
    ASSERT_TRUE(r) << r.error().message;
    EXPECT_EQ(r->genus_before.value_or(-1), genus) << path;
    EXPECT_EQ(r->handles_removed, 0u) << path << " at " << size << " %";
    EXPECT_EQ(r->mesh.faces.size(), cleaned->mesh.faces.size());
    expect_closed_manifold(r->mesh, genus);
  }
}

TEST(Handles, LargeHandlesOfRealMeshesStay) {
  PDEMESH_SHARED_OR_SKIP(torus, "original/torus/torus.obj");
  expect_genus_kept(torus, 1);
  PDEMESH_SHARED_OR_SKIP(holes, "original/3holes/3holes.off");
  expect_genus_kept(holes, 3);
}

TEST(Handles, BadSizesAreRefusedWithTheirCode) {
  const TriangleMesh m = test::icosphere(1);
  for (const double bad : {-1.0, 101.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    HandleOptions options;
    options.size_percent = bad;
    Result<HandleResult> r = remove_handles(m, options);
    ASSERT_FALSE(r) << bad;
    EXPECT_EQ(r.error().code, "invalid_remove_handles");
    PipelineOptions p;
    p.remove_handles_percent = bad;
    Status s = validate(p);
    ASSERT_FALSE(s) << bad;
    EXPECT_EQ(s.error().code, "invalid_remove_handles");
    EXPECT_EQ(s.error().kind, ErrorKind::invalid_option);
  }
  PipelineOptions small;
  small.remove_handles_percent = kMinRemoveHandlesPercent / 2;
  EXPECT_FALSE(validate(small));
}

// The pipeline with the repair: the report's handles section, levels of the repaired genus.
TEST(Handles, PipelineReportsTheRepair) {
  const TriangleMesh m = sphere_with_tiny_handle(4, 5);
  PipelineOptions options;
  options.levels = 1;
  options.base_faces = 100;
  options.remove_handles_percent = 8;
  PipelineContext context;
  Result<PipelineResult> r = run_pipeline(m, options, context);
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_TRUE(r->report.handles.has_value());
  EXPECT_EQ(r->report.handles->genus_before.value_or(-1), 1);
  EXPECT_EQ(r->report.handles->genus_after.value_or(-1), 0);
  EXPECT_EQ(r->report.handles->removed, 1u);
  for (const LevelReport& l : r->report.levels) EXPECT_EQ(l.genus.value_or(-1), 0);
  EXPECT_NE(r->report.to_json().find("\"handles\""), std::string::npos);

  options.remove_handles_percent = 0;
  Result<PipelineResult> kept = run_pipeline(m, options, context);
  ASSERT_TRUE(kept) << kept.error().message;
  EXPECT_FALSE(kept->report.handles.has_value());
  for (const LevelReport& l : kept->report.levels) EXPECT_EQ(l.genus.value_or(-1), 1);
  EXPECT_TRUE(kept->report.decimation.target_missed.empty()) << kept->report.decimation.target_missed;

  // A target under the genus' minimum: the report says the base stopped, and why.
  options.base_faces = 4;
  options.levels = 0;
  Result<PipelineResult> stuck = run_pipeline(m, options, context);
  ASSERT_TRUE(stuck) << stuck.error().message;
  const std::string& why = stuck->report.decimation.target_missed;
  EXPECT_NE(why.find("above its target of 4"), std::string::npos) << why;
  EXPECT_NE(why.find("genus 1"), std::string::npos) << why;
  EXPECT_NE(why.find("has at least 14 triangles"), std::string::npos) << why;  // Heawood's bound for genus 1
  EXPECT_NE(why.find("--remove-handles"), std::string::npos) << why;
  EXPECT_NE(stuck->report.to_json().find("\"target_missed\": \"the base stopped"), std::string::npos);
}

// The bake reads the input's attributes through the repaired faces (fill faces: a rim face's).
TEST(Handles, PipelineBakesTheRepairedSurface) {
  const TriangleMesh m = sphere_with_tiny_handle(4, 5);
  Appearance appearance;
  appearance.materials.push_back(default_material());
  for (const Vec3& p : m.positions) {
    appearance.attributes.color0.push_back(
        {static_cast<float>(0.5 + 0.5 * p.x), static_cast<float>(0.5 + 0.5 * p.y), 0.5f, 1.0f});
  }
  ASSERT_TRUE(appearance.worth_baking());
  PipelineOptions options;
  options.levels = 1;
  options.base_faces = 100;
  options.remove_handles_percent = 8;
  PipelineContext context;
  Result<PipelineResult> r = run_pipeline(PipelineInput{&m, &appearance}, options, context);
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_TRUE(r->report.handles.has_value());
  EXPECT_EQ(r->report.handles->removed, 1u);
  EXPECT_TRUE(r->report.bake.baked) << r->report.bake.reason;
  EXPECT_FALSE(r->textures.empty());
}

// Tuning aid, not part of the suite's time: PDEMESH_HANDLES_PROBE=<mesh> <size> prints the figures.
TEST(Handles, Probe) {
  const char* path = std::getenv("PDEMESH_HANDLES_PROBE");
  if (!path) GTEST_SKIP() << "set PDEMESH_HANDLES_PROBE=<mesh file> (and PDEMESH_HANDLES_SIZE) to measure";
  const char* size = std::getenv("PDEMESH_HANDLES_SIZE");
  Result<ReadResult> read = read_mesh_file(path);
  ASSERT_TRUE(read) << read.error().message;
  Result<CleanResult> cleaned = clean_mesh(read->mesh);
  ASSERT_TRUE(cleaned);
  HandleOptions options;
  options.size_percent = size ? std::atof(size) : 1.0;
  Result<HandleResult> r = remove_handles(cleaned->mesh, options);
  ASSERT_TRUE(r) << r.error().message;
  std::printf(
      "genus %d -> %d, removed %zu in %zu cuts (band %zu, enclosed %zu), refused separating %zu, "
      "boundary %zu, pockets %zu, seeds %zu, candidates %zu, passes %d, faces -%zu +%zu, %.3f s\n",
      r->genus_before.value_or(-1), r->genus_after.value_or(-1), r->handles_removed, r->cuts, r->band_cuts,
      r->enclosed_cuts, r->refused_separating, r->refused_boundary, r->pockets_removed, r->seeds,
      r->candidates, r->passes, r->faces_removed, r->faces_added, r->seconds);
  // How far the repair moved the surface: each removed input vertex to the nearest output vertex.
  {
    const double diag = analyze_topology(cleaned->mesh).bbox_diagonal;
    const double cell = diag / 200;
    std::map<std::array<long long, 3>, std::vector<VertexId>> grid;
    auto key = [&](const Vec3& p) {
      return std::array<long long, 3>{static_cast<long long>(std::floor(p.x / cell)),
                                      static_cast<long long>(std::floor(p.y / cell)),
                                      static_cast<long long>(std::floor(p.z / cell))};
    };
    for (VertexId v = 0; v < r->mesh.positions.size(); ++v) grid[key(r->mesh.positions[v])].push_back(v);
    std::vector<char> kept(cleaned->mesh.positions.size(), 0);
    for (VertexId o : r->vertex_origin) {
      if (o != kInvalidId) kept[o] = 1;
    }
    std::vector<double> moved;
    for (VertexId v = 0; v < kept.size(); ++v) {
      if (kept[v]) continue;
      const Vec3 p = cleaned->mesh.positions[v];
      const auto k = key(p);
      double best = 1e300;
      for (long long dx = -3; dx <= 3; ++dx)
        for (long long dy = -3; dy <= 3; ++dy)
          for (long long dz = -3; dz <= 3; ++dz) {
            const auto it = grid.find({k[0] + dx, k[1] + dy, k[2] + dz});
            if (it == grid.end()) continue;
            for (VertexId w : it->second) best = std::min(best, distance(p, r->mesh.positions[w]));
          }
      moved.push_back(100 * best / diag);
    }
    std::sort(moved.rbegin(), moved.rend());
    std::printf("removed vertices %zu, distance to the nearest kept or new vertex, %% of diagonal:",
                moved.size());
    for (std::size_t i = 0; i < std::min<std::size_t>(moved.size(), 8); ++i) std::printf(" %.3f", moved[i]);
    std::printf("\n");
  }
  if (const char* out = std::getenv("PDEMESH_HANDLES_OUT")) {
    Result<std::vector<std::uint8_t>> bytes = write_ply(r->mesh);
    ASSERT_TRUE(bytes);
    std::FILE* file = std::fopen(out, "wb");
    ASSERT_NE(file, nullptr);
    std::fwrite(bytes->data(), 1, bytes->size(), file);
    std::fclose(file);
  }
}

}  // namespace
}  // namespace pdemesh
