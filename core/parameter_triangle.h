// The parameter triangle every patch is mapped onto (PIPELINE.md §3-§6), and its polar
// parameters (§4). Shared vocabulary of parameterize, pde_patch and resample, so the three agree
// on corners, orientation and the (u, v) mapping without including each other.
//
// The triangle is equilateral with circumradius 1, centred at the origin, corners counter-clockwise:
//   corner 0 = (0, 1), corner 1 = (-sqrt(3)/2, -1/2), corner 2 = (sqrt(3)/2, -1/2).
// Side s runs from corner s to corner (s + 1) % 3; a base face (a, b, c) maps a -> corner 0,
// b -> corner 1, c -> corner 2, so base edge (a, b) is side 0, (b, c) side 1, (c, a) side 2.
//
// Polar parameters: p = u * q(v), where q(v) is the boundary point in direction v (angle from +x,
// counter-clockwise, in [0, 2pi)). u = 0 is the centre, u = 1 the boundary; with barycentric
// coordinates b this is u = 1 - 3 * min(b). Each side covers a 120-degree sector of v.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "core/vec2.h"

namespace pdemesh {

namespace parameter_triangle {

inline constexpr double kHalfSqrt3 = 0.86602540378443864676;
inline constexpr std::array<Vec2, 3> kCorners = {Vec2{0.0, 1.0}, Vec2{-kHalfSqrt3, -0.5},
                                                 Vec2{kHalfSqrt3, -0.5}};
inline constexpr double kSideLength = 2.0 * kHalfSqrt3;  // sqrt(3)
inline constexpr double kInradius = 0.5;

// Point of side s at fraction t in [0, 1] from corner s to corner s + 1.
inline Vec2 side_point(int s, double t) {
  const Vec2& a = kCorners[s];
  const Vec2& b = kCorners[(s + 1) % 3];
  return a * (1.0 - t) + b * t;
}

inline Vec2 from_barycentric(const std::array<double, 3>& b) {
  return kCorners[0] * b[0] + kCorners[1] * b[1] + kCorners[2] * b[2];
}

inline std::array<double, 3> to_barycentric(const Vec2& p) {
  // Twice the signed areas of the sub-triangles over twice the full area.
  const double full = cross(kCorners[1] - kCorners[0], kCorners[2] - kCorners[0]);
  const double b0 = cross(kCorners[1] - p, kCorners[2] - p) / full;
  const double b1 = cross(kCorners[2] - p, kCorners[0] - p) / full;
  return {b0, b1, 1.0 - b0 - b1};
}

struct Polar {
  double u = 0;  // 0 centre .. 1 boundary
  double v = 0;  // angle in [0, 2pi)
};

inline Polar to_polar(const Vec2& p) {
  const auto b = to_barycentric(p);
  Polar r;
  r.u = 1.0 - 3.0 * std::min({b[0], b[1], b[2]});
  double v = std::atan2(p.y, p.x);
  if (v < 0) v += 2.0 * std::numbers::pi;
  r.v = (p.x == 0 && p.y == 0) ? 0.0 : v;
  return r;
}

// Boundary point q(v) in direction v: the ray from the centre meets the side whose outward normal
// is closest to the direction (distance inradius / cos(angle to that normal)).
inline Vec2 boundary_point(double v) {
  const Vec2 d{std::cos(v), std::sin(v)};
  double t_min = 1e300;
  for (int s = 0; s < 3; ++s) {
    // Outward normal of side s is opposite the corner not on the side: corner (s + 2) % 3.
    const Vec2 n = kCorners[(s + 2) % 3] * -1.0;
    const double c = dot(d, n);
    if (c > 1e-15) t_min = std::min(t_min, kInradius / c);
  }
  return d * t_min;
}

inline Vec2 from_polar(const Polar& q) { return boundary_point(q.v) * q.u; }

}  // namespace parameter_triangle
}  // namespace pdemesh
