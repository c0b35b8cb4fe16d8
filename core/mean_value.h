// Floater's mean value weights (M. S. Floater, "Mean value coordinates", CAGD 20, 2003): the
// weight of the edge from v_i to v_j is w_ij = (tan(alpha_ij / 2) + tan(beta_ij / 2)) / |v_j - v_i|,
// alpha_ij and beta_ij the angles at v_i of the two faces on that edge. One definition for the
// patch parameterization (core/parameterize.cpp) and the layout's square maps
// (core/layout_recut.cpp), so that both weigh a degenerate triangle alike.
#pragma once

#include <numbers>

#include "core/vec3.h"

namespace pdemesh {

// The one degenerate-angle rule: an angle wider than this (radians) is taken as this. A flat angle
// (a needle's apex, a vertex on the segment between its two neighbours) would make tan(theta / 2)
// infinite; pi - 1e-9 keeps the largest weight ~2e9 times a typical one, still well within what LU
// handles in double precision. An angle of exactly zero contributes nothing. The clamp is a guard:
// the flattest angle in the patches of the real models (bunny_hr, fandisk, camelhead, rocker-arm,
// 3holes, beetle, torus) is 179.993 degrees.
inline constexpr double kMeanValueMaxAngle = std::numbers::pi - 1e-9;

// Face (apex, p, q)'s share of apex's mean value weights: tan(theta / 2) / |p - apex| on the edge
// towards p and tan(theta / 2) / |q - apex| on the edge towards q, theta the angle at apex; summed
// over apex's faces these are its w_ij.
struct MeanValueShare {
  double p = 0;
  double q = 0;
};

// theta comes from atan2(|a x b|, a . b), which is accurate at every angle; the cheaper identity
// tan(theta / 2) = |a x b| / (|a| |b| + a . b) loses digits as theta nears pi (its denominator
// cancels: relative error ~1e-16 / (pi - theta)^2 instead of ~1e-16 / (pi - theta); at 179.994
// degrees 4e-7 against 5e-12). Side lengths below min_length count as min_length (coincident
// vertices would divide by zero); a caller that refuses zero-length sides itself may pass 0.
MeanValueShare mean_value_share(const Vec3& apex, const Vec3& p, const Vec3& q, double min_length);

}  // namespace pdemesh
