// Small 2D vector: parameter-triangle points (core/parameter_triangle.h) and texture coordinates
// (core/appearance.h, core/bake.h). Plain struct, inline math, like core/vec3.h.
#pragma once

namespace pdemesh {

struct Vec2 {
  double x = 0, y = 0;
  constexpr Vec2 operator+(const Vec2& o) const { return {x + o.x, y + o.y}; }
  constexpr Vec2 operator-(const Vec2& o) const { return {x - o.x, y - o.y}; }
  constexpr Vec2 operator*(double s) const { return {x * s, y * s}; }
  constexpr bool operator==(const Vec2& o) const = default;
};
constexpr double dot(const Vec2& a, const Vec2& b) { return a.x * b.x + a.y * b.y; }
constexpr double cross(const Vec2& a, const Vec2& b) { return a.x * b.y - a.y * b.x; }

}  // namespace pdemesh
