// Small 3D vector used everywhere in core/. Plain struct, inline math, no heavy headers:
// every stage includes this, so it must stay cheap to compile (Eigen is used inside .cpp files).
#pragma once

#include <cmath>

namespace pdemesh {

struct Vec3 {
  double x = 0, y = 0, z = 0;

  constexpr Vec3() = default;
  constexpr Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}

  constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  constexpr double& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }

  constexpr Vec3 operator+(const Vec3& o) const { return {x + o.x, y + o.y, z + o.z}; }
  constexpr Vec3 operator-(const Vec3& o) const { return {x - o.x, y - o.y, z - o.z}; }
  constexpr Vec3 operator-() const { return {-x, -y, -z}; }
  constexpr Vec3 operator*(double s) const { return {x * s, y * s, z * s}; }
  constexpr Vec3 operator/(double s) const { return {x / s, y / s, z / s}; }
  constexpr Vec3& operator+=(const Vec3& o) {
    x += o.x;
    y += o.y;
    z += o.z;
    return *this;
  }
  constexpr Vec3& operator-=(const Vec3& o) {
    x -= o.x;
    y -= o.y;
    z -= o.z;
    return *this;
  }
  constexpr Vec3& operator*=(double s) {
    x *= s;
    y *= s;
    z *= s;
    return *this;
  }
  constexpr bool operator==(const Vec3& o) const = default;
};

constexpr Vec3 operator*(double s, const Vec3& v) { return v * s; }
constexpr double dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
constexpr Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
constexpr double squared_norm(const Vec3& a) { return dot(a, a); }
inline double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }
inline double distance(const Vec3& a, const Vec3& b) { return norm(a - b); }
// Returns the zero vector for a zero-length input instead of NaNs: callers test degeneracy
// on lengths, never on NaN propagation.
inline Vec3 normalized(const Vec3& a) {
  const double n = norm(a);
  return n > 0 ? a / n : Vec3{};
}

// Triangle helpers shared by decimation, quality metrics and the remesh report.
inline Vec3 triangle_normal_unnormalized(const Vec3& a, const Vec3& b, const Vec3& c) {
  return cross(b - a, c - a);
}
inline double triangle_area(const Vec3& a, const Vec3& b, const Vec3& c) {
  return 0.5 * norm(cross(b - a, c - a));
}
// Shape quality Q = 4*sqrt(3)*area / (l0^2 + l1^2 + l2^2) (paper eq. 6): 1 for an equilateral
// triangle, 0 for a degenerate one. Returns 0 when all edges have zero length.
inline double triangle_quality(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double l2 = squared_norm(b - a) + squared_norm(c - b) + squared_norm(a - c);
  if (!(l2 > 0)) return 0.0;
  return 4.0 * std::sqrt(3.0) * triangle_area(a, b, c) / l2;
}

}  // namespace pdemesh
