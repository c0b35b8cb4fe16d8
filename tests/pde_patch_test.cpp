#include "core/pde_patch.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "core/mesh_io.h"
#include "core/parameterize.h"
#include "tests/real_patch_support.h"
#include "tests/test_support.h"

namespace pdemesh {
namespace {

namespace pt = parameter_triangle;

// Rounding only: the fit multiplies a few hundred samples by 4x4 inverses.
constexpr double kRoundOff = 1e-9;

// Polar grid over the whole triangle, including the centre and boundary, off the sample angles.
template <class F>
void for_each_test_point(F&& f) {
  for (int iu = 0; iu <= 20; ++iu) {
    const double u = iu / 20.0;
    for (int iv = 0; iv < 97; ++iv) f(pt::Polar{u, 2.0 * std::numbers::pi * (iv + 0.37) / 97.0});
  }
}

TEST(PdePatch, PlanarCurvesGiveThePlane) {
  // A tilted plane with a curved, non-affine in-plane map: the curves are arbitrary planar curves.
  const Vec3 origin{0.3, -1.2, 2.0};
  const Vec3 e1 = normalized(Vec3{1, 2, 0.5});
  const Vec3 e2 = normalized(cross(Vec3{0.2, -0.1, 1}, e1));
  const Vec3 plane_normal = cross(e1, e2);
  const PdeSampler sampler = [&](const Vec2& p) {
    return origin + e1 * (p.x + 0.3 * p.y * p.y) + e2 * (p.y + 0.2 * std::sin(3 * p.x));
  };
  auto fit = fit_pde_patch(sampler);
  ASSERT_TRUE(fit.ok()) << fit.error().message;
  const double diag = fit->patch_diagonal;
  ASSERT_GT(diag, 1.0);
  int checked = 0;
  for_each_test_point([&](const pt::Polar& q) {
    const Vec3 p = fit->patch.position_uv(q.u, q.v);
    EXPECT_LE(std::abs(dot(p - origin, plane_normal)), kRoundOff * diag) << q.u << " " << q.v;
    const Vec3 n = fit->patch.normal_uv(q.u, q.v);
    EXPECT_NEAR(dot(n, plane_normal), 1.0, 1e-9) << q.u << " " << q.v;
    ++checked;
  });
  EXPECT_EQ(checked, 21 * 97);
}

TEST(PdePatch, RemainderMeetsTheSampledCurvesExactly) {
  // A bumpy, not band-limited surface: the truncated series alone misses the curves.
  const PdeSampler sampler = [](const Vec2& p) {
    return Vec3{p.x, p.y, 0.3 * std::sin(4 * p.x) * std::cos(3 * p.y) + 0.5 * std::abs(p.x)};
  };
  PdePatchOptions options;
  options.samples = 96;
  auto fit = fit_pde_patch(sampler, options);
  ASSERT_TRUE(fit.ok()) << fit.error().message;
  EXPECT_LE(fit->curve_residual, kRoundOff);
  const double diag = fit->patch_diagonal;
  const Vec3 centre = sampler({0, 0});
  EXPECT_LE(distance(fit->patch.position_uv(0, 1.0), centre), kRoundOff * diag);
  double worst_between = 0;
  for (double u : {options.u1, options.u2, 1.0}) {
    for (int m = 0; m < options.samples; ++m) {
      const double v = PdePatch::sample_angle(m, options.samples);
      const Vec3 s = sampler(pt::from_polar({u, v}));
      EXPECT_LE(distance(fit->patch.position_uv(u, v), s), kRoundOff * diag) << u << " " << m;
      // Half-way between samples the linear interpolation of the remainder is not exact.
      const double vh = PdePatch::sample_angle(m, options.samples) + std::numbers::pi / options.samples;
      worst_between =
          std::max(worst_between, distance(fit->patch.position_uv(u, vh), sampler(pt::from_polar({u, vh}))));
    }
  }
  EXPECT_GT(worst_between, 1e3 * kRoundOff * diag);  // so the check above could fail
  EXPECT_LT(worst_between, 1e-2 * diag);
  // Without the remainder the series alone would be far off: the curves are not band-limited.
  EXPECT_GT(fit->max_residual, 1e3 * kRoundOff);
}

TEST(PdePatch, ReproducesASurfaceInsideTheSolutionSpace) {
  // P(u,v) = (A(u) cos v, A(u) sin v, g(u)) with A in the span of mode 1 (A(0) = 0, so the centre is
  // one point) and g cubic: the DFT sees modes 0 and 1 only and the remainder is zero, so the fit
  // must equal this surface at every (u, v), not only on the curves.
  const double a = 0.7;
  auto A = [&](double u) {
    return std::exp(a * (u - 1)) - std::exp(-a) * std::exp(-a * u) + 0.5 * u * std::exp(-a * u);
  };
  auto g = [](double u) { return 0.2 - 0.4 * u + 0.9 * u * u - 0.3 * u * u * u; };
  auto surface = [&](const pt::Polar& q) {
    return Vec3{A(q.u) * std::cos(q.v), A(q.u) * std::sin(q.v), g(q.u)};
  };
  PdePatchOptions options;
  options.a = a;
  options.modes = 3;
  // g has a linear term in u: the surface is a cone at the centre, outside what the centre
  // regularity reproduces; this checks the series on its own.
  options.centre_regularity = false;
  auto fit = fit_pde_patch([&](const Vec2& p) { return surface(pt::to_polar(p)); }, options);
  ASSERT_TRUE(fit.ok()) << fit.error().message;
  EXPECT_EQ(fit->modes_used, 3);
  for_each_test_point([&](const pt::Polar& q) {
    EXPECT_LE(distance(fit->patch.position_uv(q.u, q.v), surface(q)), 1e-10) << q.u << " " << q.v;
  });
  // Analytic normal against the surface's own derivatives.
  const pt::Polar q{0.55, 1.1};
  const double h = 1e-6;
  const Vec3 du = (surface({q.u + h, q.v}) - surface({q.u - h, q.v})) / (2 * h);
  const Vec3 dv = (surface({q.u, q.v + h}) - surface({q.u, q.v - h})) / (2 * h);
  EXPECT_NEAR(dot(fit->patch.normal_uv(q.u, q.v), normalized(cross(du, dv))), 1.0, 1e-8);
  EXPECT_LE(fit->max_residual, 1e-10);
}

TEST(PdePatch, AnalyticNormalMatchesFiniteDifferences) {
  const PdeSampler sampler = [](const Vec2& p) {
    return Vec3{p.x, p.y, 0.4 * p.x * p.x - 0.3 * p.y * p.y + 0.1 * p.x * p.y * p.y};
  };
  auto fit = fit_pde_patch(sampler);
  ASSERT_TRUE(fit.ok());
  const double h = 1e-6;
  for (const pt::Polar q : {pt::Polar{0.2, 0.3}, pt::Polar{0.5, 2.0}, pt::Polar{0.9, 4.4}}) {
    Vec3 du, dv;
    fit->patch.derivatives_uv(q.u, q.v, &du, &dv);
    const Vec3 fu = (fit->patch.position_uv(q.u + h, q.v) - fit->patch.position_uv(q.u - h, q.v)) / (2 * h);
    EXPECT_LE(norm(du - fu), 1e-6 * norm(fu));
    const Vec3 fv = (fit->patch.position_uv(q.u, q.v + h) - fit->patch.position_uv(q.u, q.v - h)) / (2 * h);
    EXPECT_LE(norm(dv - fv), 1e-5 * norm(fv) + 1e-8);
    EXPECT_GT(fit->patch.normal_uv(q.u, q.v).z, 0.9);  // oriented like the parameter triangle (+z here)
  }
  // At the singular centre the limit normal is the height field's normal there, (0, 0, 1).
  EXPECT_GT(fit->patch.normal_uv(0, 0).z, 0.999);
  EXPECT_GT(fit->patch.normal(Vec2{0, 0}).z, 0.999);
}

// How far the patch is from having one tangent plane at the centre: max over directions d of
// |P(r d) + P(-r d) - 2 P(0)| / r at a small Cartesian radius r. O(r) on a surface smooth at the
// centre; a cone (each radial line with its own slope) keeps it O(1).
double centre_cone_defect(const PdePatch& patch, double r) {
  const Vec3 c = patch.position(Vec2{0, 0});
  double worst = 0;
  for (int k = 0; k < 90; ++k) {
    const double t = std::numbers::pi * (k + 0.5) / 90.0;
    const Vec2 d{r * std::cos(t), r * std::sin(t)};
    worst = std::max(worst, norm(patch.position(d) + patch.position(d * -1.0) - c * 2.0) / r);
  }
  return worst;
}

TEST(PdePatch, CentreRegularityMakesTheCentreSmoothOnRichCurves) {
  // Curves full of detail (as on a scanned mesh): without the regularity each radial line leaves
  // the centre with its own slope (the bunny's level-5 folds); with it the centre is smooth.
  const PdeSampler sampler = [](const Vec2& p) {
    return Vec3{p.x + 0.03 * std::sin(17 * p.y + 0.4), p.y + 0.03 * std::cos(13 * p.x),
                0.2 * p.x * p.x - 0.1 * p.y + 0.05 * std::sin(23 * p.x + 1.0) * std::cos(19 * p.y)};
  };
  constexpr double kRadius = 1e-3;
  PdePatchOptions off;
  off.centre_regularity = false;
  auto cone = fit_pde_patch(sampler, off);
  ASSERT_TRUE(cone.ok());
  auto smooth = fit_pde_patch(sampler);
  ASSERT_TRUE(smooth.ok());
  EXPECT_TRUE(smooth->patch.centre_regularity());
  const double diag = smooth->patch_diagonal;
  const double cone_defect = centre_cone_defect(cone->patch, kRadius);
  const double smooth_defect = centre_cone_defect(smooth->patch, kRadius);
  // Second derivatives of the sampler are ~10 (23 * 19 * 0.05 * ...), so a smooth centre gives at
  // most ~10 r; the cone gives the slopes' disagreement, independent of r.
  EXPECT_GT(cone_defect, 0.02 * diag) << smooth_defect;
  EXPECT_LE(smooth_defect, 20 * kRadius * diag) << cone_defect;
  // Both still meet the four curves exactly.
  EXPECT_LE(smooth->curve_residual, kRoundOff);
  EXPECT_LE(cone->curve_residual, kRoundOff);
  // The centre normal is the reference's, and the normals around the centre agree with it.
  const Vec3 n0 = smooth->patch.normal(Vec2{0, 0});
  for (int k = 0; k < 12; ++k) {
    const double t = 2 * std::numbers::pi * k / 12.0;
    EXPECT_GT(dot(smooth->patch.normal_uv(0.02, t), n0), std::cos(0.2)) << t;
  }
}

// Sphere cap of radius 2 over the parameter triangle (circumradius 1): the PIPELINE.md §5 case.
struct SphereCap {
  double radius = 2.0;
  Vec3 operator()(const Vec2& p) const {
    return Vec3{p.x, p.y, std::sqrt(radius * radius - p.x * p.x - p.y * p.y)};
  }
};

TEST(PdePatch, SphereCapStaysWithinBound) {
  // Measured with the defaults (N = 2, a = 0.25, M = 384): geometric error 1.3e-4 of the patch
  // diagonal, parametric residual 1.2e-4 (max) at the level-4 test points (7.7e-5 and 9.4e-5
  // without the centre regularity: the series now carries the cap minus a quadratic, whose
  // quartic rest the near-cubic basis reproduces less well). Bounds with ~2x margin:
  // PIPELINE.md §5 asks for 0.004-0.02 % on this cap, and a regression of the basis, the DFT or the
  // remainder costs orders of magnitude (N = 8, a = 1 gives 1.6e-2).
  constexpr double kGeometricBound = 2.5e-4;
  constexpr double kResidualBound = 3e-4;
  const SphereCap cap;
  auto fit = fit_pde_patch(cap);
  ASSERT_TRUE(fit.ok());
  const double diag = fit->patch_diagonal;
  double worst = 0;
  for_each_test_point([&](const pt::Polar& q) {
    worst = std::max(worst, std::abs(norm(fit->patch.position_uv(q.u, q.v)) - cap.radius));
    EXPECT_GT(dot(fit->patch.normal_uv(q.u, q.v), normalized(fit->patch.position_uv(q.u, q.v))), 0.99);
  });
  EXPECT_LE(worst, kGeometricBound * diag);
  EXPECT_LE(fit->max_residual, kResidualBound);
  EXPECT_LE(fit->rms_residual, fit->max_residual);
  EXPECT_GT(fit->test_points, 100);
}

TEST(PdePatch, LargeRatesStayFinite) {
  const SphereCap cap;
  for (const auto& [a, n] : {std::pair{50.0, 32}, std::pair{1000.0, 64}, std::pair{5.0, 64}}) {
    PdePatchOptions options;
    options.a = a;
    options.modes = n;
    options.samples = 2 * n + 1;
    auto fit = fit_pde_patch(cap, options);
    ASSERT_TRUE(fit.ok()) << fit.error().message;
    EXPECT_LT(fit->modes_used, n);
    EXPECT_TRUE(fit->remainder_rate_clamped);
    EXPECT_LT(fit->remainder_rate, a * (n + 1));
    EXPECT_LE(fit->curve_residual, kRoundOff);
    for_each_test_point([&](const pt::Polar& q) {
      const Vec3 p = fit->patch.position_uv(q.u, q.v);
      const Vec3 nn = fit->patch.normal_uv(q.u, q.v);
      ASSERT_TRUE(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
      ASSERT_TRUE(std::isfinite(nn.x) && std::isfinite(nn.y) && std::isfinite(nn.z));
      // Bounded by the amplification limit times the data's size, not exponentially large.
      EXPECT_LT(norm(p), 1e3);
    });
  }
}

TEST(PdePatch, RejectsBadOptionsAndSamples) {
  const SphereCap cap;
  auto expect_code = [&](PdePatchOptions o, const char* code) {
    auto fit = fit_pde_patch(cap, o);
    ASSERT_FALSE(fit.ok());
    EXPECT_EQ(fit.error().code, code);
  };
  PdePatchOptions o;
  o.samples = 4;  // < 2N+1
  expect_code(o, "pde_invalid_options");
  o = {};
  o.u1 = 0.7;  // > u2
  expect_code(o, "pde_invalid_options");
  o = {};
  o.a = 0;
  expect_code(o, "pde_invalid_options");
  o = {};
  o.modes = -1;
  expect_code(o, "pde_invalid_options");
  auto bad = fit_pde_patch([](const Vec2& p) { return Vec3{p.x, p.y, p.x > 0.3 ? NAN : 0.0}; });
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code, "pde_sampler_non_finite");
  EXPECT_EQ(bad.error().kind, ErrorKind::cannot_process);
  auto threw = fit_pde_patch([](const Vec2&) -> Vec3 { throw std::runtime_error("no surface here"); });
  ASSERT_FALSE(threw.ok());
  EXPECT_EQ(threw.error().code, "pde_sampler_failed");
  o = {};
  o.max_amplification = 1.5;
  expect_code(o, "pde_invalid_options");
}

TEST(PdePatch, ZeroModesIsCubicPlusRemainder) {
  PdePatchOptions options;
  options.modes = 0;
  options.samples = 48;
  auto fit = fit_pde_patch(SphereCap{}, options);
  ASSERT_TRUE(fit.ok());
  EXPECT_EQ(fit->modes_used, 0);
  EXPECT_LE(fit->curve_residual, kRoundOff);
}

// A planar patch whose map has a power singularity |p - corner 0|^0.4 at corner 0, as a mean value
// map has at a base-vertex corner whose 3D angle is far below the parameter triangle's 60 degrees:
// the sampled grids are well shaped (Q ~ 0.69 at every level), but no interpolant in u follows the
// power, so the plain PDE's rows next to the corner flip (measured: 1 face at level 5, 4 at level
// 6, 20 at level 7).
struct CornerPower {
  double power = 0.4;
  Vec3 operator()(const Vec2& p) const {
    const Vec2 d = p - pt::kCorners[0];
    const double r = std::sqrt(dot(d, d));
    const double s = r > 0 ? std::pow(r, power - 1.0) : 0.0;
    return Vec3{pt::kCorners[0].x + d.x * s, pt::kCorners[0].y + d.y * s, 0.0};
  }
};

// The level-`level` grid through `position` (interior points; boundary points from `sampler`, as
// the pipeline takes them from the shared paths), face by face with the sampled grid's face.
template <class Position, class Face>
void for_each_grid_face(int level, const PdeSampler& sampler, Position&& position, Face&& face) {
  const int g = 1 << level;
  auto at = [&](int i, int j) {
    const Vec2 p = pt::from_barycentric({double(i) / g, double(j) / g, double(g - i - j) / g});
    const bool boundary = i == 0 || j == 0 || i + j == g;
    return std::pair{boundary ? sampler(p) : position(p), sampler(p)};
  };
  auto emit = [&](int i0, int j0, int i1, int j1, int i2, int j2) {
    const auto [a, sa] = at(i0, j0);
    const auto [b, sb] = at(i1, j1);
    const auto [c, sc] = at(i2, j2);
    face(std::array<Vec3, 3>{a, b, c}, std::array<Vec3, 3>{sa, sb, sc});
  };
  for (int i = 0; i < g; ++i)
    for (int j = 0; i + j < g; ++j) {
      emit(i + 1, j, i, j + 1, i, j);
      if (i + j + 2 <= g) emit(i + 1, j, i + 1, j + 1, i, j + 1);
    }
}

// Faces whose normal turned by more than 90 degrees from the sampled face's.
template <class Position>
int folded_faces(int level, const PdeSampler& sampler, Position&& position) {
  int folded = 0;
  for_each_grid_face(level, sampler, position,
                     [&](const std::array<Vec3, 3>& f, const std::array<Vec3, 3>& s) {
                       folded += dot(cross(f[1] - f[0], f[2] - f[0]), cross(s[1] - s[0], s[2] - s[0])) <= 0;
                     });
  return folded;
}

// The guard's promise at levels 1..guard_level: no face folded against the sampled face, and none
// worse than the sampled face unless it is at least min(guard_min_quality, ratio * sampled Q).
template <class Position>
int guard_violations(int level, const PdeSampler& sampler, Position&& position, const PdePatchOptions& o) {
  int bad = 0;
  for_each_grid_face(
      level, sampler, position, [&](const std::array<Vec3, 3>& f, const std::array<Vec3, 3>& s) {
        const double q = triangle_quality(f[0], f[1], f[2]);
        const double qs = triangle_quality(s[0], s[1], s[2]);
        const bool thin = q < qs - 1e-9 && (q < o.guard_min_quality || q < o.guard_quality_ratio * qs);
        const bool folded = dot(cross(f[1] - f[0], f[2] - f[0]), cross(s[1] - s[0], s[2] - s[0])) <= 0;
        bad += thin || folded;
      });
  return bad;
}

TEST(PdePatch, FoldGuardUnfoldsACornerWhoseSeriesFolds) {
  const CornerPower corner;
  const PdeSampler sampler = corner;
  PdePatchOptions off;
  off.guard_level = -1;
  auto plain = fit_pde_patch(sampler, off);
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->patch.blended());
  // The series alone folds at the corner (the case the guard is for).
  const auto plain_position = [&](const Vec2& p) { return plain->patch.position(p); };
  EXPECT_GE(folded_faces(5, sampler, plain_position) + folded_faces(6, sampler, plain_position), 2);

  const PdePatchOptions on;
  auto guarded = fit_pde_patch(sampler, on);
  ASSERT_TRUE(guarded.ok());
  EXPECT_TRUE(guarded->patch.blended());
  EXPECT_GT(guarded->guard_refused_faces, 0);
  EXPECT_GT(guarded->guard_full_nodes, 0);
  EXPECT_LT(guarded->guard_blended_nodes, guarded->guard_nodes / 4);  // a region, not the patch
  EXPECT_EQ(guarded->guard_unresolved_faces, 0);
  EXPECT_EQ(guarded->guard_nodes, 65 * 66 / 2);
  const auto guarded_position = [&](const Vec2& p) { return guarded->patch.position(p, sampler); };
  for (int level = 1; level <= on.guard_level; ++level) {
    EXPECT_EQ(folded_faces(level, sampler, guarded_position), 0) << level;
    EXPECT_EQ(guard_violations(level, sampler, guarded_position, on), 0) << level;
  }
  // One level beyond the guard grid the corner still follows the sampled surface.
  EXPECT_EQ(folded_faces(7, sampler, guarded_position), 0);
  // The corner sector is the sampled surface itself; the far side is the PDE untouched.
  const Vec2 near_corner = pt::from_barycentric({0.97, 0.02, 0.01});
  EXPECT_EQ(guarded->patch.blend_weight(near_corner), 1.0);
  EXPECT_EQ(guarded->patch.position(near_corner, sampler), sampler(near_corner));
  const Vec2 far = pt::from_barycentric({0.1, 0.45, 0.45});
  EXPECT_EQ(guarded->patch.blend_weight(far), 0.0);
  EXPECT_EQ(guarded->patch.position(far, sampler), guarded->patch.position(far));
  // The four curves are still the PDE's: the guard does not touch the series.
  EXPECT_LE(guarded->curve_residual, kRoundOff);
}

TEST(PdePatch, FoldGuardLeavesAGoodPatchAloneAndNeverCallsTheSurface) {
  const SphereCap cap;
  auto fit = fit_pde_patch(cap);
  ASSERT_TRUE(fit.ok());
  EXPECT_FALSE(fit->patch.blended());
  EXPECT_EQ(fit->guard_refused_faces, 0);
  EXPECT_EQ(fit->guard_blended_nodes, 0);
  EXPECT_EQ(fit->guard_rounds, 0);
  int calls = 0;
  const PdeSampler counting = [&](const Vec2& p) {
    ++calls;
    return cap(p);
  };
  for_each_test_point([&](const pt::Polar& q) {
    const Vec2 p = pt::from_polar(q);
    EXPECT_EQ(fit->patch.blend_weight(p), 0.0);
    EXPECT_EQ(fit->patch.position(p, counting), fit->patch.position(p));
  });
  EXPECT_EQ(calls, 0);
}

TEST(PdePatch, FoldGuardWeightsAreContinuousAndBounded) {
  // Along a line from the blended corner to the opposite side the weight falls from 1 to 0 without
  // jumps (hat functions of a grid of spacing 1/64 of the side: a step of 1/640 of it moves the
  // weight by at most the largest node-to-node difference, 1, over 10 steps).
  auto fit = fit_pde_patch(CornerPower{});
  ASSERT_TRUE(fit.ok());
  ASSERT_TRUE(fit->patch.blended());
  double previous = 1.0;
  constexpr int kSteps = 640;
  for (int k = 0; k <= kSteps; ++k) {
    const double t = static_cast<double>(k) / kSteps;
    const Vec2 p = pt::from_barycentric({1.0 - t, 0.5 * t, 0.5 * t});
    const double w = fit->patch.blend_weight(p);
    EXPECT_GE(w, 0.0);
    EXPECT_LE(w, 1.0);
    EXPECT_LE(std::abs(w - previous), 0.1 + 1e-12) << t;
    previous = w;
  }
  EXPECT_EQ(fit->patch.blend_weight(pt::kCorners[0]), 1.0);
  EXPECT_EQ(previous, 0.0);
}

TEST(PdePatch, FoldGuardRejectsBadOptions) {
  const SphereCap cap;
  auto expect_invalid = [&](PdePatchOptions o) {
    auto fit = fit_pde_patch(cap, o);
    ASSERT_FALSE(fit.ok());
    EXPECT_EQ(fit.error().code, "pde_invalid_options");
  };
  for (int level : {-2, 0, 8}) {
    PdePatchOptions o;
    o.guard_level = level;
    expect_invalid(o);
  }
  PdePatchOptions o;
  o.guard_min_quality = 1.0;
  expect_invalid(o);
  o = {};
  o.guard_quality_ratio = 1.5;
  expect_invalid(o);
  o = {};
  o.guard_max_normal_deviation_deg = 0;
  expect_invalid(o);
  o = {};
  o.guard_rings = -1;
  expect_invalid(o);
  o = {};
  o.guard_corner_rings = 65;
  expect_invalid(o);
  o = {};
  o.guard_max_rounds = 0;
  expect_invalid(o);
  // A sampler that fails only off the curves (on the guard grid) is still an error, not a fold.
  // A hole around guard-grid node (40, 12, 12) / 64, at u = 0.4375: between the curves.
  const Vec2 hole = pt::from_barycentric({40.0 / 64, 12.0 / 64, 12.0 / 64});
  const PdeSampler holed = [hole](const Vec2& p) -> Vec3 {
    const Vec2 d = p - hole;
    if (dot(d, d) < 1e-8) throw std::runtime_error("hole");
    return Vec3{p.x, p.y, 0.0};
  };
  PdePatchOptions unguarded;
  unguarded.guard_level = -1;
  unguarded.residual_test_level = -1;
  EXPECT_TRUE(fit_pde_patch(holed, unguarded).ok());  // the curves miss the hole
  PdePatchOptions guarded;
  guarded.residual_test_level = -1;
  auto threw = fit_pde_patch(holed, guarded);
  ASSERT_FALSE(threw.ok());
  EXPECT_EQ(threw.error().code, "pde_sampler_failed");
}

TEST(PdePatchRealMesh, BunnyPatchesFitWithinBound) {
  // 7-ring disks of bunny_hr (~300 faces, the size of a patch of a 200-face base mesh), mean value
  // parameterized; the sampler is the inverse map. Measured with the defaults over 20 such disks
  // (bench_pde): max distance PDE -> patch 2.9 % of the patch diagonal at worst, 1.2 % on average,
  // RMS 0.23 %; most of it is detail between the four curves, lost by construction (PIPELINE.md §5).
  constexpr double kMaxBound = 4e-2;
  constexpr double kRmsBound = 4e-3;
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  auto read = read_mesh_file(path);
  ASSERT_TRUE(read.ok()) << read.error().message;
  const TriangleMesh& mesh = read->mesh;
  int fitted = 0;
  for (unsigned k = 0; k < 20 && fitted < 5; ++k) {
    auto disk = test::ring_disk(mesh, static_cast<VertexId>((k * 7919u) % mesh.vertex_count()), 7);
    if (!disk) continue;
    auto param = parameterize_patch(*disk);
    ASSERT_TRUE(param.ok()) << param.error().message;
    auto fit = fit_pde_patch([&](const Vec2& p) { return param->locate(p).position; });
    ASSERT_TRUE(fit.ok()) << fit.error().message;
    EXPECT_LE(fit->curve_residual, kRoundOff);
    const double diag = test::patch_diagonal(*disk);
    Vec3 patch_normal;
    for (const Triangle& t : disk->faces)
      patch_normal +=
          triangle_normal_unnormalized(disk->positions[t[0]], disk->positions[t[1]], disk->positions[t[2]]);
    double worst = 0, sum_sq = 0;
    int count = 0;
    const int g = 16;
    for (int i = 0; i <= g; ++i)
      for (int j = 0; i + j <= g; ++j) {
        const Vec2 p = pt::from_barycentric({double(i) / g, double(j) / g, double(g - i - j) / g});
        const double e = test::distance_to_patch(fit->patch.position(p), *disk) / diag;
        worst = std::max(worst, e);
        sum_sq += e * e;
        ++count;
      }
    EXPECT_LE(worst, kMaxBound) << "disk " << k;
    EXPECT_LE(std::sqrt(sum_sq / count), kRmsBound) << "disk " << k;
    // The reported parametric residual bounds the geometric one from above.
    EXPECT_GE(fit->max_residual * fit->patch_diagonal, 0.5 * worst * diag);
    // Oriented like the patch (outward on the bunny).
    EXPECT_GT(dot(fit->patch.normal(Vec2{0, 0}), patch_normal), 0);
    ++fitted;
  }
  EXPECT_EQ(fitted, 5);
}

TEST(PdePatchRealMesh, FoldGuardPromiseHoldsOnBunnyPatches) {
  // 7-ring disks of bunny_hr, corners at thirds of the boundary loop (so some corners are sharp
  // and the maps anisotropic there): at every guarded level no face of the guarded surface is
  // folded against, or much thinner than, the sampled surface's face.
  PDEMESH_SHARED_OR_SKIP(path, "original/stanford-bunny/bunny_hr.obj");
  auto read = read_mesh_file(path);
  ASSERT_TRUE(read.ok()) << read.error().message;
  const TriangleMesh& mesh = read->mesh;
  const PdePatchOptions options;
  int fitted = 0, plain_violations = 0;
  for (unsigned k = 0; k < 40 && fitted < 8; ++k) {
    auto disk = test::ring_disk(mesh, static_cast<VertexId>((k * 7919u) % mesh.vertex_count()), 7);
    if (!disk) continue;
    auto param = parameterize_patch(*disk);
    ASSERT_TRUE(param.ok()) << param.error().message;
    const PdeSampler sampler = [&](const Vec2& p) { return param->locate(p).position; };
    auto fit = fit_pde_patch(sampler, options);
    ASSERT_TRUE(fit.ok()) << fit.error().message;
    EXPECT_EQ(fit->guard_unresolved_faces, 0);
    EXPECT_EQ(fit->patch.blended(), fit->guard_blended_nodes > 0);
    const auto guarded = [&](const Vec2& p) { return fit->patch.position(p, sampler); };
    const auto plain = [&](const Vec2& p) { return fit->patch.position(p); };
    for (int level = 1; level <= options.guard_level; ++level) {
      EXPECT_EQ(guard_violations(level, sampler, guarded, options), 0) << "disk " << k << " level " << level;
      plain_violations += guard_violations(level, sampler, plain, options);
    }
    ++fitted;
  }
  EXPECT_EQ(fitted, 8);
  // Measured: the plain series breaks the promise on these disks (the guard has work to do).
  EXPECT_GT(plain_violations, 0);
}

}  // namespace
}  // namespace pdemesh
