// Floater's mean value weights (M. S. Floater, "Mean value coordinates", CAGD 20, 2003): the
// weight of the edge from v_i to v_j is w_ij = (tan(alpha_ij / 2) + tan(beta_ij / 2)) / |v_j - v_i|,
// alpha_ij and beta_ij the angles at v_i of the two faces on that edge. One definition for the
// patch parameterization (core/parameterize.cpp) and the layout's square maps
// (core/layout_recut.cpp), so that both weigh a degenerate triangle alike.
#pragma once

#include <algorithm>

#include "core/vec3.h"

namespace pdemesh {

// The one degenerate-angle rule: tan(theta / 2) is clamped to tan((pi - 1e-9) / 2) = 2e9. A flat
// angle (a needle's apex, a vertex on the segment between its two neighbours) would make it
// infinite; 2e9 times a typical weight is still well within what LU handles in double precision.
// A zero angle, or a zero-length side, contributes nothing. The clamp is a guard: the flattest
// angle in the patches of the real models (bunny_hr, fandisk, camelhead, rocker-arm, 3holes,
// beetle, torus) is 179.993 degrees.
inline constexpr double kMeanValueMaxTan = 2e9;

// Face (apex, p, q)'s share of apex's mean value weights: tan(theta / 2) / |p - apex| on the edge
// towards p and tan(theta / 2) / |q - apex| on the edge towards q, theta the angle at apex; summed
// over apex's faces these are its w_ij.
struct MeanValueShare {
  double p = 0;
  double q = 0;
};

// tan(theta / 2) comes without trigonometry from s = |a x b| and c = a . b (a, b the sides from
// apex): s / (|a||b| + c) up to 90 degrees, (|a||b| - c) / s beyond, so that neither sum cancels.
// That is as accurate as tan(atan2(s, c) / 2) (more so towards 180 degrees: 1.5e-12 against
// 4.7e-12 relative at pi - 1e-4) for a fraction of its cost; s / (|a||b| + c) alone loses digits
// towards 180 degrees (3.5e-7 there). Side lengths below min_length count as min_length (0: none).
inline MeanValueShare mean_value_share(const Vec3& apex, const Vec3& p, const Vec3& q, double min_length) {
  const Vec3 a = p - apex, b = q - apex;
  const double la = norm(a), lb = norm(b), lengths = la * lb;
  const double s = norm(cross(a, b)), c = dot(a, b);
  double half = 0;
  if (lengths > 0) half = c >= 0 ? s / (lengths + c) : std::min((lengths - c) / s, kMeanValueMaxTan);
  if (half == 0) return {};  // also where a side has zero length (0 / 0 with min_length 0)
  return {half / std::max(la, min_length), half / std::max(lb, min_length)};
}

}  // namespace pdemesh
