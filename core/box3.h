// An axis-aligned box grown point by point: the node bound of the bounding-volume hierarchies over
// a mesh's faces (core/metrics.cpp's closest-point queries, core/normal_fit.cpp's segment casts).
#pragma once

#include <algorithm>
#include <limits>

#include "core/vec3.h"

namespace pdemesh {

struct Box3 {
  // Empty: the first add() sets both corners.
  Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::infinity()};
  Vec3 hi{-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
          -std::numeric_limits<double>::infinity()};
  void add(const Vec3& p) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p[k]);
      hi[k] = std::max(hi[k], p[k]);
    }
  }
  void add(const Box3& b) {
    add(b.lo);
    add(b.hi);
  }
  // Squared distance from p to the box (0 inside).
  double squared_distance(const Vec3& p) const {
    double d2 = 0;
    for (int k = 0; k < 3; ++k) {
      const double below = lo[k] - p[k], above = p[k] - hi[k];
      const double d = below > 0 ? below : (above > 0 ? above : 0.0);
      d2 += d * d;
    }
    return d2;
  }
};

}  // namespace pdemesh
