// clean_mesh and analyze_topology on tiny hand-built meshes with exact answers (welding, degenerate
// and duplicate faces, bowtie and book non-manifold configurations, flipped faces, a Möbius strip)
// and analytic surfaces (torus grid: genus 1).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/clean.h"
#include "core/normals.h"
#include "core/topology.h"

namespace pdemesh {
namespace {

TriangleMesh tetrahedron() {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  m.faces = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};  // outward
  return m;
}

// n x m torus grid (R = 2, r = 0.5), closed, genus 1.
TriangleMesh torus(int n, int m) {
  TriangleMesh t;
  const double pi = std::acos(-1.0);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < m; ++j) {
      const double u = 2 * pi * i / n, v = 2 * pi * j / m;
      t.positions.push_back(
          {(2 + 0.5 * std::cos(v)) * std::cos(u), (2 + 0.5 * std::cos(v)) * std::sin(u), 0.5 * std::sin(v)});
    }
  }
  auto id = [&](int i, int j) { return static_cast<VertexId>(((i + n) % n) * m + (j + m) % m); };
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < m; ++j) {
      t.faces.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      t.faces.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
  return t;
}

// A strip of n quads whose last quad joins the first edge reversed: non-orientable.
TriangleMesh moebius(int n) {
  TriangleMesh m;
  const double pi = std::acos(-1.0);
  for (int i = 0; i < n; ++i) {
    const double u = 2 * pi * i / n;
    for (double s : {-0.3, 0.3}) {
      const double r = 1 + s * std::cos(u / 2);
      m.positions.push_back({r * std::cos(u), r * std::sin(u), s * std::sin(u / 2)});
    }
  }
  for (int i = 0; i < n; ++i) {
    const VertexId a = static_cast<VertexId>(2 * i), b = a + 1;
    VertexId c = static_cast<VertexId>(2 * ((i + 1) % n)), d = c + 1;
    if (i == n - 1) std::swap(c, d);  // the half twist
    m.faces.push_back({a, c, d});
    m.faces.push_back({a, d, b});
  }
  return m;
}

TEST(AnalyzeTopology, ExactCountsOnSmallMeshes) {
  const MeshTopology tet = analyze_topology(tetrahedron());
  EXPECT_EQ(tet.vertices, 4u);
  EXPECT_EQ(tet.edges, 6u);
  EXPECT_EQ(tet.components, 1u);
  EXPECT_EQ(tet.boundary_loops, 0u);
  EXPECT_EQ(tet.genus, 0);
  EXPECT_DOUBLE_EQ(tet.bbox_diagonal, std::sqrt(3.0));

  const MeshTopology tor = analyze_topology(torus(12, 8));
  EXPECT_EQ(tor.genus, 1);
  EXPECT_EQ(tor.boundary_loops, 0u);
  EXPECT_EQ(tor.edges, 3u * 12 * 8);

  TriangleMesh open = tetrahedron();
  open.faces.pop_back();
  open.positions.push_back({5, 5, 5});  // isolated: not a component
  const MeshTopology o = analyze_topology(open);
  EXPECT_EQ(o.boundary_loops, 1u);
  EXPECT_EQ(o.components, 1u);
  EXPECT_EQ(o.vertices, 4u);
  EXPECT_EQ(o.genus, 0);
}

TEST(CleanMesh, WeldsBitIdenticalPositionsIncludingSignedZero) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 0, 0}, {1, 1, 0}, {-0.0, 1, 0}};
  m.faces = {{0, 1, 2}, {3, 4, 5}};
  const auto r = clean_mesh(m);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->report.welded_vertices, 2u);
  EXPECT_EQ(r->mesh.positions.size(), 4u);
  EXPECT_EQ(r->topology.components, 1u);
  EXPECT_EQ(r->topology.boundary_loops, 1u);
  EXPECT_EQ(r->topology.edges, 5u);
}

TEST(CleanMesh, ToleranceWeldIsRelativeToTheDiagonal) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1 + 1e-9, 0, 0}, {1, 1, 0}, {0, 1 - 1e-9, 0}};
  m.faces = {{0, 1, 2}, {3, 4, 2}, {1, 4, 5}};
  const auto exact = clean_mesh(m);
  ASSERT_TRUE(exact);
  EXPECT_EQ(exact->report.welded_vertices, 0u);
  CleanOptions o;
  o.weld_tolerance = 1e-6;
  const auto loose = clean_mesh(m, o);
  ASSERT_TRUE(loose);
  EXPECT_EQ(loose->report.welded_vertices, 2u);
  EXPECT_EQ(loose->mesh.positions.size(), 4u);
}

TEST(CleanMesh, DropsRepeatedIndexDuplicateFacesAndUnreferencedVertices) {
  TriangleMesh m = tetrahedron();
  m.positions.push_back({9, 9, 9});  // unreferenced
  m.faces.push_back({0, 0, 1});      // repeated index
  m.faces.push_back({2, 1, 0});      // duplicate of {0, 2, 1}
  m.faces.push_back({1, 0, 2});      // the same vertices, other orientation
  const auto r = clean_mesh(m);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->report.degenerate_faces_removed, 1u);
  EXPECT_EQ(r->report.raw_repeated_index_faces, 1u);
  EXPECT_EQ(r->report.duplicate_faces_removed, 2u);
  EXPECT_EQ(r->report.unreferenced_vertices_removed, 1u);
  EXPECT_EQ(r->mesh.faces.size(), 4u);
  EXPECT_EQ(r->mesh.positions.size(), 4u);
  EXPECT_EQ(r->topology.genus, 0);
  EXPECT_EQ(r->topology.orientation_conflict_edges, 0u);
}

TEST(CleanMesh, ZeroAreaFacesAreCountedAndKeptUnlessAsked) {
  // A unit square fanned from (0.5, 0, 0), plus the zero-area "cap" (0, 1, 4) along its bottom side.
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0.5, 0, 0}};
  m.faces = {{0, 4, 3}, {4, 1, 2}, {4, 2, 3}, {0, 1, 4}};
  const auto kept = clean_mesh(m);
  ASSERT_TRUE(kept);
  EXPECT_EQ(kept->report.zero_area_faces, 1u);
  EXPECT_EQ(kept->mesh.faces.size(), 4u);
  EXPECT_EQ(kept->topology.non_manifold_edges, 0u);
  CleanOptions o;
  o.remove_zero_area_faces = true;
  const auto removed = clean_mesh(m, o);
  ASSERT_TRUE(removed);
  EXPECT_EQ(removed->report.degenerate_faces_removed, 1u);
  EXPECT_EQ(removed->mesh.faces.size(), 3u);
  EXPECT_EQ(removed->mesh.positions.size(), 5u);
  EXPECT_EQ(removed->topology.boundary_loops, 1u);
}

TEST(CleanMesh, TwoSheetsCrossingAnEdgeKeepAllFaces) {
  // Two sheets crossing along edge 0-1: the radial pairing separates them without removing faces.
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, -1, 0}, {0.5, 0, 1}, {0.5, 0, -1}};
  m.faces = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}, {1, 0, 5}};
  const auto r = clean_mesh(m);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->input_topology.non_manifold_edges, 1u);
  EXPECT_EQ(r->report.faces_removed_for_non_manifold, 0u);
  EXPECT_EQ(r->mesh.faces.size(), 4u);
  EXPECT_EQ(r->topology.non_manifold_edges, 0u);
  EXPECT_EQ(r->topology.components, 2u);
  EXPECT_EQ(r->report.vertices_split, 2u);
}

TEST(CleanMesh, BowtieVertexIsSplit) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}};
  m.faces = {{0, 1, 2}, {0, 3, 4}};
  const auto r = clean_mesh(m);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->input_topology.non_manifold_vertices, 1u);
  EXPECT_FALSE(r->input_topology.genus.has_value());
  EXPECT_EQ(r->report.vertices_split, 1u);
  EXPECT_EQ(r->mesh.positions.size(), 6u);
  EXPECT_EQ(r->topology.non_manifold_vertices, 0u);
  EXPECT_EQ(r->topology.components, 2u);
  EXPECT_EQ(r->topology.genus, 0);
  EXPECT_EQ(r->mesh.positions[5], (Vec3{0, 0, 0}));

  CleanOptions strict;
  strict.repair_non_manifold = false;
  const auto refused = clean_mesh(m, strict);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().code, "non_manifold");
}

TEST(CleanMesh, ThreeFacesOnAnEdgeBecomeManifold) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, -1, 0}, {0.5, 0, 1}};
  m.faces = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};
  const auto r = clean_mesh(m);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->input_topology.non_manifold_edges, 1u);
  EXPECT_EQ(r->topology.non_manifold_edges, 0u);
  EXPECT_EQ(r->topology.non_manifold_vertices, 0u);
  EXPECT_EQ(r->topology.orientation_conflict_edges, 0u);
  EXPECT_EQ(r->mesh.faces.size() + r->report.faces_removed_for_non_manifold, 3u);
  EXPECT_TRUE(r->topology.genus.has_value());
}

TEST(CleanMesh, FlippedFaceIsReorientedToTheMajority) {
  TriangleMesh m = tetrahedron();
  std::swap(m.faces[2][1], m.faces[2][2]);
  const auto r = clean_mesh(m);
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_EQ(r->input_topology.orientation_conflict_edges, 3u);
  EXPECT_EQ(r->report.faces_flipped, 1u);
  EXPECT_EQ(r->mesh.faces, tetrahedron().faces);
}

TEST(CleanMesh, MoebiusStripIsCutToBeOrientable) {
  const auto r = clean_mesh(moebius(12));
  ASSERT_TRUE(r) << r.error().code;
  EXPECT_FALSE(r->input_topology.genus.has_value()) << "non-orientable: no genus";
  EXPECT_GE(r->report.edges_cut_for_orientation, 1u);
  EXPECT_EQ(r->topology.orientation_conflict_edges, 0u);
  EXPECT_EQ(r->topology.non_manifold_edges, 0u);
  EXPECT_EQ(r->topology.non_manifold_vertices, 0u);
  EXPECT_EQ(r->topology.genus, 0);
  EXPECT_EQ(r->mesh.faces.size(), 24u);
}

TEST(CleanMesh, CleanInputComesOutUnchanged) {
  const TriangleMesh t = torus(10, 6);
  const auto r = clean_mesh(t);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->mesh.positions, t.positions);
  EXPECT_EQ(r->mesh.faces, t.faces);
  EXPECT_EQ(r->report.repair_rounds, 0);
  EXPECT_EQ(r->topology.genus, 1);
}

TEST(CleanMesh, RejectsBadInputWithCodes) {
  TriangleMesh m = tetrahedron();
  EXPECT_EQ(clean_mesh(TriangleMesh{}).error().code, "empty_input");
  m.faces.push_back({0, 1, 7});
  EXPECT_EQ(clean_mesh(m).error().code, "index_out_of_range");
  m = tetrahedron();
  m.positions[1].y = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(clean_mesh(m).error().code, "non_finite_position");
  CleanOptions o;
  o.weld_tolerance = -1;
  EXPECT_EQ(clean_mesh(tetrahedron(), o).error().code, "invalid_option");
  m = tetrahedron();
  m.faces = {{0, 0, 1}, {2, 2, 2}};
  EXPECT_EQ(clean_mesh(m).error().code, "no_triangles");
}

// ---- the way back to the raw mesh (raw_corners, raw_face) ------------------------------------------

// Every cleaned corner came from a raw vertex at the same place (bit-identical: exact welding), in
// a corner order that is the raw face's turned, or turned and mirrored where cleaning flipped it;
// faces keep their order.
void check_provenance(const TriangleMesh& raw, const CleanResult& c) {
  ASSERT_EQ(c.raw_corners.size(), c.mesh.faces.size());
  ASSERT_EQ(c.raw_face.size(), c.mesh.faces.size());
  for (std::size_t f = 0; f < c.mesh.faces.size(); ++f) {
    ASSERT_LT(c.raw_face[f], raw.faces.size());
    if (f > 0) {
      EXPECT_LT(c.raw_face[f - 1], c.raw_face[f]);
    }
    const Triangle& rf = raw.faces[c.raw_face[f]];
    const std::array<VertexId, 3>& rc = c.raw_corners[f];
    bool same = false;
    for (int turn = 0; turn < 3 && !same; ++turn) {
      const Triangle turned{rf[turn], rf[(turn + 1) % 3], rf[(turn + 2) % 3]};
      const Triangle mirrored{turned[0], turned[2], turned[1]};
      same = rc == turned || rc == mirrored;
    }
    EXPECT_TRUE(same) << "face " << f;
    for (int k = 0; k < 3; ++k) {
      ASSERT_LT(rc[k], raw.positions.size());
      EXPECT_EQ(c.mesh.positions[c.mesh.faces[f][k]], raw.positions[rc[k]])
          << "face " << f << " corner " << k;
    }
  }
}

TEST(CleanProvenance, WeldedDroppedAndFlippedFacesLeadBack) {
  // The tetrahedron with every face on its own three vertices (as glTF splits them for UVs), one
  // face flipped, a repeated-index face and a duplicate.
  const TriangleMesh tet = tetrahedron();
  TriangleMesh m;
  for (const Triangle& t : tet.faces) {
    const VertexId base = static_cast<VertexId>(m.positions.size());
    for (VertexId v : t) m.positions.push_back(tet.positions[v]);
    m.faces.push_back({base, base + 1, base + 2});
  }
  std::swap(m.faces[2][1], m.faces[2][2]);                 // raw face 2 flipped
  m.faces.insert(m.faces.begin() + 1, Triangle{0, 0, 1});  // raw face 1: repeated index, dropped
  m.faces.push_back({1, 2, 0});                            // raw face 5: duplicate of raw face 0
  const auto r = clean_mesh(m);
  ASSERT_TRUE(r) << r.error().code;
  ASSERT_EQ(r->mesh.faces.size(), 4u);
  EXPECT_EQ(r->raw_face, (std::vector<FaceId>{0, 2, 3, 4}));
  EXPECT_EQ(r->report.faces_flipped, 1u);
  check_provenance(m, *r);
  // The flipped one: raw {6, 8, 7} became the tetrahedron's third face again, corners following.
  EXPECT_EQ(r->raw_corners[2], (std::array<VertexId, 3>{6, 7, 8}));
  EXPECT_EQ(r->raw_corners[0], (std::array<VertexId, 3>{0, 1, 2}));
}

TEST(CleanProvenance, SplitVerticesAndRemovedFacesOnRepairedMeshes) {
  // Non-manifold repair splits vertices and may drop faces; the corners still lead back.
  TriangleMesh bowtie;
  bowtie.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}};
  bowtie.faces = {{0, 1, 2}, {0, 3, 4}};
  auto r = clean_mesh(bowtie);
  ASSERT_TRUE(r);
  check_provenance(bowtie, *r);
  TriangleMesh book;  // three faces on one edge
  book.positions = {{0, 0, 0}, {0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}};
  book.faces = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};
  r = clean_mesh(book);
  ASSERT_TRUE(r);
  check_provenance(book, *r);
  const TriangleMesh strip = moebius(12);
  r = clean_mesh(strip);
  ASSERT_TRUE(r);
  check_provenance(strip, *r);
  const TriangleMesh t = torus(10, 6);
  r = clean_mesh(t);
  ASSERT_TRUE(r);
  check_provenance(t, *r);
  for (std::size_t f = 0; f < t.faces.size(); ++f) {
    EXPECT_EQ(r->raw_face[f], f);
    EXPECT_EQ(r->raw_corners[f], t.faces[f]);
  }
}

TEST(VertexNormals, FlatAndClosedSurfaces) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {7, 7, 7}};
  m.faces = {{0, 1, 3}, {0, 3, 2}};
  const auto n = compute_vertex_normals(m);
  for (int v = 0; v < 4; ++v) EXPECT_EQ(n[static_cast<std::size_t>(v)], (Vec3{0, 0, 1}));
  EXPECT_EQ(n[4], (Vec3{}));
  const TriangleMesh t = tetrahedron();
  const auto tn = compute_vertex_normals(t);
  EXPECT_GT(dot(tn[3], Vec3{0, 0, 1}), 0) << "apex normal points out";
}

}  // namespace
}  // namespace pdemesh
