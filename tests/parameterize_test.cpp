// Mean value parameterization and its inverse map (core/parameterize.h).
#include "core/parameterize.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <thread>

#include "tests/disk_patches.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

namespace pt = parameter_triangle;

// Linear precision: mean value coordinates reproduce affine functions exactly, so on a planar
// patch the error is only the solver's rounding (~1e-15 for these sizes). 1e-12 leaves margin.
constexpr double kExact = 1e-12;

// A planar (or height-field) triangle A, B, C triangulated as a regular n-grid whose vertices are
// jittered within the plane (boundary vertices only along their side), so the mean value weights
// are far from uniform. Keeps each vertex's barycentric coordinates w.r.t. A, B, C.
struct GridPatch {
  PatchDisk disk;
  std::vector<std::array<double, 3>> bary;
  Vec3 a, b, c;
};

VertexId grid_id(int n, int i, int j) {
  // Row j has n + 1 - j vertices.
  int id = 0;
  for (int r = 0; r < j; ++r) id += n + 1 - r;
  return static_cast<VertexId>(id + i);
}

GridPatch make_grid(int n, Vec3 a, Vec3 b, Vec3 c, double jitter, unsigned seed, double height = 0.0) {
  GridPatch g;
  g.a = a;
  g.b = b;
  g.c = c;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double h = 1.0 / n;
  const Vec3 normal = normalized(cross(b - a, c - a));
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i + j <= n; ++i) {
      double bi = i * h, bj = j * h;
      const bool side0 = j == 0, side1 = i + j == n, side2 = i == 0;
      const bool corner = (side0 && side1) || (side1 && side2) || (side2 && side0);
      if (!corner) {
        if (side0)
          bi += jitter * h * u(rng);
        else if (side2)
          bj += jitter * h * u(rng);
        else if (side1) {
          const double t = jitter * h * u(rng);
          bi += t;
          bj -= t;
        } else {
          bi += jitter * h * u(rng);
          bj += jitter * h * u(rng);
        }
      }
      const std::array<double, 3> w = {1.0 - bi - bj, bi, bj};
      g.bary.push_back(w);
      Vec3 p = a * w[0] + b * w[1] + c * w[2];
      // Optional bump that vanishes on the boundary keeps the sides straight but the patch curved.
      p += normal * (height * 27.0 * w[0] * w[1] * w[2]);
      g.disk.positions.push_back(p);
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i + j < n; ++i) {
      g.disk.faces.push_back({grid_id(n, i, j), grid_id(n, i + 1, j), grid_id(n, i, j + 1)});
      if (i + j + 1 < n) {
        g.disk.faces.push_back({grid_id(n, i + 1, j), grid_id(n, i + 1, j + 1), grid_id(n, i, j + 1)});
      }
    }
  }
  for (int i = 0; i <= n; ++i) g.disk.sides[0].push_back(grid_id(n, i, 0));
  for (int j = 0; j <= n; ++j) g.disk.sides[1].push_back(grid_id(n, n - j, j));
  for (int j = n; j >= 0; --j) g.disk.sides[2].push_back(grid_id(n, 0, j));
  return g;
}

// A general (non-equilateral) triangle in a tilted plane: the map to the parameter triangle is
// affine but not a similarity.
GridPatch tilted_grid(int n, double jitter, unsigned seed) {
  const Vec3 e1 = normalized(Vec3{1, 2, -0.5});
  const Vec3 e2 = normalized(cross(Vec3{0.3, -1, 2}, e1));
  const Vec3 a{0.3, -1, 2};
  return make_grid(n, a, a + e1 * 2.0, a + e1 * 0.5 + e2 * 1.3, jitter, seed);
}

Vec2 affine_uv(const std::array<double, 3>& w) { return pt::from_barycentric(w); }

double dist2d(Vec2 p, Vec2 q) { return std::hypot(p.x - q.x, p.y - q.y); }

TEST(Parameterize, LinearPrecisionOnPlanarPatch) {
  const GridPatch g = tilted_grid(12, 0.3, 7);
  ParameterizeOptions direct;
  direct.iterative_min_unknowns = 0;
  auto result = parameterize_patch(g.disk, direct);
  ASSERT_TRUE(result.ok()) << result.error().code;
  const auto& p = *result;
  EXPECT_EQ(p.solver, ParameterSolver::sparse_lu);
  EXPECT_EQ(p.edges_split, 0u);
  EXPECT_EQ(p.faces_split, 0u);
  EXPECT_EQ(p.interior_vertices, static_cast<std::size_t>(11 * 10 / 2));
  EXPECT_EQ(p.inverted_triangles, 0u);
  EXPECT_EQ(p.degenerate_triangles, 0u);
  ASSERT_EQ(p.uv.size(), g.bary.size());
  double worst = 0;
  for (std::size_t v = 0; v < g.bary.size(); ++v) {
    worst = std::max(worst, dist2d(p.uv[v], affine_uv(g.bary[v])));
  }
  EXPECT_LT(worst, kExact);
}

TEST(Parameterize, LinearPrecisionWithIterativeSolver) {
  const GridPatch g = tilted_grid(30, 0.3, 11);
  auto result = parameterize_patch(g.disk);
  ASSERT_TRUE(result.ok()) << result.error().code;
  EXPECT_EQ(result->solver, ParameterSolver::bicgstab);
  EXPECT_FALSE(result->iterative_fell_back);
  double worst = 0;
  for (std::size_t v = 0; v < g.bary.size(); ++v) {
    worst = std::max(worst, dist2d(result->uv[v], affine_uv(g.bary[v])));
  }
  EXPECT_LT(worst, kExact);
}

TEST(Parameterize, BoundaryFollowsGivenFractionsAndCorners) {
  GridPatch g = tilted_grid(6, 0.0, 1);
  // Deliberately not the arc length: the side must follow what it is given.
  for (int s = 0; s < 3; ++s) {
    const std::size_t m = g.disk.sides[s].size();
    auto& f = g.disk.side_fractions[s];
    for (std::size_t i = 0; i < m; ++i) {
      const double t = static_cast<double>(i) / static_cast<double>(m - 1);
      f.push_back(t * t);
    }
  }
  auto result = parameterize_patch(g.disk);
  ASSERT_TRUE(result.ok()) << result.error().code;
  for (int s = 0; s < 3; ++s) {
    const auto& side = g.disk.sides[s];
    EXPECT_EQ(result->uv[side.front()], pt::kCorners[s]);
    EXPECT_EQ(result->uv[side.back()], pt::kCorners[(s + 1) % 3]);
    for (std::size_t i = 0; i < side.size(); ++i) {
      EXPECT_LT(dist2d(result->uv[side[i]], pt::side_point(s, g.disk.side_fractions[s][i])), 1e-15);
    }
  }
  EXPECT_EQ(result->inverted_triangles, 0u);
}

TEST(Parameterize, PatchWithoutInteriorVertices) {
  const GridPatch g = make_grid(2, {0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 0.0, 1);
  auto result = parameterize_patch(g.disk);
  ASSERT_TRUE(result.ok()) << result.error().code;
  EXPECT_EQ(result->interior_vertices, 0u);
  EXPECT_EQ(result->solver, ParameterSolver::none);
  EXPECT_EQ(result->inverted_triangles + result->degenerate_triangles, 0u);
  for (std::size_t v = 0; v < g.bary.size(); ++v) {
    EXPECT_LT(dist2d(result->uv[v], affine_uv(g.bary[v])), 1e-15);
  }
}

// Replaces the three faces around side-0 vertex v(2, 0) by a fan from v(1, 0), which creates the
// interior chord v(1, 0)-v(3, 0) between two vertices of side 0 and the face (v10, v20, v30) with
// all three vertices on side 0.
PatchDisk with_side_chord(GridPatch g, int n) {
  const VertexId b1 = grid_id(n, 1, 0), b2 = grid_id(n, 2, 0), b3 = grid_id(n, 3, 0);
  const VertexId v11 = grid_id(n, 1, 1), v21 = grid_id(n, 2, 1);
  auto& faces = g.disk.faces;
  std::erase_if(faces, [&](const Triangle& t) { return std::find(t.begin(), t.end(), b2) != t.end(); });
  faces.push_back({b1, b2, b3});
  faces.push_back({b1, b3, v21});
  faces.push_back({b1, v21, v11});
  return g.disk;
}

TEST(Parameterize, ChordOnOneSideIsSplitAndNothingDegenerates) {
  const int n = 8;
  // Curved patch: the chord's midpoint must get a proper 3D 1-ring.
  const GridPatch g = make_grid(n, {-1, -0.6, 0}, {1, -0.6, 0}, {0, 1.2, 0}, 0.2, 3, 0.4);
  // Side 0 must be curved in 3D, or the face (b1, b2, b3) is already flat; bend it.
  GridPatch bent = g;
  for (VertexId v : bent.disk.sides[0]) {
    const Vec3 p = bent.disk.positions[v];
    bent.disk.positions[v].z += 0.3 * (1.0 - p.x * p.x);
  }
  const PatchDisk chord = with_side_chord(bent, n);

  ParameterizeOptions no_split;
  no_split.split_degenerate = false;
  auto unsplit = parameterize_patch(chord, no_split);
  ASSERT_TRUE(unsplit.ok()) << unsplit.error().code;
  EXPECT_EQ(unsplit->edges_split, 0u);
  EXPECT_GE(unsplit->degenerate_triangles, 1u) << "the face on one side maps onto a segment";

  auto result = parameterize_patch(chord);
  ASSERT_TRUE(result.ok()) << result.error().code;
  EXPECT_EQ(result->edges_split, 1u);
  EXPECT_EQ(result->faces_split, 0u);
  EXPECT_EQ(result->faces.size(), chord.faces.size() + 2);
  EXPECT_EQ(result->positions.size(), chord.positions.size() + 1);
  EXPECT_EQ(result->source_vertex.back(), kInvalidId);
  EXPECT_EQ(result->degenerate_triangles, 0u);
  EXPECT_EQ(result->inverted_triangles, 0u);
  // The inserted vertex is the chord's midpoint and lies strictly inside the triangle.
  const VertexId m = static_cast<VertexId>(chord.positions.size());
  const Vec3 expected = (chord.positions[grid_id(n, 1, 0)] + chord.positions[grid_id(n, 3, 0)]) * 0.5;
  EXPECT_LT(distance(result->positions[m], expected), 1e-15);
  const auto b = pt::to_barycentric(result->uv[m]);
  EXPECT_GT(std::min({b[0], b[1], b[2]}), 1e-6);
}

TEST(Parameterize, CornerToCornerChordIsSplit) {
  // Quad-like patch whose only interior edge joins corners 0 and 1 (both on side 0).
  PatchDisk d;
  d.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, 0.9, 0}, {0.5, -0.5, 0.2}};
  // corners: 0 -> 1 along side 0 via vertex 3 (below), side 1: 1 -> 2, side 2: 2 -> 0.
  d.faces = {{0, 1, 2}, {0, 3, 1}};
  d.sides = {std::vector<VertexId>{0, 3, 1}, std::vector<VertexId>{1, 2}, std::vector<VertexId>{2, 0}};
  auto result = parameterize_patch(d);
  ASSERT_TRUE(result.ok()) << result.error().code;
  EXPECT_EQ(result->edges_split, 1u);
  EXPECT_EQ(result->interior_vertices, 1u);
  EXPECT_EQ(result->inverted_triangles, 0u);
  EXPECT_EQ(result->degenerate_triangles, 0u);
}

TEST(Parameterize, StraightAngleNeedleStaysNearlyAffine) {
  const int n = 6;
  GridPatch g = tilted_grid(n, 0.0, 5);
  // Interior vertex v(2, 2) moved onto its neighbours' edge v(1, 2)-v(2, 1): a zero-area face
  // with a straight angle (tan(pi / 2) would be infinite without the clamp).
  const VertexId v = grid_id(n, 2, 2);
  g.disk.positions[v] = (g.disk.positions[grid_id(n, 1, 2)] + g.disk.positions[grid_id(n, 2, 1)]) * 0.5;
  g.bary[v] = {1.0 - 3.0 / n, 1.5 / n, 1.5 / n};
  auto result = parameterize_patch(g.disk);
  ASSERT_TRUE(result.ok()) << result.error().code;
  // The clamped angle perturbs linear precision only slightly.
  for (std::size_t k = 0; k < g.bary.size(); ++k) {
    EXPECT_LT(dist2d(result->uv[k], affine_uv(g.bary[k])), 1e-6) << "vertex " << k;
  }
  // Only the flattened face may be flagged.
  EXPECT_LE(result->inverted_triangles + result->degenerate_triangles, 1u);
}

TEST(Parameterize, CoincidentVerticesStayFinite) {
  const int n = 6;
  GridPatch g = tilted_grid(n, 0.2, 8);
  // Split interior edge v(2, 2)-v(3, 2) at its first end: vertex w coincides with v(2, 2), so two
  // faces have zero area and the edge v-w zero length.
  PatchDisk& d = g.disk;
  const VertexId v = grid_id(n, 2, 2), u = grid_id(n, 3, 2);
  const auto w = static_cast<VertexId>(d.positions.size());
  d.positions.push_back(d.positions[v]);
  const std::size_t face_count = d.faces.size();
  int split = 0;
  for (std::size_t f = 0; f < face_count; ++f) {
    for (int k = 0; k < 3; ++k) {
      Triangle t = d.faces[f];
      const VertexId a = t[k], b = t[(k + 1) % 3], c = t[(k + 2) % 3];
      if ((a == v && b == u) || (a == u && b == v)) {
        d.faces[f] = {a, w, c};
        d.faces.push_back({w, b, c});
        ++split;
        break;
      }
    }
  }
  ASSERT_EQ(split, 2);
  auto result = parameterize_patch(d);
  ASSERT_TRUE(result.ok()) << result.error().code;
  for (const Vec2& q : result->uv) {
    ASSERT_TRUE(std::isfinite(q.x) && std::isfinite(q.y));
  }
  EXPECT_EQ(result->uniform_weight_rows, 0u);
  // Only the faces around w may be flagged.
  EXPECT_LE(result->inverted_triangles + result->degenerate_triangles, 4u);
}

TEST(Parameterize, InputErrorsHaveCodes) {
  const GridPatch g = tilted_grid(4, 0.0, 1);
  {
    PatchDisk d = g.disk;
    for (auto& t : d.faces) std::swap(t[1], t[2]);
    auto r = parameterize_patch(d);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "patch_orientation_mismatch");
  }
  {
    PatchDisk d = g.disk;
    d.sides[0].erase(d.sides[0].begin() + 1);
    auto r = parameterize_patch(d);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "patch_sides_mismatch");
  }
  {
    PatchDisk d = g.disk;
    d.faces.push_back({0, 1, 99});
    auto r = parameterize_patch(d);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "patch_bad_vertex_id");
  }
  {
    PatchDisk d = g.disk;
    d.side_fractions[1] = {0.0, 0.5, 0.25, 0.7, 1.0};
    auto r = parameterize_patch(d);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "patch_bad_side_fractions");
  }
  {
    PatchDisk d = g.disk;
    d.faces.erase(d.faces.begin() + 5);  // an interior hole: boundary edges off the sides
    auto r = parameterize_patch(d);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "patch_sides_mismatch");
  }
}

TEST(Locate, InverseOfPlanarPatchIsTheAffineMap) {
  const GridPatch g = tilted_grid(10, 0.3, 21);
  auto result = parameterize_patch(g.disk);
  ASSERT_TRUE(result.ok());
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double diag = distance(g.a, g.b) + distance(g.b, g.c);
  for (int k = 0; k < 2000; ++k) {
    double b1 = u(rng), b2 = u(rng);
    if (b1 + b2 > 1) {
      b1 = 1 - b1;
      b2 = 1 - b2;
    }
    const std::array<double, 3> w = {1 - b1 - b2, b1, b2};
    const auto loc = result->locate(pt::from_barycentric(w));
    ASSERT_TRUE(loc.found());
    const Vec3 expected = g.a * w[0] + g.b * w[1] + g.c * w[2];
    EXPECT_LT(distance(loc.position, expected), kExact * diag);
    EXPECT_EQ(loc.snapped_distance, 0.0);
    EXPECT_NEAR(loc.barycentric[0] + loc.barycentric[1] + loc.barycentric[2], 1.0, 1e-15);
    // Through the input patch's own face and barycentric coordinates: the same point.
    const Triangle& f = g.disk.faces[loc.source_face];
    const Vec3 again = g.disk.positions[f[0]] * loc.source_barycentric[0] +
                       g.disk.positions[f[1]] * loc.source_barycentric[1] +
                       g.disk.positions[f[2]] * loc.source_barycentric[2];
    EXPECT_LT(distance(again, expected), kExact * diag);
  }
}

TEST(Locate, BoundaryCornersAndTinyExcursionsSnap) {
  const GridPatch g = tilted_grid(8, 0.3, 2);
  auto result = parameterize_patch(g.disk);
  ASSERT_TRUE(result.ok());
  for (int s = 0; s < 3; ++s) {
    const auto corner = result->locate(pt::kCorners[s]);
    ASSERT_TRUE(corner.found());
    const Vec3 expected = s == 0 ? g.a : (s == 1 ? g.b : g.c);
    EXPECT_LT(distance(corner.position, expected), 1e-15);
    // Slightly beyond the corner and beyond the middle of the side, outward.
    const Vec2 outward = pt::kCorners[s] * (1.0 + 1e-11);
    EXPECT_TRUE(result->locate(outward).found());
    const Vec2 side_mid = pt::side_point(s, 0.37);
    const Vec2 side_out = side_mid * (1.0 + 1e-11);
    const auto snapped = result->locate(side_out);
    ASSERT_TRUE(snapped.found());
    EXPECT_GT(snapped.snapped_distance, 0.0);
    const auto on_side = result->locate(side_mid);
    ASSERT_TRUE(on_side.found());
    EXPECT_LT(distance(snapped.position, on_side.position), 1e-9);
    // Far outside: refused.
    EXPECT_FALSE(result->locate(side_mid * 1.01).found());
  }
}

TEST(Locate, EveryVertexMapsBackToItsPosition) {
  const int n = 8;
  const GridPatch g = make_grid(n, {-1, -0.6, 0}, {1, -0.6, 0}, {0, 1.2, 0}, 0.25, 9, 0.5);
  const PatchDisk chord = with_side_chord(g, n);
  auto result = parameterize_patch(chord);
  ASSERT_TRUE(result.ok());
  for (std::size_t v = 0; v < result->positions.size(); ++v) {
    const auto loc = result->locate(result->uv[v]);
    ASSERT_TRUE(loc.found());
    EXPECT_LT(distance(loc.position, result->positions[v]), kExact * 2.0);
  }
}

// A strip of n sheared slivers, each reaching across the whole uv box (a patch winding around
// its neighbours maps like this): with about one cell per face every face's bounding box covers
// about half the grid, 2 n^2 cell entries in all, 5e9 here. The locator used to count them in 32
// bits, allocate the wrapped count and write past it (2CylinderEngine.glb segfaulted so); its grid
// now gets coarser instead, and still finds what a scan of every face finds.
TEST(Locate, SliversAcrossTheWholePatchStillLocate) {
  const int n = 50000;
  PatchParameterization p;
  for (int i = 0; i <= n; ++i) {
    const double x = static_cast<double>(i) / n;
    p.uv.push_back({x, 0.0});
    p.uv.push_back({x + 1.0, 1.0});
  }
  for (const Vec2& q : p.uv) p.positions.push_back({q.x, q.y, 0.0});
  for (int i = 0; i < n; ++i) {
    const auto a = static_cast<VertexId>(2 * i), b = a + 1, a2 = a + 2, b2 = a + 3;
    p.faces.push_back({a, a2, b2});
    p.faces.push_back({a, b2, b});
  }
  p.source_face.resize(p.faces.size());
  for (std::size_t f = 0; f < p.faces.size(); ++f) p.source_face[f] = static_cast<FaceId>(f);
  p.corner_in_source.assign(p.faces.size(), {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}});
  p.build_locator(1e-9);

  // The first face (in face order) whose barycentric coordinates are all >= 0, as locate() decides.
  auto first_containing = [&](Vec2 q) {
    for (std::size_t f = 0; f < p.faces.size(); ++f) {
      const Vec2 a = p.uv[p.faces[f][0]], b = p.uv[p.faces[f][1]], c = p.uv[p.faces[f][2]];
      const double doubled = cross(b - a, c - a);
      const double l0 = cross(b - q, c - q) / doubled, l1 = cross(c - q, a - q) / doubled;
      if (l0 >= 0 && l1 >= 0 && 1.0 - l0 - l1 >= 0) return static_cast<FaceId>(f);
    }
    return kInvalidId;
  };
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    const double y = u(rng);
    const Vec2 q{y + u(rng), y};  // inside the strip
    const auto loc = p.locate(q);
    ASSERT_TRUE(loc.found());
    EXPECT_EQ(loc.face, first_containing(q));
    EXPECT_EQ(loc.snapped_distance, 0.0);
    // A sliver's barycentric coordinates carry the rounding times its aspect ratio (~1e5).
    EXPECT_LT(distance(loc.position, Vec3{q.x, q.y, 0.0}), 1e-9);
  }
  EXPECT_TRUE(p.locate({0.0, 0.0}).found());
  EXPECT_TRUE(p.locate({2.0, 1.0}).found());
  EXPECT_FALSE(p.locate({1.5, 0.1}).found());  // beyond the strip's right edge
  EXPECT_FALSE(p.locate({1e300, -1e300}).found());
}

// build_locator is public: data it cannot index must leave it empty, not read out of bounds.
TEST(Locate, BadLocatorInputIsNotFoundInsteadOfOutOfBounds) {
  PatchParameterization p;
  p.uv = {{0, 0}, {1, 0}, {0, 1}, {1, 1}};
  p.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  p.faces = {{0, 1, 2}, {1, 3, 2}};
  p.source_face = {0, 1};
  p.corner_in_source.assign(2, {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}});
  p.build_locator(1e-9);
  ASSERT_TRUE(p.locate({0.75, 0.75}).found());

  // A corner that is not finite takes its face out of the grid; the other still locates.
  p.uv[3] = {std::nan(""), 1};
  p.build_locator(1e-9);
  EXPECT_FALSE(p.locate({0.75, 0.75}).found());
  EXPECT_TRUE(p.locate({0.25, 0.25}).found());

  p.uv[3] = {1, 1};
  p.faces.push_back({0, 2, 7});  // vertex 7 does not exist
  p.source_face.push_back(2);
  p.corner_in_source.push_back({{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}});
  p.build_locator(1e-9);
  EXPECT_FALSE(p.locate({0.25, 0.25}).found());
}

TEST(Parameterize, TwoThreadsGiveIdenticalResults) {
  const GridPatch g = tilted_grid(20, 0.3, 4);
  Result<PatchParameterization> r1 = make_error(ErrorKind::internal, "unset", "");
  Result<PatchParameterization> r2 = make_error(ErrorKind::internal, "unset", "");
  std::thread t1([&] { r1 = parameterize_patch(g.disk); });
  std::thread t2([&] { r2 = parameterize_patch(g.disk); });
  t1.join();
  t2.join();
  ASSERT_TRUE(r1.ok() && r2.ok());
  ASSERT_EQ(r1->uv.size(), r2->uv.size());
  for (std::size_t v = 0; v < r1->uv.size(); ++v) EXPECT_EQ(r1->uv[v], r2->uv[v]);
}

// ---- real meshes: disks grown on the surface, boundary split into three sides ----

class RealDisks : public ::testing::TestWithParam<const char*> {};

TEST_P(RealDisks, BijectiveAndInverseExact) {
  PDEMESH_SHARED_OR_SKIP(path, GetParam());
  auto mesh = test::load_clean_mesh(path);
  ASSERT_TRUE(mesh.ok()) << mesh.error().code;
  const auto disks = test::grow_disks(*mesh, 12, 300, 1234);
  ASSERT_GE(disks.size(), 8u);
  std::size_t splits = 0;
  for (const PatchDisk& disk : disks) {
    auto result = parameterize_patch(disk);
    ASSERT_TRUE(result.ok()) << result.error().code;
    EXPECT_EQ(result->inverted_triangles, 0u);
    EXPECT_EQ(result->degenerate_triangles, 0u);
    splits += result->edges_split + result->faces_split;
    Vec3 lo = disk.positions[0], hi = lo;
    for (const Vec3& p : disk.positions) {
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], p[k]);
        hi[k] = std::max(hi[k], p[k]);
      }
    }
    const double diag = distance(lo, hi);
    for (std::size_t v = 0; v < result->positions.size(); ++v) {
      const auto loc = result->locate(result->uv[v]);
      ASSERT_TRUE(loc.found());
      EXPECT_LT(distance(loc.position, result->positions[v]), kExact * diag);
    }
  }
  // Disks grown face by face have ears (a face with two boundary edges), whose third edge is a
  // chord between two vertices of one side: the split rule must have run on real data too.
  EXPECT_GT(splits, 0u);
  RecordProperty("splits", static_cast<int>(splits));
}

INSTANTIATE_TEST_SUITE_P(SharedData, RealDisks,
                         ::testing::Values("original/stanford-bunny/bunny_hr.obj",
                                           "original/fandisk/fandisk.obj",
                                           "original/camelhead/camelhead.off"));

}  // namespace
}  // namespace pdemesh
