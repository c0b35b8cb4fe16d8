#include "core/mean_value.h"

#include <algorithm>
#include <cmath>

namespace pdemesh {

MeanValueShare mean_value_share(const Vec3& apex, const Vec3& p, const Vec3& q, double min_length) {
  const Vec3 a = p - apex, b = q - apex;
  const double theta = std::atan2(norm(cross(a, b)), dot(a, b));
  const double half = std::tan(0.5 * std::min(theta, kMeanValueMaxAngle));
  return {half / std::max(distance(apex, p), min_length), half / std::max(distance(apex, q), min_length)};
}

}  // namespace pdemesh
