// Stage 5: one Bloor-Wilson PDE patch per base face, fitted to four boundary-condition curves
// (PIPELINE.md §4-§5; paper §2.4-§2.5, eqs. 13-18).
//
// The patch lives on the parameter triangle of core/parameter_triangle.h in its polar parameters
// (u, v): u = 0 the centre, u = 1 the boundary. A sampler gives the 3D point of the patch for any
// parameter point (the pipeline: inverse parameterization inside, shared path polyline on u = 1).
//
//   P(u,v) = A0(u) + sum_{n=1..N} [An(u) cos(nv) + Bn(u) sin(nv)] + R(u,v)
//
// fitted so that P(0,.) = C0 (a point), P(u1,.) = C1, P(u2,.) = C2, P(1,.) = C3 hold exactly at the
// M sample angles of the curves.
#pragma once

#include <array>
#include <functional>
#include <string>
#include <vector>

#include "core/parameter_triangle.h"
#include "core/status.h"
#include "core/vec3.h"

namespace pdemesh {

// 3D point of the patch at a point of the parameter triangle. Called from one thread.
using PdeSampler = std::function<Vec3(const Vec2& parameter_point)>;

// Defaults measured on synthetic and real patches (bench/bench_pde.cpp; the tables are in
// docs/decisions/pde_patch.md): the error grows with N and a, since the truncated series rings at
// the triangle's kinked corners and the remainder does the work. N = 2, a = 0.25 is within 2x of
// the best on every synthetic case and keeps real Fourier modes with well-conditioned systems.
struct PdePatchOptions {
  int modes = 2;                // N: Fourier modes of the truncated series (0..64)
  double a = 0.25;              // Bloor-Wilson smoothing parameter a (0.05..1000); rate of mode n is a*n
                                // (the paper asks a >= 1; smaller measured better)
  double u1 = 1.0 / 3.0;        // u of the first inner curve C1, in (0, u2)
  double u2 = 2.0 / 3.0;        // u of the second inner curve C2, in (u1, 1)
  int samples = 384;            // M: samples per curve at equal steps of v, >= 2N+1 and >= 3; a
                                // multiple of 3 puts the triangle's corners on samples
  int residual_test_level = 4;  // fit residuals measured at the barycentric grid points of this
                                // level (0 = the three corners only; -1 = not measured)
  // A mode whose 4-point interpolation in u amplifies the curve data by more than this (its Lebesgue
  // constant on [0, 1]) is dropped and the remainder's rate lowered until it complies: beyond it the
  // exponentials blow up between the curves. A safeguard, not the accuracy knob: 10 admits rates up
  // to ~15, while the fit error already grows from rate ~2 on.
  double max_amplification = 10.0;  // >= 2
  // Centre regularity: every radial line leaves the centre with its own slope, so curve detail makes
  // a crumpled cone there and fine levels fold. On: P = S + h(u) D, S a quadratic through the centre
  // fitted to C1, D the series fitted to the rest, h = 1 from C1 outwards (bunny_hr level-5 min Q
  // 0.009 -> 0.093). Off: P = the series alone.
  bool centre_regularity = true;
  // Fold guard: near a base-vertex corner the mean value map behaves like |p - corner|^k, which no
  // interpolant in u follows, so fine PDE levels fold there. Where a PDE face of levels
  // 1..guard_level is folded or thinner than the sampler's (the guard_* bounds), the surface blends
  // to the sampled one S: B = P + w (S - P). bunny_hr level 5: max normal deviation 159 -> 84 deg.
  int guard_level = 6;                         // -1 = off; 1..7 = grid of the weights and tests
  double guard_min_quality = 0.2;              // Q below this (and below the sampled face's) is refused
  double guard_quality_ratio = 0.5;            // Q below this fraction of the sampled face's is refused
  double guard_max_normal_deviation_deg = 60;  // normal turned further from the sampled face: refused
  int guard_rings = 2;                         // width of the fade from w = 1 to w = 0, grid rings
  int guard_corner_rings = 8;                  // refusals this close to a corner blend the corner
  int guard_max_rounds = 64;                   // refuse-and-blend rounds before giving up (counted)
};

// The fitted surface: coefficients only, cheap to copy, safe to evaluate from many threads.
class PdePatch {
 public:
  // Position at polar parameters (u in [0, 1], any v) or at a point of the parameter triangle.
  // The PDE surface P alone.
  Vec3 position_uv(double u, double v) const;
  Vec3 position(const Vec2& parameter_point) const;
  // The guarded surface P + w (S - P) (PdePatchOptions::guard_level), S = surface(parameter_point),
  // the sampled surface; `surface` is called only where w > 0 (from the caller's thread).
  Vec3 position(const Vec2& parameter_point, const PdeSampler& surface) const;
  // Blend weight w toward the sampled surface at a point of the parameter triangle: 0 = the PDE.
  double blend_weight(const Vec2& parameter_point) const;
  // Unit normal dP/du x dP/dv of the PDE surface (oriented like the parameter triangle, i.e. like
  // the base face).
  // At the polar centre, where dP/dv = 0, the limit of the tangent plane is used. Zero vector where
  // the surface is degenerate.
  Vec3 normal_uv(double u, double v) const;
  Vec3 normal(const Vec2& parameter_point) const;
  // Partial derivatives in the polar parameters (either pointer may be null).
  void derivatives_uv(double u, double v, Vec3* du, Vec3* dv) const;

  // Angle of sample m of M on every curve: v_m = pi/2 + 2 pi m / M, starting at corner 0 so that
  // the three corners are samples when M is a multiple of 3.
  static double sample_angle(int m, int samples);

  int modes() const { return static_cast<int>(rate_.size()); }
  double remainder_rate() const { return w_; }
  bool centre_regularity() const { return has_reference_; }
  // True when the fold guard blended some region of the patch toward the sampled surface.
  bool blended() const { return !weights_.empty(); }

 private:
  friend struct PdePatchBuilder;
  // The Bloor-Wilson series + remainder alone (D when centre regularity is on, else P).
  Vec3 series_uv(double u, double v) const;
  void series_derivatives_uv(double u, double v, Vec3* du, Vec3* dv) const;
  // A0(u) = a0[0] + a0[1] u + a0[2] u^2 + a0[3] u^3.
  Vec3 a0_[4];
  // Mode n = 1..N at index n-1: An and Bn coefficients of the scaled basis
  // e^{r(u-1)}, u e^{r(u-1)}, e^{-ru}, u e^{-ru} with r = rate_[n-1]; zero for a dropped mode.
  std::vector<double> rate_;
  std::vector<std::array<Vec3, 4>> alpha_;
  std::vector<std::array<Vec3, 4>> beta_;
  // Remainder: coefficients r1..r4 of the same basis with rate w, at each sample angle
  // v_m = v0 + 2 pi m / M, interpolated linearly in v (periodic).
  double w_ = 1.0;
  double v0_ = 0.0;
  std::vector<std::array<Vec3, 4>> remainder_;
  // Centre regularity (PdePatchOptions::centre_regularity): S(x, y) = s[0] + s[1] x + s[2] y +
  // s[3] x^2 + s[4] x y + s[5] y^2, and the fade of the series h(u) = smoothstep(u / fade_u_).
  bool has_reference_ = false;
  Vec3 reference_[6];
  double fade_u_ = 1.0;
  // Fold guard (PdePatchOptions::guard_level): w at the nodes of the barycentric grid of side
  // weight_g_ (row-major by the weight of corner 0, then corner 1); empty when nothing is blended.
  int weight_g_ = 0;
  std::vector<double> weights_;
};

struct PdePatchResult {
  PdePatch patch;
  int modes_requested = 0;
  int modes_used = 0;         // modes kept; the others exceeded max_amplification (zeroed)
  double remainder_rate = 0;  // w actually used: a(N+1), or lower when that exceeded the bound
  bool remainder_rate_clamped = false;
  int sampler_calls = 0;
  // Curve residual: max |P(u_i, v_m) - C_i(v_m)| over all samples of the four curves, relative to
  // the patch diagonal (the remainder makes it round-off only); of the PDE before the fold guard.
  double curve_residual = 0;
  // Fit residual at the test points: |B(p) - sampler(p)| of the guarded surface B (the same
  // parameter point, so this bounds the geometric error from above), relative to the patch
  // diagonal; max and RMS.
  double max_residual = 0;
  double rms_residual = 0;
  int test_points = 0;
  double patch_diagonal = 0;  // bounding-box diagonal of the sampled curves (the unit above)
  // Fold guard: faces of the PDE level grids refused in the first round (folded or too thin, see
  // PdePatchOptions), nodes of the guard grid (all, with a nonzero blend weight, with weight 1), the
  // blending rounds run, and the faces still refused after the last round (0 unless it gave up).
  int guard_refused_faces = 0;
  int guard_blended_nodes = 0;
  int guard_full_nodes = 0;
  int guard_nodes = 0;
  int guard_rounds = 0;
  int guard_unresolved_faces = 0;
};

// Errors: invalid_option "pde_invalid_options" (an option out of the range documented above);
// cannot_process "pde_sampler_non_finite" (the sampler returned NaN/inf), "pde_sampler_failed" (it
// threw), "pde_solve_failed" (a 4x4
// system could not be solved). A patch whose samples all coincide is not an error: it fits the
// constant, and its relative residuals are reported as absolute ones (diagonal 0).
Result<PdePatchResult> fit_pde_patch(const PdeSampler& sampler, const PdePatchOptions& options = {});

}  // namespace pdemesh
