// Level metrics (core/metrics.h): exact answers on hand-built meshes, analytic bounds on spheres,
// and properties on a real mesh.
#include "core/metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>

#include "tests/disk_patches.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

// Distances computed by projection of a point onto a triangle carry rounding of ~1e-16 times the
// coordinates; 1e-12 (relative to the mesh size, ~1) leaves a wide margin and still catches any
// real error.
constexpr double kExact = 1e-12;

using test::icosphere;

TriangleMesh square(double z, double size = 1.0, double offset = 0.0) {
  TriangleMesh m;
  m.positions = {{offset, offset, z},
                 {offset + size, offset, z},
                 {offset + size, offset + size, z},
                 {offset, offset + size, z}};
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

// 1 - (smallest distance from the centre to a face plane): how far an inscribed mesh dips below
// the unit sphere (attained at the face's circumcentre, inside these near-equilateral faces).
double inscribed_gap(const TriangleMesh& m) {
  double gap = 0;
  for (const Triangle& f : m.faces) {
    const Vec3 &a = m.positions[f[0]], &b = m.positions[f[1]], &c = m.positions[f[2]];
    const Vec3 n = normalized(cross(b - a, c - a));
    gap = std::max(gap, 1.0 - std::abs(dot(n, a)));
  }
  return gap;
}

TEST(SurfaceDistance, MeshToItselfIsZero) {
  const TriangleMesh sphere = icosphere(3);
  const SurfaceDistance ref(sphere);
  auto r = ref.measure(sphere);
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_LT(r->distance.hausdorff, kExact);
  EXPECT_LT(r->distance.rms, kExact);
  EXPECT_EQ(r->distance.forward_samples, MetricsOptions{}.samples_per_side);
  EXPECT_EQ(r->distance.forward_vertices, sphere.positions.size());
  EXPECT_EQ(r->distance.backward_samples, r->distance.forward_samples);
  EXPECT_EQ(r->distance.backward_vertices, sphere.positions.size());
  EXPECT_LT(r->normals.max_degrees, 1e-4);
  EXPECT_EQ(r->normals.faces_measured, sphere.faces.size());
}

TEST(SurfaceDistance, ShiftedSquareIsAtExactlyTheShift) {
  const double d = 0.125;
  const SurfaceDistance ref(square(0.0));
  auto r = ref.measure(square(d));
  ASSERT_TRUE(r.ok()) << r.error().code;
  EXPECT_NEAR(r->distance.hausdorff, d, kExact);
  EXPECT_NEAR(r->distance.rms, d, kExact);
  EXPECT_NEAR(r->distance.forward_max, d, kExact);
  EXPECT_NEAR(r->distance.backward_max, d, kExact);
  EXPECT_NEAR(r->distance.forward_rms, d, kExact);
  EXPECT_NEAR(r->distance.backward_rms, d, kExact);
  EXPECT_NEAR(ref.reference_diagonal(), std::sqrt(2.0), 1e-15);
  EXPECT_NEAR(r->distance.hausdorff_percent, 100.0 * d / std::sqrt(2.0), 1e-10);
  EXPECT_NEAR(r->distance.rms_percent, 100.0 * d / std::sqrt(2.0), 1e-10);
  EXPECT_NEAR(r->normals.max_degrees, 0.0, 1e-6);
}

TEST(SurfaceDistance, OneSidedMaximaDifferForASmallPatch) {
  // A small square 0.25 above the middle of a large one: every point of the small one is 0.25
  // away (forward), but the large square's far corners are farther from the small one (backward).
  const SurfaceDistance ref(square(0.0, 4.0, 0.0));
  auto r = ref.measure(square(0.25, 1.0, 1.5));
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->distance.forward_max, 0.25, kExact);
  // Corner (0, 0, 0) to the small square's nearest point (1.5, 1.5, 0.25).
  const double corner = std::sqrt(1.5 * 1.5 * 2 + 0.25 * 0.25);
  EXPECT_NEAR(r->distance.backward_max, corner, kExact);  // the corner is a vertex: sampled
  EXPECT_NEAR(r->distance.hausdorff, corner, kExact);
  EXPECT_GT(r->distance.backward_rms, r->distance.forward_rms);
}

TEST(SurfaceDistance, CoarseSphereAgainstFineSphereWithinChordBound) {
  const TriangleMesh coarse = icosphere(2), fine = icosphere(5);
  const double gap_coarse = inscribed_gap(coarse), gap_fine = inscribed_gap(fine);
  ASSERT_GT(gap_coarse, 10 * gap_fine);
  const SurfaceDistance ref(fine);
  auto r = ref.measure(coarse);
  ASSERT_TRUE(r.ok());
  // Both meshes lie between radius 1 - gap and 1, so radially matched points are at most
  // gap_coarse apart; the coarse mesh's deepest point is at least gap_coarse - gap_fine away.
  EXPECT_LE(r->distance.hausdorff, gap_coarse * (1 + 1e-9));
  EXPECT_GE(r->distance.hausdorff, 0.95 * (gap_coarse - gap_fine));
  EXPECT_GT(r->distance.rms, 0.1 * gap_coarse);
  EXPECT_LT(r->distance.rms, r->distance.hausdorff);
  // Face normals of the coarse sphere vs the fine one: within the angle subtended by a coarse
  // face (its circumradius on the unit sphere, ~0.16 rad for level 2).
  EXPECT_GT(r->normals.mean_degrees, 0.5);
  EXPECT_LT(r->normals.max_degrees, 15.0);
}

// icosphere(2)'s vertices are vertices of icosphere(4) (subdivision keeps them), so they lie on the
// reference: skipping their forward bound (the pipeline's surface fit) measures the same figures
// without those queries.
TEST(SurfaceDistance, CandidateVerticesOnTheReferenceNeedNoForwardBound) {
  const TriangleMesh coarse = icosphere(2), fine = icosphere(4);
  const SurfaceDistance ref(fine);
  MetricsOptions all, skip;
  skip.candidate_vertices_on_reference = true;
  auto a = ref.measure(coarse, all);
  auto b = ref.measure(coarse, skip);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->distance.forward_vertices, coarse.vertex_count());
  EXPECT_EQ(b->distance.forward_vertices, 0u);
  EXPECT_EQ(b->distance.backward_vertices, a->distance.backward_vertices);
  EXPECT_EQ(a->distance.forward_max, b->distance.forward_max);
  EXPECT_EQ(a->distance.hausdorff, b->distance.hausdorff);
  EXPECT_EQ(a->distance.rms, b->distance.rms);
}

TEST(SurfaceDistance, ThreadCountDoesNotChangeTheSamples) {
  const TriangleMesh coarse = icosphere(2), fine = icosphere(4);
  const SurfaceDistance ref(fine);
  MetricsOptions one;
  one.threads = 1;
  auto r1 = ref.measure(coarse, one);
  auto r2 = ref.measure(coarse);
  ASSERT_TRUE(r1.ok() && r2.ok());
  EXPECT_EQ(r1->distance.hausdorff, r2->distance.hausdorff);
  EXPECT_NEAR(r1->distance.rms, r2->distance.rms, 1e-14);
  EXPECT_EQ(r1->normals.max_degrees, r2->normals.max_degrees);
  MetricsOptions other_seed;
  other_seed.seed = 99;
  auto r3 = ref.measure(coarse, other_seed);
  ASSERT_TRUE(r3.ok());
  EXPECT_NE(r1->distance.rms, r3->distance.rms);
}

// Reference-free distance from p to triangle (a, b, c), written differently from the library
// (plane projection when it falls inside, else the nearest of the three edges).
double brute_triangle_distance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  auto segment = [&](const Vec3& u, const Vec3& v) {
    const Vec3 d = v - u;
    const double t = std::clamp(dot(p - u, d) / dot(d, d), 0.0, 1.0);
    return norm(p - (u + d * t));
  };
  const Vec3 n = normalized(cross(b - a, c - a));
  const Vec3 q = p - n * dot(p - a, n);
  const bool inside = dot(cross(b - a, q - a), n) >= 0 && dot(cross(c - b, q - b), n) >= 0 &&
                      dot(cross(a - c, q - c), n) >= 0;
  if (inside) return std::abs(dot(p - a, n));
  return std::min({segment(a, b), segment(b, c), segment(c, a)});
}

double brute_mesh_distance(const Vec3& p, const TriangleMesh& m) {
  double best = std::numeric_limits<double>::infinity();
  for (const Triangle& f : m.faces) {
    best =
        std::min(best, brute_triangle_distance(p, m.positions[f[0]], m.positions[f[1]], m.positions[f[2]]));
  }
  return best;
}

TEST(SurfaceDistance, LocalSearchFindsTheDeepestPointOfAFace) {
  // A large triangle through the centre of a (centrally symmetric) icosphere: the distance to the
  // sphere's faces is concave in the point and largest at the centre, where it is the inradius.
  const TriangleMesh sphere = icosphere(3);
  double inradius = std::numeric_limits<double>::infinity();
  for (const Triangle& f : sphere.faces) {
    const Vec3 &a = sphere.positions[f[0]], &b = sphere.positions[f[1]], &c = sphere.positions[f[2]];
    inradius = std::min(inradius, std::abs(dot(normalized(cross(b - a, c - a)), a)));
  }
  TriangleMesh plate;
  for (int k = 0; k < 3; ++k) {
    const double angle = 2 * std::numbers::pi * k / 3 + 0.3;
    plate.positions.push_back({0.9 * std::cos(angle), 0.9 * std::sin(angle), 0.0});
  }
  plate.faces = {{0, 1, 2}};
  const SurfaceDistance ref(sphere);
  MetricsOptions options;
  options.samples_per_side = 64;
  options.refine_maxima = 0;
  auto sampled = ref.measure(plate, options);
  options.refine_maxima = 4;
  auto refined = ref.measure(plate, options);
  ASSERT_TRUE(sampled.ok() && refined.ok());
  // The search ends with steps of 1/4096 of the triangle (edge ~1.56): within 1e-3 of the centre.
  EXPECT_LE(refined->distance.forward_max, inradius * (1 + 1e-12));
  EXPECT_GE(refined->distance.forward_max, inradius - 1e-3);
  EXPECT_LT(sampled->distance.forward_max, inradius - 1e-3);
  // Only the maximum changes: the RMS is over the same samples.
  EXPECT_EQ(sampled->distance.forward_rms, refined->distance.forward_rms);
}

TEST(SurfaceDistance, VertexMaximumEqualsTheExactMaximumOverAllVertices) {
  // Vertices pushed outwards by varying amounts: a few samples set a low threshold, so most
  // vertices are dismissed by the early exit and the largest ones must still be found exactly.
  TriangleMesh bumpy = icosphere(2);
  for (std::size_t v = 0; v < bumpy.positions.size(); ++v) {
    bumpy.positions[v] *= 1.0 + 0.05 * (0.5 + 0.5 * std::sin(static_cast<double>(v) * 2.7));
  }
  const TriangleMesh sphere = icosphere(3);
  const SurfaceDistance ref(sphere);
  MetricsOptions options;
  options.samples_per_side = 20;
  options.refine_maxima = 0;
  options.include_vertices = false;
  auto without = ref.measure(bumpy, options);
  options.include_vertices = true;
  auto with = ref.measure(bumpy, options);
  ASSERT_TRUE(without.ok() && with.ok());
  double vertex_max = 0;
  for (const Vec3& p : bumpy.positions) vertex_max = std::max(vertex_max, brute_mesh_distance(p, sphere));
  ASSERT_GT(vertex_max, without->distance.forward_max);  // the vertices matter in this case
  EXPECT_NEAR(with->distance.forward_max, vertex_max, kExact);
  EXPECT_EQ(with->distance.forward_vertices, bumpy.positions.size());
  // Backward: the sphere's vertices against the bumpy mesh, by brute force too.
  double backward_vertex_max = 0;
  for (const Vec3& p : sphere.positions) {
    backward_vertex_max = std::max(backward_vertex_max, brute_mesh_distance(p, bumpy));
  }
  EXPECT_NEAR(with->distance.backward_max, std::max(without->distance.backward_max, backward_vertex_max),
              kExact);
}

TEST(NormalDeviation, FaceSubsetMeasuresTheRequestedCountAndKeepsTheMean) {
  const TriangleMesh coarse = icosphere(3), fine = icosphere(5);
  const SurfaceDistance ref(fine);
  MetricsOptions all;
  MetricsOptions some;
  some.max_normal_faces = 320;
  auto a = ref.measure(coarse, all);
  auto s = ref.measure(coarse, some);
  ASSERT_TRUE(a.ok() && s.ok());
  EXPECT_EQ(a->normals.faces_measured, coarse.faces.size());
  EXPECT_EQ(s->normals.faces_measured, 320u);
  // Every coarse face deviates by a similar angle (same subdivision pattern everywhere).
  EXPECT_NEAR(s->normals.mean_degrees, a->normals.mean_degrees, 0.1 * a->normals.mean_degrees);
  EXPECT_LE(s->normals.max_degrees, a->normals.max_degrees);
}

TEST(SurfaceDistance, LargeCandidateTreeBuiltOnTwoThreadsGivesTheSameFigures) {
  // 327,680 faces: above the size where the candidate's tree is built in two halves at once.
  TriangleMesh big = icosphere(7);
  for (Vec3& p : big.positions) p *= 1.01;
  const SurfaceDistance ref(icosphere(3));
  MetricsOptions one;
  one.threads = 1;
  one.samples_per_side = 20000;
  one.max_normal_faces = 20000;
  MetricsOptions two = one;
  two.threads = 2;
  auto r1 = ref.measure(big, one);
  auto r2 = ref.measure(big, two);
  ASSERT_TRUE(r1.ok() && r2.ok());
  // The same samples against the same partition of the faces: equal up to ties between
  // equidistant triangles.
  EXPECT_NEAR(r1->distance.hausdorff, r2->distance.hausdorff, 1e-14);
  EXPECT_NEAR(r1->distance.rms, r2->distance.rms, 1e-14);
  EXPECT_NEAR(r1->normals.mean_degrees, r2->normals.mean_degrees, 1e-9);
  EXPECT_EQ(r2->distance.backward_vertices, icosphere(3).positions.size());
  // Every point of the scaled sphere is outside the unit one by at most 0.01 (its vertices are
  // exactly 0.01 out, above the reference's faces which lie inside the unit sphere).
  EXPECT_GE(r2->distance.forward_max, 0.01);
  EXPECT_LT(r2->distance.forward_max, 0.01 + 2 * inscribed_gap(icosphere(3)));
}

TEST(TriangleQuality, EquilateralRightIsoscelesAndDegenerate) {
  TriangleMesh m;
  const double h = std::sqrt(3.0) / 2.0;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0.5, h, 0}, {0, 1, 0}, {2, 0, 0}};
  m.faces = {{0, 1, 2}};
  auto q = triangle_quality_figures(m, 1e-20);
  EXPECT_NEAR(q.min_quality, 1.0, 1e-15);
  EXPECT_NEAR(q.mean_quality, 1.0, 1e-15);
  EXPECT_EQ(q.degenerate_faces, 0u);

  // Right isosceles, legs 1: area 1/2, squared edges 1 + 1 + 2, Q = 4 sqrt(3) / 2 / 4 = sqrt(3) / 2.
  m.faces = {{0, 1, 2}, {0, 1, 3}};
  q = triangle_quality_figures(m, 1e-20);
  EXPECT_NEAR(q.min_quality, std::sqrt(3.0) / 2.0, 1e-15);
  EXPECT_NEAR(q.mean_quality, (1.0 + std::sqrt(3.0) / 2.0) / 2.0, 1e-15);

  // Collinear: Q = 0, counted degenerate.
  m.faces = {{0, 1, 2}, {0, 1, 4}};
  q = triangle_quality_figures(m, 1e-20);
  EXPECT_EQ(q.min_quality, 0.0);
  EXPECT_EQ(q.degenerate_faces, 1u);
  EXPECT_EQ(q.faces, 2u);
}

TEST(NormalDeviation, TiltedSquareAboveAPlane) {
  const double tilt = 10.0 * std::numbers::pi / 180.0;
  const SurfaceDistance ref(square(0.0, 4.0, -2.0));
  TriangleMesh tilted = square(0.0, 1.0, -0.5);
  for (Vec3& p : tilted.positions) {
    const double y = p.y;
    p = {p.x, y * std::cos(tilt), 0.5 + y * std::sin(tilt)};
  }
  auto r = ref.measure(tilted);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->normals.mean_degrees, 10.0, 1e-9);
  EXPECT_NEAR(r->normals.max_degrees, 10.0, 1e-9);
  EXPECT_EQ(r->normals.faces_measured, 2u);
  EXPECT_NEAR(r->quality.min_quality, std::sqrt(3.0) / 2.0, 1e-12);
  // Flipped orientation shows up as the supplementary angle.
  for (Triangle& f : tilted.faces) std::swap(f[1], f[2]);
  auto flipped = ref.measure(tilted);
  ASSERT_TRUE(flipped.ok());
  EXPECT_NEAR(flipped->normals.max_degrees, 170.0, 1e-9);
}

TEST(SurfaceDistance, ErrorsHaveCodes) {
  const SurfaceDistance empty_ref(TriangleMesh{});
  auto r = empty_ref.measure(square(0));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "metrics_empty_reference");
  const SurfaceDistance ref(square(0));
  r = ref.measure(TriangleMesh{});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "metrics_empty_candidate");
  TriangleMesh bad = square(0);
  bad.faces.push_back({0, 1, 7});
  r = ref.measure(bad);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "metrics_bad_index");
  MetricsOptions zero_threads;
  zero_threads.threads = 0;
  r = ref.measure(square(0), zero_threads);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "metrics_bad_option");
}

TEST(SurfaceDistance, RealMeshTranslatedIsAtTheTranslation) {
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  auto mesh = test::load_clean_mesh(path);
  ASSERT_TRUE(mesh.ok()) << mesh.error().code;
  const SurfaceDistance ref(*mesh);
  auto self = ref.measure(*mesh);
  ASSERT_TRUE(self.ok());
  EXPECT_LT(self->distance.hausdorff, kExact * ref.reference_diagonal());
  EXPECT_GT(self->quality.mean_quality, 0.5);

  // Translating a closed surface by t: every point has its copy at distance |t|, so the Hausdorff
  // distance is at most |t|, and the extreme vertex in direction t is exactly |t| beyond the
  // original's supporting plane, so it is at least |t| (vertices are always measured).
  const Vec3 t = Vec3{0.3, -0.2, 0.5} * (1e-3 * ref.reference_diagonal());
  TriangleMesh moved = *mesh;
  for (Vec3& p : moved.positions) p += t;
  auto r = ref.measure(moved);
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->distance.hausdorff, norm(t), kExact * ref.reference_diagonal());
  EXPECT_LT(r->distance.rms, norm(t));
  EXPECT_GT(r->distance.rms, 0.1 * norm(t));
}

}  // namespace
}  // namespace pdemesh
