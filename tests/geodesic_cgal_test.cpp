// core/geodesic against an independent exact implementation: CGAL's Surface_mesh_shortest_path
// (Xin-Wang's variant of Chen-Han, with exact predicates). CGAL is used here only as a reference;
// its heavy headers are confined to this one test file.
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_shortest_path.h>
#include <gtest/gtest.h>

#include <iomanip>
#include <random>

#include "core/clean.h"
#include "core/geodesic.h"
#include "core/mesh_io.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using Traits = CGAL::Surface_mesh_shortest_path_traits<Kernel, CgalMesh>;
using ShortestPath = CGAL::Surface_mesh_shortest_path<Traits>;

// Both are exact algorithms in double precision: they differ by rounding only.
constexpr double kAgreementRel = 1e-9;

TriangleMesh load_clean(const std::string& path) {
  auto read = read_mesh_file(path);
  EXPECT_TRUE(read.ok());
  if (!read.ok()) return {};
  auto clean = clean_mesh(read->mesh);
  EXPECT_TRUE(clean.ok());
  if (!clean.ok()) return {};
  return clean->mesh;
}

bool to_cgal(const TriangleMesh& m, CgalMesh& out) {
  for (const Vec3& p : m.positions) out.add_vertex(Kernel::Point_3(p.x, p.y, p.z));
  for (const Triangle& f : m.faces) {
    const auto fd = out.add_face(CgalMesh::Vertex_index(f[0]), CgalMesh::Vertex_index(f[1]),
                                 CgalMesh::Vertex_index(f[2]));
    if (fd == CgalMesh::null_face()) return false;
  }
  return true;
}

void compare_with_cgal(const std::string& relative, int sources) {
  const std::string path = test::shared_data(relative);
  if (path.empty()) GTEST_SKIP() << "../shared/data/" << relative << " is absent";
  const TriangleMesh m = load_clean(path);
  ASSERT_GT(m.faces.size(), 0u);
  CgalMesh cm;
  ASSERT_TRUE(to_cgal(m, cm)) << "CGAL refused a face of the cleaned mesh";
  GeodesicSolver solver(m);
  ASSERT_TRUE(solver.status().ok());
  std::mt19937 rng(5);
  std::uniform_int_distribution<VertexId> pick(0, static_cast<VertexId>(m.positions.size() - 1));
  for (int s = 0; s < sources; ++s) {
    const VertexId src = pick(rng);
    ShortestPath reference(cm);
    reference.add_source_point(CgalMesh::Vertex_index(src));
    reference.build_sequence_tree();
    for (const GeodesicMethod method : {GeodesicMethod::windows, GeodesicMethod::front}) {
      GeodesicOptions options;
      options.method = method;
      auto ours = solver.propagate(src, options);
      ASSERT_TRUE(ours.ok());
      std::size_t disagree = 0;
      double worst = 0, worst_mine = 0, worst_theirs = 0;
      VertexId worst_v = 0;
      for (VertexId v = 0; v < m.positions.size(); ++v) {
        const double theirs = reference.shortest_distance_to_source_points(CgalMesh::Vertex_index(v)).first;
        const double mine = ours->distance[v];
        if (theirs < 0) {  // CGAL: unreachable
          EXPECT_TRUE(std::isinf(mine)) << v;
          continue;
        }
        const double rel = std::abs(mine - theirs) / std::max(theirs, 1e-12);
        if (rel > kAgreementRel) ++disagree;
        if (rel > worst) worst = rel, worst_v = v, worst_mine = mine, worst_theirs = theirs;
      }
      EXPECT_EQ(disagree, 0u) << std::setprecision(17) << relative << " source " << src << " ("
                              << ours->method << " method): worst relative difference " << worst
                              << " at vertex " << worst_v << " (ours " << worst_mine << ", CGAL "
                              << worst_theirs << ")";
    }
  }
}

TEST(GeodesicCgal, Fandisk) { compare_with_cgal("original/fandisk/fandisk.obj", 3); }
TEST(GeodesicCgal, CamelheadWithBoundary) { compare_with_cgal("original/camelhead/camelhead.off", 2); }
TEST(GeodesicCgal, BunnyHr) { compare_with_cgal("original/stanford-bunny/bunny_hr.obj", 1); }

}  // namespace
}  // namespace pdemesh
