#include "core/decimate.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <numeric>
#include <set>

#include "core/clean.h"
#include "core/mesh_io.h"
#include "core/topology.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

// ---- builders --------------------------------------------------------------------------------

TriangleMesh tetrahedron() {
  TriangleMesh m;
  m.positions = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  m.faces = {{0, 1, 2}, {0, 3, 1}, {0, 2, 3}, {1, 3, 2}};
  return m;
}

TriangleMesh cube() {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i)
    m.positions.push_back({double(i & 1), double((i >> 1) & 1), double((i >> 2) & 1)});
  // Quads (outward, counter-clockwise) split along one diagonal.
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    m.faces.push_back({VertexId(q[0]), VertexId(q[1]), VertexId(q[2])});
    m.faces.push_back({VertexId(q[0]), VertexId(q[2]), VertexId(q[3])});
  }
  return m;
}

// n x n squares in the z = 0 plane, split alternately so no direction is preferred.
TriangleMesh grid(int n, Vec3 offset = {}) {
  TriangleMesh m;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) m.positions.push_back(Vec3{double(i), double(j), 0} + offset);
  auto id = [n](int i, int j) { return VertexId(j * (n + 1) + i); };
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const VertexId a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      if ((i + j) % 2 == 0) {
        m.faces.push_back({a, b, c});
        m.faces.push_back({a, c, d});
      } else {
        m.faces.push_back({a, b, d});
        m.faces.push_back({b, c, d});
      }
    }
  }
  return m;
}

using test::icosphere;

TriangleMesh load_clean(const std::string& path) {
  auto read = read_mesh_file(path);
  EXPECT_TRUE(read.ok()) << (read.ok() ? "" : read.error().code);
  if (!read.ok()) return {};
  auto cleaned = clean_mesh(read->mesh);
  EXPECT_TRUE(cleaned.ok()) << (cleaned.ok() ? "" : cleaned.error().code);
  if (!cleaned.ok()) return {};
  return cleaned->mesh;
}

// ---- checks shared by every test ------------------------------------------------------------

// Bit-identical positions, consistent index maps, and a forest whose roots are base vertices.
void expect_consistent_maps(const TriangleMesh& original, const DecimateResult& r) {
  ASSERT_EQ(r.base_to_original.size(), r.base_mesh.positions.size());
  ASSERT_EQ(r.original_to_base.size(), original.positions.size());
  ASSERT_EQ(r.collapsed_into.size(), original.positions.size());
  ASSERT_EQ(r.forest_root_base.size(), original.positions.size());
  for (std::size_t b = 0; b < r.base_to_original.size(); ++b) {
    const VertexId o = r.base_to_original[b];
    ASSERT_LT(o, original.positions.size());
    EXPECT_EQ(std::memcmp(&r.base_mesh.positions[b], &original.positions[o], sizeof(Vec3)), 0)
        << "base vertex " << b;
    EXPECT_EQ(r.original_to_base[o], b);
    EXPECT_EQ(r.collapsed_into[o], kInvalidId);
    EXPECT_EQ(r.forest_root_base[o], b);
  }
  std::size_t removed = 0;
  for (VertexId o = 0; o < original.positions.size(); ++o) {
    if (r.original_to_base[o] != kInvalidId) continue;
    ++removed;
    ASSERT_NE(r.collapsed_into[o], kInvalidId) << "removed vertex " << o << " has no parent";
    VertexId x = o;
    std::size_t steps = 0;
    while (r.collapsed_into[x] != kInvalidId && steps++ <= original.positions.size()) x = r.collapsed_into[x];
    ASSERT_NE(r.original_to_base[x], kInvalidId);
    EXPECT_EQ(r.forest_root_base[o], r.original_to_base[x]);
  }
  EXPECT_EQ(removed, r.collapses);
  for (const Triangle& f : r.base_mesh.faces)
    for (VertexId x : f) ASSERT_LT(x, r.base_mesh.positions.size());
}

double signed_volume(const TriangleMesh& m) {
  double v = 0;
  for (const Triangle& f : m.faces) v += dot(m.positions[f[0]], cross(m.positions[f[1]], m.positions[f[2]]));
  return v / 6.0;
}

std::uint64_t face_key(Triangle t) {
  std::sort(t.begin(), t.end());
  return (std::uint64_t(t[0]) << 42) ^ (std::uint64_t(t[1]) << 21) ^ std::uint64_t(t[2]);
}

// Every face a collapse created (not an untouched original face) reaches the quality threshold.
std::size_t count_low_quality_new_faces(const TriangleMesh& original, const DecimateResult& r, double q) {
  std::set<std::uint64_t> originals;
  for (const Triangle& f : original.faces) originals.insert(face_key(f));
  std::size_t low = 0;
  for (const Triangle& f : r.base_mesh.faces) {
    const Triangle o{r.base_to_original[f[0]], r.base_to_original[f[1]], r.base_to_original[f[2]]};
    if (originals.count(face_key(o))) continue;
    const auto& p = r.base_mesh.positions;
    if (triangle_quality(p[f[0]], p[f[1]], p[f[2]]) < q) ++low;
  }
  return low;
}

// Base faces whose normal opposes the original surface around their corners (the sum of the
// area-weighted normals of the original faces touching the three corner vertices).
std::size_t count_opposed_faces(const TriangleMesh& original, const DecimateResult& r) {
  std::vector<Vec3> vn(original.positions.size());
  for (const Triangle& f : original.faces) {
    const Vec3 n = triangle_normal_unnormalized(original.positions[f[0]], original.positions[f[1]],
                                                original.positions[f[2]]);
    for (VertexId x : f) vn[x] += n;
  }
  std::size_t opposed = 0;
  const auto& p = r.base_mesh.positions;
  for (const Triangle& f : r.base_mesh.faces) {
    const Vec3 n = triangle_normal_unnormalized(p[f[0]], p[f[1]], p[f[2]]);
    Vec3 around;
    for (VertexId x : f) around += normalized(vn[r.base_to_original[x]]);
    if (dot(n, around) <= 0) ++opposed;
  }
  return opposed;
}

// ---- tiny exact cases -----------------------------------------------------------------------

TEST(Decimate, TetrahedronCannotBeReducedAndStaysAsItIs) {
  const TriangleMesh m = tetrahedron();
  DecimateOptions o;
  o.target_faces = 1;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_EQ(r->collapses, 0u);
  EXPECT_EQ(r->stop_reason, "no_legal_collapse");
  EXPECT_EQ(r->base_mesh.faces, m.faces);
  EXPECT_EQ(r->base_mesh.positions, m.positions);
  EXPECT_GT(r->refusals.valence + r->refusals.topology_minimum, 0u);
  expect_consistent_maps(m, *r);
}

TEST(Decimate, CubeWithTightNormalBoundStaysAsItIs) {
  // Every cube vertex lies on three sides and every edge on at most two, so each collapse tilts a
  // face of the third side by 45 degrees or more.
  const TriangleMesh m = cube();
  DecimateOptions o;
  o.target_faces = 4;
  o.max_normal_change_deg = 30;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_EQ(r->collapses, 0u);
  EXPECT_EQ(r->base_mesh.faces, m.faces);
  EXPECT_GT(r->refusals.normal, 0u);
}

TEST(Decimate, CubeReducesToAValidClosedMeshWithTheDefaultBound) {
  const TriangleMesh m = cube();
  DecimateOptions o;
  o.target_faces = 4;
  o.min_quality = 0.1;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_GT(r->collapses, 0u);
  EXPECT_EQ(r->base_mesh.faces.size(), 12u - 2 * r->collapses);
  const MeshTopology t = analyze_topology(r->base_mesh);
  EXPECT_EQ(t.components, 1u);
  EXPECT_EQ(t.boundary_loops, 0u);
  EXPECT_EQ(t.genus, std::optional<int>(0));
  EXPECT_EQ(t.non_manifold_edges, 0u);
  EXPECT_GT(signed_volume(r->base_mesh), 0.0);
  expect_consistent_maps(m, *r);
}

TEST(Decimate, PlanarGridReducesFarAndKeepsItsCorners) {
  const TriangleMesh m = grid(20);
  DecimateOptions o;
  o.target_faces = 2;
  o.boundary_corner_deg = 60;  // the square's four corners turn by 90 degrees
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  expect_consistent_maps(m, *r);
  EXPECT_LT(r->base_mesh.faces.size(), m.faces.size() / 20) << "flat regions must lose almost everything";
  for (VertexId corner : {VertexId(0), VertexId(20), VertexId(21 * 20), VertexId(21 * 21 - 1)})
    EXPECT_NE(r->original_to_base[corner], kInvalidId) << "corner " << corner;
  const MeshTopology t = analyze_topology(r->base_mesh);
  EXPECT_EQ(t.boundary_loops, 1u);
  EXPECT_EQ(t.genus, std::optional<int>(0));
  EXPECT_EQ(count_low_quality_new_faces(m, *r, o.min_quality), 0u);
  for (const Triangle& f : r->base_mesh.faces) {
    const auto& p = r->base_mesh.positions;
    EXPECT_GT(triangle_normal_unnormalized(p[f[0]], p[f[1]], p[f[2]]).z, 0.0) << "a face flipped";
  }
}

// The default keeps a square's corners through its shape-scale turn (boundary_feature_deg), with
// the local test off; a jagged round hole gets no corner however many of its jags turn sharply.
TEST(Decimate, BoundaryCornersAtTheShapesScaleAreKeptJagsAreNot) {
  const TriangleMesh m = grid(20);
  DecimateOptions o;
  o.target_faces = 2;
  ASSERT_EQ(o.boundary_corner_deg, 180);
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_EQ(r->boundary_corners, 4u);
  for (VertexId corner : {VertexId(0), VertexId(20), VertexId(21 * 20), VertexId(21 * 21 - 1)})
    EXPECT_NE(r->original_to_base[corner], kInvalidId) << "corner " << corner;
  o.boundary_feature_deg = 0;
  r = decimate(m, o);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->boundary_corners, 0u);

  // A disc of 768 rim vertices whose radius zigzags by 0.8 %, as much as their spacing: every
  // rim vertex turns by ~90 degrees between its own edges, but its chords reaching 1 % of the
  // diagonal (three to four edges) turn by less than 35: no corner at the shape's scale.
  TriangleMesh disc;
  const int n = 768;
  disc.positions.push_back({0, 0, 0});
  for (int ring = 1; ring <= 3; ++ring) {
    for (int i = 0; i < n; ++i) {
      const double a = 2 * 3.14159265358979323846 * i / n;
      const double radius = ring == 3 ? (i % 2 ? 1.0 : 0.992) : ring / 3.0;
      disc.positions.push_back({radius * std::cos(a), radius * std::sin(a), 0});
    }
  }
  auto at = [&](int ring, int i) { return static_cast<VertexId>(1 + (ring - 1) * n + (i % n)); };
  for (int i = 0; i < n; ++i) {
    disc.faces.push_back({0, at(1, i), at(1, i + 1)});
    for (int ring = 1; ring < 3; ++ring) {
      disc.faces.push_back({at(ring, i), at(ring + 1, i), at(ring + 1, i + 1)});
      disc.faces.push_back({at(ring, i), at(ring + 1, i + 1), at(ring, i + 1)});
    }
  }
  DecimateOptions d;
  d.target_faces = 50;
  auto rd = decimate(disc, d);
  ASSERT_TRUE(rd.ok()) << rd.error().code;
  EXPECT_EQ(rd->boundary_corners, 0u);
}

TEST(Decimate, CurvedRegionsKeepMoreVerticesThanFlatOnes) {
  // A 30 x 30 grid with a smooth bump of radius ~5 in the middle: the weight (curvature times
  // length times valence^2) is zero on the flat part, so it must lose vertices first.
  TriangleMesh m = grid(30);
  const Vec3 centre{15, 15, 0};
  auto in_bump = [&](const Vec3& p) { return squared_norm(Vec3{p.x, p.y, 0} - centre) < 25.0; };
  for (Vec3& p : m.positions) p.z = 3.0 * std::exp(-squared_norm(Vec3{p.x, p.y, 0} - centre) / 8.0);
  DecimateOptions o;
  o.target_faces = 150;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok());
  expect_consistent_maps(m, *r);
  // Boundary vertices may only slide along the boundary, so the flat count uses interior ones.
  auto in_flat = [&](const Vec3& p) { return !in_bump(p) && p.x > 0 && p.x < 30 && p.y > 0 && p.y < 30; };
  std::size_t bump_before = 0, bump_after = 0, flat_before = 0, flat_after = 0;
  for (const Vec3& p : m.positions) {
    bump_before += in_bump(p);
    flat_before += in_flat(p);
  }
  for (const Vec3& p : r->base_mesh.positions) {
    bump_after += in_bump(p);
    flat_after += in_flat(p);
  }
  const double kept_bump = double(bump_after) / bump_before;
  const double kept_flat = double(flat_after) / flat_before;
  EXPECT_GT(kept_bump, 2.0 * kept_flat) << "bump " << kept_bump << " flat " << kept_flat;
}

TEST(Decimate, SphereReducesToAValidClosedOutwardMesh) {
  const TriangleMesh sphere = icosphere(3);  // 1280 faces
  DecimateOptions o;
  o.target_faces = 4;
  auto r = decimate(sphere, o);
  ASSERT_TRUE(r.ok());
  expect_consistent_maps(sphere, *r);
  EXPECT_GE(r->base_mesh.faces.size(), 4u);
  EXPECT_LT(r->base_mesh.faces.size(), 64u);
  const MeshTopology t = analyze_topology(r->base_mesh);
  EXPECT_EQ(t.genus, std::optional<int>(0));
  EXPECT_EQ(t.boundary_loops, 0u);
  EXPECT_EQ(t.non_manifold_edges, 0u);
  EXPECT_GT(signed_volume(r->base_mesh), 0.0);
  EXPECT_EQ(count_opposed_faces(sphere, *r), 0u);
  EXPECT_EQ(count_low_quality_new_faces(sphere, *r, o.min_quality), 0u);
  EXPECT_EQ(r->low_quality_faces, 0u);
}

TEST(Decimate, FreezingLevelsSpreadTheCollapses) {
  const TriangleMesh m = icosphere(4);  // 5120 faces, 2562 vertices, all of similar weight
  DecimateOptions o;
  o.target_faces = 200;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->collapses_per_level.size(), std::size_t(r->freezing_levels));
  EXPECT_GE(r->freezing_levels, 3);
  EXPECT_EQ(std::accumulate(r->collapses_per_level.begin(), r->collapses_per_level.end(), std::size_t{0}),
            r->collapses);
  // Freezing the faces around each survivor forbids collapsing next to it within a level, so a
  // level can remove at most a fraction of the vertices: without freezing level 1 would do all.
  for (std::size_t c : r->collapses_per_level) EXPECT_GT(c, 0u);
  EXPECT_LT(r->collapses_per_level[0], m.positions.size() / 2);
  EXPECT_LT(r->collapses_per_level[0], r->collapses);
}

// A 10x10 grid (200 faces) and, far from it, a 20x20 one (800 faces); `shift` is the second's
// first vertex.
TriangleMesh two_grids(VertexId& shift) {
  TriangleMesh m = grid(10);
  const TriangleMesh second = grid(20, {100, 0, 0});
  shift = VertexId(m.positions.size());
  m.positions.insert(m.positions.end(), second.positions.begin(), second.positions.end());
  for (Triangle f : second.faces) m.faces.push_back({f[0] + shift, f[1] + shift, f[2] + shift});
  return m;
}

// Base faces of two_grids()' result on the small and on the large grid, checked consistent.
std::pair<std::size_t, std::size_t> faces_per_grid(const TriangleMesh& m, VertexId shift,
                                                   const DecimateResult& r) {
  expect_consistent_maps(m, r);
  EXPECT_EQ(r.components, 2u);
  std::size_t small = 0, large = 0;
  for (const Triangle& f : r.base_mesh.faces) (r.base_to_original[f[0]] < shift ? small : large)++;
  return {small, large};
}

TEST(Decimate, EveryComponentIsDecimatedOnItsOwnAndKept) {
  VertexId shift = 0;
  const TriangleMesh m = two_grids(shift);
  DecimateOptions o;
  o.target_faces = 100;  // 200 + 800 faces: 20 + 80 by proportion
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok());
  const auto [small, large] = faces_per_grid(m, shift, *r);
  EXPECT_GT(small, 0u);
  EXPECT_GT(large, 0u);
  EXPECT_LE(small, 21u);
  EXPECT_LE(large, 81u);
  EXPECT_GE(small + large, 99u);
  EXPECT_EQ(analyze_topology(r->base_mesh).components, 2u);
}

TEST(Decimate, RejectsBadInputAndOptionsWithStableCodes) {
  DecimateOptions bad;
  bad.min_quality = 2;
  auto r1 = decimate(tetrahedron(), bad);
  ASSERT_FALSE(r1.ok());
  EXPECT_EQ(r1.error().code, "decimate_bad_option");
  EXPECT_EQ(r1.error().kind, ErrorKind::invalid_option);

  TriangleMesh fin = tetrahedron();
  fin.faces.push_back({0, 1, 3});  // third face on edge 0-1
  auto r2 = decimate(fin);
  ASSERT_FALSE(r2.ok());
  EXPECT_EQ(r2.error().code, "decimate_non_manifold_edge");

  TriangleMesh flipped = tetrahedron();
  std::swap(flipped.faces[0][1], flipped.faces[0][2]);
  auto r3 = decimate(flipped);
  ASSERT_FALSE(r3.ok());
  EXPECT_EQ(r3.error().code, "decimate_inconsistent_orientation");

  TriangleMesh bow;  // two triangles sharing only vertex 0
  bow.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {-1, 0, 0}, {-1, -1, 0}};
  bow.faces = {{0, 1, 2}, {0, 3, 4}};
  auto r4 = decimate(bow);
  ASSERT_FALSE(r4.ok());
  EXPECT_EQ(r4.error().code, "decimate_non_manifold_vertex");

  TriangleMesh out = tetrahedron();
  out.faces[0][0] = 17;
  EXPECT_EQ(decimate(out).error().code, "decimate_index_out_of_range");
  TriangleMesh nan = tetrahedron();
  nan.positions[0].x = std::nan("");
  EXPECT_EQ(decimate(nan).error().code, "decimate_non_finite_position");
  EXPECT_EQ(decimate(TriangleMesh{}).error().code, "decimate_empty_input");
}

// ---- real meshes ----------------------------------------------------------------------------

struct RealCase {
  const char* path;
  std::size_t target;
};

class DecimateReal : public ::testing::TestWithParam<RealCase> {};

TEST_P(DecimateReal, KeepsTopologyPositionsOrientationAndQuality) {
  PDEMESH_SHARED_OR_SKIP(path, GetParam().path);
  const TriangleMesh m = load_clean(path);
  ASSERT_FALSE(m.faces.empty());
  const MeshTopology before = analyze_topology(m);
  DecimateOptions o;
  o.target_faces = GetParam().target;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  expect_consistent_maps(m, *r);
  const MeshTopology after = analyze_topology(r->base_mesh);
  EXPECT_EQ(after.components, before.components);
  EXPECT_EQ(after.boundary_loops, before.boundary_loops);
  EXPECT_EQ(after.genus, before.genus);
  EXPECT_EQ(after.non_manifold_edges, 0u);
  EXPECT_EQ(after.non_manifold_vertices, 0u);
  EXPECT_EQ(after.orientation_conflict_edges, 0u);
  if (before.boundary_loops == 0) {
    EXPECT_GT(signed_volume(r->base_mesh) * signed_volume(m), 0.0);
  }
  // A collapse never makes the local worst Q worse than min(min_quality, what was there), so the
  // worst new face is at least as good as min(min_quality, the worst original face).
  double worst_original = 1;
  for (const Triangle& f : m.faces)
    worst_original =
        std::min(worst_original, triangle_quality(m.positions[f[0]], m.positions[f[1]], m.positions[f[2]]));
  EXPECT_EQ(count_low_quality_new_faces(m, *r, std::min(o.min_quality, worst_original)), 0u);
  EXPECT_EQ(count_opposed_faces(m, *r), 0u);
  EXPECT_LT(r->base_mesh.faces.size(), m.faces.size() / 4);
  std::cout << GetParam().path << ": " << m.faces.size() << " -> " << r->base_mesh.faces.size() << " faces, "
            << r->freezing_levels << " levels, " << r->stop_reason << ", " << r->seconds << " s\n";
}

INSTANTIATE_TEST_SUITE_P(Shared, DecimateReal,
                         ::testing::Values(RealCase{"original/torus/torus.obj", 100},
                                           RealCase{"original/rocker-arm/rocker-arm.obj", 200},
                                           RealCase{"original/3holes/3holes.off", 200},
                                           RealCase{"original/camelhead/camelhead.off", 200},
                                           RealCase{"original/stanford-bunny/bun_zipper.ply", 300}));

class DecimateTarget : public ::testing::TestWithParam<RealCase> {};

TEST_P(DecimateTarget, ReachesTheTargetWithinParity) {
  PDEMESH_SHARED_OR_SKIP(path, GetParam().path);
  const TriangleMesh m = load_clean(path);
  ASSERT_FALSE(m.faces.empty());
  DecimateOptions o;
  o.target_faces = GetParam().target;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_EQ(r->stop_reason, "target_reached");
  EXPECT_LE(r->base_mesh.faces.size(), o.target_faces);
  EXPECT_GE(r->base_mesh.faces.size() + 1, o.target_faces);  // closed: each collapse removes 2
  EXPECT_EQ(count_low_quality_new_faces(m, *r, o.min_quality), 0u);
  EXPECT_EQ(r->low_quality_faces, 0u);
  EXPECT_EQ(count_opposed_faces(m, *r), 0u);
  // Well-shaped inputs reach the target under the options' own bounds.
  EXPECT_EQ(r->relaxed_collapses, 0u);
  EXPECT_EQ(r->quality_floor_used, o.min_quality);
  EXPECT_EQ(r->normal_bound_used_deg, o.max_normal_change_deg);
  EXPECT_EQ(r->original_normal_bound_used_deg, o.max_original_normal_deviation_deg);
}

INSTANTIATE_TEST_SUITE_P(Shared, DecimateTarget,
                         ::testing::Values(RealCase{"original/stanford-bunny/bunny_hr.obj", 200},
                                           RealCase{"original/fandisk/fandisk.obj", 200},
                                           RealCase{"original/rocker-arm/rocker-arm.obj", 200}));

// The welded dragon is a marching-cubes scan full of slivers (~14.5k zero-area faces): under the
// strict bounds it stops at ~14k faces. The staged bounds take it to the target without changing
// the topology, folding a face against the original surface, or moving a vertex.
TEST(DecimateShared, SliverScanReachesTheTargetWithStagedBounds) {
  PDEMESH_SHARED_OR_SKIP(path, "converted/dragon_vrip.glb");
  const TriangleMesh m = load_clean(path);
  ASSERT_FALSE(m.faces.empty());
  const MeshTopology before = analyze_topology(m);
  DecimateOptions o;
  o.target_faces = 2000;
  o.relax_bounds_when_stuck = true;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_EQ(r->stop_reason, "target_reached");
  EXPECT_LE(r->base_mesh.faces.size(), o.target_faces);
  EXPECT_GT(r->relaxed_collapses, 0u);
  EXPECT_LT(r->quality_floor_used, o.min_quality);
  expect_consistent_maps(m, *r);
  const MeshTopology after = analyze_topology(r->base_mesh);
  EXPECT_EQ(after.genus, before.genus);
  EXPECT_EQ(after.components, before.components);
  EXPECT_EQ(after.boundary_loops, before.boundary_loops);
  EXPECT_EQ(after.non_manifold_edges, 0u);
  EXPECT_EQ(after.non_manifold_vertices, 0u);
  EXPECT_EQ(after.orientation_conflict_edges, 0u);
  // Some original slivers already oppose their corners' normals; no face the decimation made may.
  std::set<std::uint64_t> originals;
  for (const Triangle& f : m.faces) originals.insert(face_key(f));
  DecimateResult made = *r;
  std::erase_if(made.base_mesh.faces, [&](const Triangle& f) {
    return originals.count(face_key(Triangle{r->base_to_original[f[0]], r->base_to_original[f[1]],
                                             r->base_to_original[f[2]]})) > 0;
  });
  EXPECT_GT(made.base_mesh.faces.size(), r->base_mesh.faces.size() / 2);
  EXPECT_EQ(count_opposed_faces(m, made), 0u);
  EXPECT_GT(signed_volume(r->base_mesh) * signed_volume(m), 0.0);
}

TEST(DecimateShared, EveryTetrahedronOfAMultiComponentInputIsKept) {
  PDEMESH_SHARED_OR_SKIP(path, "dirty/multiple_tetrahedrons.obj");
  const TriangleMesh m = load_clean(path);
  ASSERT_EQ(m.faces.size(), 20u);
  DecimateOptions o;
  o.target_faces = 5;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  expect_consistent_maps(m, *r);
  EXPECT_EQ(r->components, 5u);
  EXPECT_EQ(r->base_mesh.faces.size(), 20u);
  EXPECT_EQ(analyze_topology(r->base_mesh).components, 5u);
}

TEST(DecimateShared, DefaultTargetScalesWithTheInput) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  const TriangleMesh m = load_clean(path);
  auto r = decimate(m);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->target_faces, m.faces.size() / 300);
  EXPECT_LE(r->base_mesh.faces.size(), r->target_faces);
}

double mean_quality(const TriangleMesh& m) {
  double sum = 0;
  for (const Triangle& t : m.faces)
    sum += triangle_quality(m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]);
  return m.faces.empty() ? 0 : sum / static_cast<double>(m.faces.size());
}

// The quality flips raise the base faces' mean Q without touching vertices or topology, and leave
// feature edges alone (fandisk: the flipped quads are near-flat by construction).
TEST(DecimateShared, QualityFlipsRaiseMeanQualityAndKeepTopology) {
  for (const char* rel : {"original/stanford-bunny/bunny_hr.obj", "original/fandisk/fandisk.obj",
                          "original/rocker-arm/rocker-arm.obj"}) {
    PDEMESH_SHARED_OR_SKIP(path, rel);
    const TriangleMesh m = load_clean(path);
    DecimateOptions no_flips;
    no_flips.target_faces = 200;
    no_flips.flip_max_dihedral_deg = 0;
    // Only the flips of the finished base: no flips between levels and no tree moves, which
    // change the chosen vertices (tested below).
    no_flips.flip_between_levels = false;
    no_flips.move_within_trees = false;
    DecimateOptions flips = no_flips;
    flips.flip_max_dihedral_deg = 30;
    auto a = decimate(m, no_flips);
    auto b = decimate(m, flips);
    ASSERT_TRUE(a.ok() && b.ok()) << rel;
    EXPECT_EQ(a->quality_flips, 0u) << rel;
    EXPECT_GT(b->quality_flips, 0u) << rel;
    EXPECT_EQ(a->base_to_original, b->base_to_original) << rel;  // same vertices, only edges change
    EXPECT_GT(mean_quality(b->base_mesh), mean_quality(a->base_mesh) + 0.01) << rel;
    const MeshTopology ta = analyze_topology(a->base_mesh), tb = analyze_topology(b->base_mesh);
    EXPECT_EQ(tb.genus, ta.genus) << rel;
    EXPECT_EQ(tb.non_manifold_edges, 0u) << rel;
    EXPECT_EQ(tb.orientation_conflict_edges, 0u) << rel;
    EXPECT_EQ(tb.faces, ta.faces) << rel;
  }
}

// Flips between levels and tree moves raise the base faces' shape on real meshes while keeping the
// topology, the orientation against the original normals and a consistent forest; the moves only
// re-root trees, so every original vertex keeps the region (base vertex) it had without them.
TEST(DecimateShared, LevelFlipsAndTreeMovesRaiseBaseQualityAndKeepTheRegions) {
  for (const char* rel : {"original/stanford-bunny/bunny_hr.obj", "original/fandisk/fandisk.obj",
                          "original/rocker-arm/rocker-arm.obj"}) {
    PDEMESH_SHARED_OR_SKIP(path, rel);
    const TriangleMesh m = load_clean(path);
    DecimateOptions plain;
    plain.target_faces = 200;
    plain.flip_between_levels = false;
    plain.move_within_trees = false;
    DecimateOptions flipped = plain;
    flipped.flip_between_levels = true;
    DecimateOptions moved = flipped;
    moved.move_within_trees = true;
    auto a = decimate(m, plain);
    auto b = decimate(m, flipped);
    auto c = decimate(m, moved);
    ASSERT_TRUE(a.ok() && b.ok() && c.ok()) << rel;
    EXPECT_GT(b->level_flips, 0u) << rel;
    EXPECT_EQ(a->level_flips, 0u) << rel;
    EXPECT_EQ(b->tree_moves, 0u) << rel;
    EXPECT_GT(c->tree_moves, 0u) << rel;
    EXPECT_GT(mean_quality(b->base_mesh), mean_quality(a->base_mesh)) << rel;
    EXPECT_GT(mean_quality(c->base_mesh), mean_quality(b->base_mesh) + 0.05) << rel;
    expect_consistent_maps(m, *c);
    // Same regions: the moves change which original vertex stands for a base vertex, never
    // which base vertex an original vertex belongs to.
    EXPECT_EQ(c->forest_root_base, b->forest_root_base) << rel;
    EXPECT_NE(c->base_to_original, b->base_to_original) << rel;
    for (const DecimateResult* r : {&*b, &*c}) {
      const MeshTopology t = analyze_topology(r->base_mesh);
      EXPECT_EQ(t.genus, analyze_topology(m).genus) << rel;
      EXPECT_EQ(t.non_manifold_edges, 0u) << rel;
      EXPECT_EQ(t.orientation_conflict_edges, 0u) << rel;
      EXPECT_EQ(r->base_mesh.faces.size(), a->base_mesh.faces.size()) << rel;
      EXPECT_EQ(count_opposed_faces(m, *r), 0u) << rel;
      EXPECT_EQ(r->low_quality_faces, 0u) << rel;
    }
  }
}

// On a mesh with boundaries the moves leave the base boundary vertices where they are: a base
// boundary edge must keep following the original boundary chain between its ends.
// Flips between the levels rewire faces next to boundary vertices; the cached sweeps and the
// fixed boundary flags of the half-edge mesh must follow, or the base loses a boundary loop,
// gets a non-manifold edge or an inconsistent map.
TEST(DecimateShared, LevelFlipsKeepTheTopologyOfMeshesWithBoundaries) {
  for (const char* rel : {"original/camelhead/camelhead.off", "original/stanford-bunny/bun_zipper.ply"}) {
    PDEMESH_SHARED_OR_SKIP(path, rel);
    const TriangleMesh m = load_clean(path);
    const MeshTopology before = analyze_topology(m);
    ASSERT_GT(before.boundary_loops, 0u) << rel;
    DecimateOptions o;
    o.target_faces = 300;
    o.flip_between_levels = true;
    auto r = decimate(m, o);
    ASSERT_TRUE(r.ok()) << rel;
    EXPECT_GT(r->level_flips, 0u) << rel;
    expect_consistent_maps(m, *r);
    const MeshTopology after = analyze_topology(r->base_mesh);
    EXPECT_EQ(after.boundary_loops, before.boundary_loops) << rel;
    EXPECT_EQ(after.genus, before.genus) << rel;
    EXPECT_EQ(after.components, before.components) << rel;
    EXPECT_EQ(after.non_manifold_edges, 0u) << rel;
    EXPECT_EQ(after.non_manifold_vertices, 0u) << rel;
    EXPECT_EQ(after.orientation_conflict_edges, 0u) << rel;
    EXPECT_EQ(count_opposed_faces(m, *r), 0u) << rel;
  }
}

TEST(DecimateShared, TreeMovesKeepBoundaryBaseVertices) {
  PDEMESH_SHARED_OR_SKIP(path, "original/camelhead/camelhead.off");
  const TriangleMesh m = load_clean(path);
  DecimateOptions fixed;
  fixed.target_faces = 200;
  fixed.flip_between_levels = true;
  DecimateOptions moved = fixed;
  moved.move_within_trees = true;
  auto a = decimate(m, fixed);
  auto b = decimate(m, moved);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_GT(b->tree_moves, 0u);
  expect_consistent_maps(m, *b);
  std::map<std::pair<VertexId, VertexId>, int> uses;
  for (const Triangle& t : a->base_mesh.faces)
    for (int k = 0; k < 3; ++k) ++uses[{std::min(t[k], t[(k + 1) % 3]), std::max(t[k], t[(k + 1) % 3])}];
  std::size_t boundary_vertices = 0;
  for (const auto& [e, n] : uses) {
    if (n != 1) continue;
    for (VertexId x : {e.first, e.second}) {
      ++boundary_vertices;
      EXPECT_EQ(b->base_to_original[x], a->base_to_original[x]) << "boundary base vertex " << x << " moved";
    }
  }
  EXPECT_GT(boundary_vertices, 0u);
  EXPECT_EQ(analyze_topology(b->base_mesh).boundary_loops, analyze_topology(m).boundary_loops);
}

// A sheared planar grid whose diagonals all run the long way: with the target at the input size
// no collapse happens, and the flips before the first level only ever raise the worse Q of each
// pair, so the minimum and the mean rise, the faces stay up and the corners stay.
TEST(Decimate, LevelFlipsNeverLowerTheWorstQualityOfAFlatMesh) {
  TriangleMesh m = grid(6);
  for (Vec3& p : m.positions) p.x += 0.9 * p.y;
  // Every sheared square split along its long diagonal a-c (b-d is the short one).
  m.faces.clear();
  auto id = [](int i, int j) { return VertexId(j * 7 + i); };
  for (int j = 0; j < 6; ++j) {
    for (int i = 0; i < 6; ++i) {
      const VertexId a = id(i, j), b = id(i + 1, j), c = id(i + 1, j + 1), d = id(i, j + 1);
      m.faces.push_back({a, b, c});
      m.faces.push_back({a, c, d});
    }
  }
  double min_before = 1;
  for (const Triangle& t : m.faces)
    min_before =
        std::min(min_before, triangle_quality(m.positions[t[0]], m.positions[t[1]], m.positions[t[2]]));
  DecimateOptions o;
  o.target_faces = m.faces.size();
  o.flip_between_levels = true;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_EQ(r->collapses, 0u);
  EXPECT_GT(r->level_flips, 0u);
  EXPECT_EQ(r->base_mesh.faces.size(), m.faces.size());
  EXPECT_EQ(r->base_mesh.positions, m.positions);
  double min_after = 1;
  for (const Triangle& t : r->base_mesh.faces) {
    const auto& p = r->base_mesh.positions;
    min_after = std::min(min_after, triangle_quality(p[t[0]], p[t[1]], p[t[2]]));
    EXPECT_GT(triangle_normal_unnormalized(p[t[0]], p[t[1]], p[t[2]]).z, 0.0) << "a face flipped over";
  }
  EXPECT_GT(min_after, min_before);
  EXPECT_GT(mean_quality(r->base_mesh), mean_quality(m));
  const MeshTopology t = analyze_topology(r->base_mesh);
  EXPECT_EQ(t.boundary_loops, 1u);
  EXPECT_EQ(t.genus, std::optional<int>(0));
  EXPECT_EQ(t.non_manifold_edges, 0u);
}

// ---- split decimation (two halves on two threads, then the seam) ------------------------------

// Every structural promise of decimate() for a split run, and that it was split.
void expect_valid_split(const TriangleMesh& m, const DecimateResult& r, const DecimateOptions& o,
                        const char* what) {
  SCOPED_TRACE(what);
  EXPECT_EQ(r.halves, 2u);
  EXPECT_GT(r.seam_vertices, 0u);
  EXPECT_GE(r.seam_pass_faces, r.base_mesh.faces.size());
  expect_consistent_maps(m, r);
  const MeshTopology before = analyze_topology(m), after = analyze_topology(r.base_mesh);
  EXPECT_EQ(after.components, before.components);
  EXPECT_EQ(after.boundary_loops, before.boundary_loops);
  EXPECT_EQ(after.genus, before.genus);
  EXPECT_EQ(after.non_manifold_edges, 0u);
  EXPECT_EQ(after.non_manifold_vertices, 0u);
  EXPECT_EQ(after.orientation_conflict_edges, 0u);
  double worst_original = 1;
  for (const Triangle& f : m.faces)
    worst_original =
        std::min(worst_original, triangle_quality(m.positions[f[0]], m.positions[f[1]], m.positions[f[2]]));
  EXPECT_EQ(count_low_quality_new_faces(m, r, std::min(o.min_quality, worst_original)), 0u);
  EXPECT_EQ(count_opposed_faces(m, r), 0u);
}

// Real meshes split at any size (split_min_faces = 1): same topology, forest and rules as in one
// piece, the same default target (the split computes the genus from its halves), and a base of
// about the same shape.
TEST(DecimateShared, SplitDecimationKeepsTopologyForestAndShape) {
  struct Case {
    const char* path;
    std::size_t target;  // 0: the default
  };
  for (const Case c :
       {Case{"original/stanford-bunny/bunny_hr.obj", 200}, Case{"original/3holes/3holes.off", 0},
        Case{"original/camelhead/camelhead.off", 200}, Case{"original/stanford-bunny/bun_zipper.ply", 300}}) {
    PDEMESH_SHARED_OR_SKIP(path, c.path);
    const TriangleMesh m = load_clean(path);
    ASSERT_FALSE(m.faces.empty()) << c.path;
    DecimateOptions whole;
    whole.target_faces = c.target;
    whole.split_min_faces = 0;
    DecimateOptions split = whole;
    split.split_min_faces = 1;
    split.threads = 2;
    auto a = decimate(m, whole);
    auto b = decimate(m, split);
    ASSERT_TRUE(a.ok() && b.ok()) << c.path;
    EXPECT_EQ(a->halves, 1u);
    expect_valid_split(m, *b, split, c.path);
    EXPECT_EQ(b->target_faces, a->target_faces) << c.path;
    EXPECT_EQ(b->stop_reason, a->stop_reason) << c.path;
    if (a->stop_reason == "target_reached") {
      EXPECT_LE(b->base_mesh.faces.size(), b->target_faces) << c.path;
      EXPECT_GE(b->base_mesh.faces.size() + 2, b->target_faces) << c.path;
    }
    // Another order of collapses gives another base: mean Q moves by a few hundredths either way
    // (scale 16 in decimate.cpp: bunny_hr 0.711 -> 0.732, camelhead 0.603 -> 0.577).
    EXPECT_GT(mean_quality(b->base_mesh), mean_quality(a->base_mesh) - 0.05) << c.path;
    std::cout << c.path << ": whole " << a->base_mesh.faces.size() << " faces mean Q "
              << mean_quality(a->base_mesh) << ", split " << b->base_mesh.faces.size() << " faces mean Q "
              << mean_quality(b->base_mesh) << " (" << b->seam_vertices << " seam vertices, seam pass from "
              << b->seam_pass_faces << " faces)\n";
  }
}

// A monkey saddle z = 10 r^3 cos(3 theta) over a disk: the cut (at the median height, z being the
// longest axis) passes the centre six times, so each half sees three separate fans there and must
// give it one vertex per fan; the result is still one manifold disk.
TEST(Decimate, SplitAtAVertexTheCutPassesSeveralTimes) {
  constexpr int kSectors = 24, kRings = 12;
  TriangleMesh m;
  m.positions.push_back({0, 0, 0});
  for (int r = 1; r <= kRings; ++r) {
    for (int s = 0; s < kSectors; ++s) {
      const double rho = double(r) / kRings, theta = 2 * 3.14159265358979323846 * s / kSectors;
      m.positions.push_back(
          {rho * std::cos(theta), rho * std::sin(theta), 10 * rho * rho * rho * std::cos(3 * theta)});
    }
  }
  auto at = [&](int r, int s) { return VertexId(r == 0 ? 0 : 1 + (r - 1) * kSectors + (s % kSectors)); };
  for (int s = 0; s < kSectors; ++s) m.faces.push_back({at(0, 0), at(1, s), at(1, s + 1)});
  for (int r = 1; r < kRings; ++r) {
    for (int s = 0; s < kSectors; ++s) {
      m.faces.push_back({at(r, s), at(r + 1, s), at(r + 1, s + 1)});
      m.faces.push_back({at(r, s), at(r + 1, s + 1), at(r, s + 1)});
    }
  }
  // The centre's faces alternate sides of the median centroid height: six sign changes around it.
  std::vector<double> keys;
  for (const Triangle& t : m.faces)
    keys.push_back(m.positions[t[0]].z + m.positions[t[1]].z + m.positions[t[2]].z);
  std::vector<double> sorted = keys;
  std::sort(sorted.begin(), sorted.end());
  const double median = sorted[sorted.size() / 2];
  int changes = 0;
  for (int s = 0; s < kSectors; ++s) changes += (keys[s] < median) != (keys[(s + 1) % kSectors] < median);
  ASSERT_EQ(changes, 6);
  DecimateOptions o;
  o.target_faces = 60;
  o.split_min_faces = 1;
  o.threads = 2;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok()) << r.error().code;
  expect_valid_split(m, *r, o, "monkey saddle");
  EXPECT_LT(r->base_mesh.faces.size(), m.faces.size() / 2);
}

// Two components, one on each side of the cut: each keeps its share of the target as in one piece.
TEST(Decimate, SplitKeepsEveryComponentsShare) {
  VertexId shift = 0;
  const TriangleMesh m = two_grids(shift);
  DecimateOptions o;
  o.target_faces = 100;
  o.split_min_faces = 1;
  o.threads = 2;
  auto r = decimate(m, o);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->halves, 2u);
  const auto [small, large] = faces_per_grid(m, shift, *r);
  EXPECT_GT(small, 0u);
  EXPECT_LE(small, 21u);
  EXPECT_LE(large, 81u);
  EXPECT_GE(small + large,
            98u);  // a boundary collapse removes 1 face, an interior one 2: each may end 1 below
}

}  // namespace
}  // namespace pdemesh
