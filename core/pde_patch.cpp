// Bloor-Wilson PDE patches (paper §2.5, eqs. 13-18; Bloor & Wilson, "Generating blend surfaces
// using partial differential equations", CAD 1989), as restated and corrected by PIPELINE.md §5.
//
// Separation of variables for (d²/du² + a² d²/dv²)² P = 0 gives, per Fourier mode n >= 1, the span
// of e^{anu}, u e^{anu}, e^{-anu}, u e^{-anu}. We use the equivalent scaled basis
// e^{an(u-1)}, u e^{an(u-1)}, e^{-anu}, u e^{-anu}: every function is <= 1 on [0, 1], so evaluation
// cannot overflow whatever a*n is. Mode 0 is the cubic A0. Each mode meets the DFT coefficients of
// the four curves at u = 0, u1, u2, 1 through one 4x4 system (vector right-hand sides).
//
// The remainder R (same basis, rate w = a(N+1)) is solved per sample angle from the residuals of the
// truncated series, so the sampled curves are met exactly. Between sample angles its coefficients
// are interpolated LINEARLY in v: the boundary curve has corners at the triangle's corners, so the
// residual has kinks there; a cubic spline would overshoot beside every kink, while linear
// interpolation is monotone, and with M in the hundreds its O(h²) error is far below the fit error.
//
// Centre regularity (our addition, PdePatchOptions::centre_regularity): the polar series cannot by
// itself give one tangent plane at u = 0, since every radial line is its own interpolant in u. The
// series is therefore fitted to the curves minus a quadratic S(x, y) and faded out inside C1 by a
// smoothstep in u; S carries the smooth part the centre needs. Fading the series without S would
// be wrong: in polar coordinates over a triangle even a plane has high v-harmonics (u q(v)).
//
// Fold guard (our addition, PdePatchOptions::guard_level): at a base-vertex corner the mean value
// map has a power singularity that no interpolant in u follows, so the PDE's rows next to the
// corner fold at fine levels; where the PDE's level-grid faces fold against (or are much thinner
// than) the sampled surface's, the patch is blended toward the sampled surface.
#include "core/pde_patch.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace pdemesh {

namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
// Below this rate the scaled exponential basis tends to {1, u, 1, u} and the 4x4 system loses
// about (1/rate)^4 of precision: at 0.05 that is ~1e5 * eps, still far below any fit error.
constexpr double kMinRate = 0.05;
constexpr double kMaxA = 1000.0;
constexpr int kMaxModes = 64;
constexpr int kMaxSamples = 1 << 20;
// Guard grids: level 7 already has 8k nodes per patch; rings beyond this bound would blend whole
// patches anyway. Every round blends at least one more node, so rounds are bounded by the nodes;
// the cap only bounds the time on a pathological patch.
constexpr int kMaxGuardLevel = 7;
constexpr int kMaxGuardRings = 16;
constexpr int kMaxGuardRounds = 1024;
constexpr int kMaxGuardCornerRings = 64;
// The hat interpolation of weights that are all 1 (or 0) is 1 (0) up to a few roundings.
constexpr double kWeightRounding = 1e-12;
// Points in u at which the Lebesgue constant of a mode's 4-point interpolation is estimated. The
// cardinal functions are smooth exponentials; 200 steps place the maximum to well under 1 %.
constexpr int kLebesgueSteps = 200;
// Closer to the centre than this, dP/dv (which is O(u)) is too small for a reliable cross product
// and the tangent-plane limit at the centre is used instead.
constexpr double kCentreU = 1e-9;
// The polar angle of corner 0, (0, 1): starting the samples there puts all three corners on samples
// when M is a multiple of 3, so the kinks of the boundary curve are sampled exactly.
constexpr double kFirstSampleAngle = std::numbers::pi / 2.0;

using Mat4 = Eigen::Matrix4d;

std::array<double, 4> basis(double rate, double u) {
  const double e1 = std::exp(rate * (u - 1.0));
  const double e2 = std::exp(-rate * u);
  return {e1, u * e1, e2, u * e2};
}

std::array<double, 4> basis_du(double rate, double u) {
  const double e1 = std::exp(rate * (u - 1.0));
  const double e2 = std::exp(-rate * u);
  return {rate * e1, e1 + rate * u * e1, -rate * e2, e2 - rate * u * e2};
}

Mat4 system_matrix(double rate, const std::array<double, 4>& us) {
  Mat4 m;
  for (int i = 0; i < 4; ++i) {
    const auto b = basis(rate, us[i]);
    for (int j = 0; j < 4; ++j) m(i, j) = b[j];
  }
  return m;
}

// Inverse of the interpolation matrix and its Lebesgue constant max_u sum_i |L_i(u)| (L_i the
// cardinal functions): how much the mode can amplify its data between the curves. Infinite when
// the system is numerically singular (very large rates underflow the inner rows).
struct ModeSystem {
  Mat4 inverse;
  double lebesgue = std::numeric_limits<double>::infinity();
};

ModeSystem mode_system(double rate, const std::array<double, 4>& us) {
  ModeSystem s;
  const Mat4 m = system_matrix(rate, us);
  Eigen::FullPivLU<Mat4> lu(m);
  if (!lu.isInvertible()) return s;
  s.inverse = lu.inverse();
  if (!s.inverse.allFinite()) return s;
  double lebesgue = 0;
  for (int k = 0; k <= kLebesgueSteps; ++k) {
    const double u = static_cast<double>(k) / kLebesgueSteps;
    const auto b = basis(rate, u);
    double sum = 0;
    for (int i = 0; i < 4; ++i) {
      double li = 0;
      for (int j = 0; j < 4; ++j) li += b[j] * s.inverse(j, i);
      sum += std::abs(li);
    }
    lebesgue = std::max(lebesgue, sum);
  }
  s.lebesgue = std::isfinite(lebesgue) ? lebesgue : std::numeric_limits<double>::infinity();
  return s;
}

std::array<Vec3, 4> solve_with(const Mat4& inverse, const std::array<Vec3, 4>& rhs) {
  std::array<Vec3, 4> out{};
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 4; ++i) out[j] += rhs[i] * inverse(j, i);
  return out;
}

bool finite(const Vec3& p) { return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z); }

Error invalid(const std::string& what) {
  return make_error(ErrorKind::invalid_option, "pde_invalid_options", "PDE patch option " + what);
}

// The quadratic reference S(x, y) of the centre regularity and its Cartesian gradient.
Vec3 reference_at(const Vec3* s, const Vec2& p) {
  return s[0] + s[1] * p.x + s[2] * p.y + s[3] * (p.x * p.x) + s[4] * (p.x * p.y) + s[5] * (p.y * p.y);
}
void reference_gradient(const Vec3* s, const Vec2& p, Vec3* sx, Vec3* sy) {
  *sx = s[1] + s[3] * (2.0 * p.x) + s[4] * p.y;
  *sy = s[2] + s[4] * p.x + s[5] * (2.0 * p.y);
}

// Fade of the series towards the centre: smoothstep of u / fade (h(0) = h'(0) = 0, h = 1 and
// h' = 0 from fade on, so the patch stays C1 across the curve u = fade).
struct Fade {
  double h = 1, dh = 0;
};
Fade fade_at(double u, double fade) {
  const double s = u / fade;
  if (s >= 1.0) return {};
  return {s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s) / fade};
}

// q(v) and dq/dv: the boundary point of parameter_triangle::boundary_point and its derivative on
// the side the ray meets, q = d r / (d . n) with d = (cos v, sin v).
void boundary_point_and_derivative(double v, Vec2* q, Vec2* dq) {
  namespace pt = parameter_triangle;
  const Vec2 d{std::cos(v), std::sin(v)};
  const Vec2 dd{-d.y, d.x};
  double best = -1;
  Vec2 n;
  for (int s = 0; s < 3; ++s) {
    const Vec2 ns = pt::kCorners[(s + 2) % 3] * -1.0;
    const double c = dot(d, ns);
    if (c > best) {
      best = c;
      n = ns;
    }
  }
  const double t = pt::kInradius / best;
  const double dt = -pt::kInradius * dot(dd, n) / (best * best);
  *q = d * t;
  *dq = dd * t + d * dt;
}

}  // namespace

struct PdePatchBuilder {
  static PdePatch& patch(PdePatchResult& r) { return r.patch; }
  static Vec3* a0(PdePatch& p) { return p.a0_; }
  static std::vector<double>& rate(PdePatch& p) { return p.rate_; }
  static std::vector<std::array<Vec3, 4>>& alpha(PdePatch& p) { return p.alpha_; }
  static std::vector<std::array<Vec3, 4>>& beta(PdePatch& p) { return p.beta_; }
  static double& w(PdePatch& p) { return p.w_; }
  static double& v0(PdePatch& p) { return p.v0_; }
  static std::vector<std::array<Vec3, 4>>& remainder(PdePatch& p) { return p.remainder_; }
  static bool& has_reference(PdePatch& p) { return p.has_reference_; }
  static Vec3* reference(PdePatch& p) { return p.reference_; }
  static double& fade_u(PdePatch& p) { return p.fade_u_; }
  static int& weight_g(PdePatch& p) { return p.weight_g_; }
  static std::vector<double>& weights(PdePatch& p) { return p.weights_; }
};

namespace {

// Series without the remainder at (u, v).
Vec3 truncated(const Vec3* a0, const std::vector<double>& rate, const std::vector<std::array<Vec3, 4>>& alpha,
               const std::vector<std::array<Vec3, 4>>& beta, double u, double v) {
  Vec3 p = a0[0] + (a0[1] + (a0[2] + a0[3] * u) * u) * u;
  if (rate.empty()) return p;
  // cos(nv), sin(nv) by the angle-addition recurrence: one sincos per point instead of N; the
  // rounding drift over N <= 64 steps stays at a few ulps.
  const double c1 = std::cos(v), s1 = std::sin(v);
  double c = c1, s = s1;
  for (std::size_t k = 0; k < rate.size(); ++k) {
    if (rate[k] != 0) {
      const auto b = basis(rate[k], u);
      for (int j = 0; j < 4; ++j) p += alpha[k][j] * (b[j] * c) + beta[k][j] * (b[j] * s);
    }
    const double cn = c * c1 - s * s1;
    s = s * c1 + c * s1;
    c = cn;
  }
  return p;
}

}  // namespace

namespace {

// Row-major index of grid point (w0, w1) in a barycentric grid of side g (the order of
// core/resample.cpp, so the guard grid and the level grids agree point for point).
inline std::size_t grid_node(int g, int w0, int w1) {
  const auto r = static_cast<std::size_t>(w0);
  // r (r - 1) is even, and 0 for r = 0 despite the unsigned wrap-around.
  return r * static_cast<std::size_t>(g + 1) - r * (r - 1) / 2 + static_cast<std::size_t>(w1);
}

// A Q this much below the sampled face's still counts as "as good": the blended nodes are the
// sampled points up to one rounding of P + (S - P).
constexpr double kQualityTolerance = 1e-9;

// Fold guard (PdePatchOptions::guard_level): builds the blend weights on the guard grid and stores
// them in the patch. `sample` returns false when the sampler failed.
template <class Sample>
bool run_fold_guard(PdePatch& patch, const PdePatchOptions& o, Sample&& sample, PdePatchResult& result) {
  const int g = 1 << o.guard_level;
  const std::size_t nodes = grid_node(g, g, 0) + 1;
  auto on_boundary = [g](int i, int j) { return i == 0 || j == 0 || i + j == g; };
  std::vector<Vec3> sampled(nodes), series(nodes), blended(nodes);
  for (int i = 0; i <= g; ++i)
    for (int j = 0; i + j <= g; ++j) {
      const std::size_t k = grid_node(g, i, j);
      const Vec2 p = parameter_triangle::from_barycentric(
          {static_cast<double>(i) / g, static_cast<double>(j) / g, static_cast<double>(g - i - j) / g});
      if (!sample(p, &sampled[k])) return false;
      series[k] = patch.position(p);
      // The pipeline puts the shared path points on the boundary: the sampled points there.
      blended[k] = on_boundary(i, j) ? sampled[k] : series[k];
    }
  std::vector<double> weight(nodes, 0.0);
  std::vector<char> seed(nodes, 0);
  int corner_reach[3] = {-1, -1, -1};  // nodes this close to corner c are blended fully
  const double cos_max = std::cos(o.guard_max_normal_deviation_deg * std::numbers::pi / 180.0);
  auto refused = [&](std::size_t a, std::size_t b, std::size_t c) {
    const Vec3 &pa = blended[a], &pb = blended[b], &pc = blended[c];
    const Vec3 &sa = sampled[a], &sb = sampled[b], &sc = sampled[c];
    const double q = triangle_quality(pa, pb, pc);
    const double qs = triangle_quality(sa, sb, sc) - kQualityTolerance;
    if (q < qs && (q < o.guard_min_quality || q < o.guard_quality_ratio * qs)) return true;
    const Vec3 n = cross(pb - pa, pc - pa), ns = cross(sb - sa, sc - sa);
    const double nn = norm(n), nns = norm(ns);
    if (nn == 0 || nns == 0) return false;  // a degenerate face is the quality test's business
    return dot(n, ns) < cos_max * nn * nns;
  };
  // w = smoothstep(1 - d / (rings + 1)), d the ring distance to the nearest seed (multi-source BFS
  // on the six-neighbour grid); blended = series + w (sampled - series), exactly sampled at w = 1.
  auto update_blend = [&]() {
    for (int i = 0; i <= g; ++i)
      for (int j = 0; i + j <= g; ++j) {
        const int w[3] = {i, j, g - i - j};
        for (int corner = 0; corner < 3; ++corner)
          if (g - w[corner] <= corner_reach[corner]) seed[grid_node(g, i, j)] = 1;
      }
    std::vector<int> dist(nodes, -1);
    std::vector<std::array<int, 2>> queue;
    for (int i = 0; i <= g; ++i)
      for (int j = 0; i + j <= g; ++j)
        if (seed[grid_node(g, i, j)]) {
          dist[grid_node(g, i, j)] = 0;
          queue.push_back({i, j});
        }
    static constexpr int kSteps[6][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, -1}, {-1, 1}};
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const auto [i, j] = queue[head];
      const int d = dist[grid_node(g, i, j)];
      if (d >= o.guard_rings) continue;
      for (const auto& st : kSteps) {
        const int ni = i + st[0], nj = j + st[1];
        if (ni < 0 || nj < 0 || ni + nj > g) continue;
        const std::size_t k = grid_node(g, ni, nj);
        if (dist[k] >= 0) continue;
        dist[k] = d + 1;
        queue.push_back({ni, nj});
      }
    }
    for (int i = 0; i <= g; ++i)
      for (int j = 0; i + j <= g; ++j) {
        const std::size_t k = grid_node(g, i, j);
        const double x = dist[k] < 0 ? 0.0 : 1.0 - static_cast<double>(dist[k]) / (o.guard_rings + 1);
        weight[k] = dist[k] == 0 ? 1.0 : x * x * (3.0 - 2.0 * x);
        if (on_boundary(i, j)) continue;
        blended[k] = weight[k] == 1.0 ? sampled[k] : series[k] + (sampled[k] - series[k]) * weight[k];
      }
  };
  int refusals = 0;
  for (int round = 0; round <= o.guard_max_rounds; ++round) {
    refusals = 0;
    for (int level = 1; level <= o.guard_level; ++level) {
      const int n = 1 << level, step = g / n;
      auto check = [&](int i0, int j0, int i1, int j1, int i2, int j2) {
        const std::size_t k[3] = {grid_node(g, i0, j0), grid_node(g, i1, j1), grid_node(g, i2, j2)};
        if (!refused(k[0], k[1], k[2])) return;
        ++refusals;
        const int ij[3][2] = {{i0, j0}, {i1, j1}, {i2, j2}};
        for (int c = 0; c < 3; ++c) {
          seed[k[c]] = 1;
          // Hex distance to each corner is g minus that corner's weight.
          const int w[3] = {ij[c][0], ij[c][1], g - ij[c][0] - ij[c][1]};
          for (int corner = 0; corner < 3; ++corner)
            if (g - w[corner] <= o.guard_corner_rings)
              corner_reach[corner] = std::max(corner_reach[corner], g - w[corner]);
        }
      };
      for (int i = 0; i < n; ++i)
        for (int j = 0; i + j < n; ++j) {
          check((i + 1) * step, j * step, i * step, (j + 1) * step, i * step, j * step);
          if (i + j + 2 <= n)
            check((i + 1) * step, j * step, (i + 1) * step, (j + 1) * step, i * step, (j + 1) * step);
        }
    }
    if (round == 0) result.guard_refused_faces = refusals;
    // A refused face whose nodes are all sampled points is the sampled surface's own face: it is
    // never refused, so refusals > 0 always seeds something new.
    if (refusals == 0 || round == o.guard_max_rounds) break;
    ++result.guard_rounds;
    update_blend();
  }
  result.guard_unresolved_faces = refusals;
  result.guard_nodes = static_cast<int>(nodes);
  for (std::size_t k = 0; k < nodes; ++k) {
    result.guard_blended_nodes += weight[k] > 0;
    result.guard_full_nodes += weight[k] == 1.0;
  }
  if (result.guard_blended_nodes > 0) {
    PdePatchBuilder::weights(patch) = weight;
    PdePatchBuilder::weight_g(patch) = g;
  }
  return true;
}

}  // namespace

Result<PdePatchResult> fit_pde_patch(const PdeSampler& sampler, const PdePatchOptions& options) {
  const PdePatchOptions& o = options;
  if (!sampler) return invalid("sampler is empty");
  if (o.modes < 0 || o.modes > kMaxModes) return invalid("modes must be in 0..64");
  if (!(o.a >= kMinRate && o.a <= kMaxA)) return invalid("a must be in 0.05..1000");
  if (!(o.u1 > 0 && o.u1 < o.u2 && o.u2 < 1)) return invalid("u1, u2 must satisfy 0 < u1 < u2 < 1");
  if (o.samples < std::max(3, 2 * o.modes + 1) || o.samples > kMaxSamples)
    return invalid("samples must be >= 2*modes+1, >= 3 and <= 2^20");
  if (o.residual_test_level < -1 || o.residual_test_level > 8)
    return invalid("residual_test_level must be in -1..8");
  // Below 2 even the cubic-like small-rate interpolation (Lebesgue constant 1.63) would be refused.
  if (!(o.max_amplification >= 2.0 && std::isfinite(o.max_amplification)))
    return invalid("max_amplification must be a finite number >= 2");
  if (o.guard_level < -1 || o.guard_level == 0 || o.guard_level > kMaxGuardLevel)
    return invalid("guard_level must be -1 or in 1..7");
  if (!(o.guard_min_quality >= 0 && o.guard_min_quality < 1))
    return invalid("guard_min_quality must be in [0, 1)");
  if (!(o.guard_quality_ratio >= 0 && o.guard_quality_ratio <= 1))
    return invalid("guard_quality_ratio must be in [0, 1]");
  if (!(o.guard_max_normal_deviation_deg > 0 && o.guard_max_normal_deviation_deg <= 180))
    return invalid("guard_max_normal_deviation_deg must be in (0, 180]");
  if (o.guard_rings < 0 || o.guard_rings > kMaxGuardRings) return invalid("guard_rings must be in 0..16");
  if (o.guard_corner_rings < 0 || o.guard_corner_rings > kMaxGuardCornerRings)
    return invalid("guard_corner_rings must be in 0..64");
  if (o.guard_max_rounds < 1 || o.guard_max_rounds > kMaxGuardRounds)
    return invalid("guard_max_rounds must be in 1..1024");

  PdePatchResult result;
  PdePatch& patch = PdePatchBuilder::patch(result);
  result.modes_requested = o.modes;
  const int m_count = o.samples;
  const int n_modes = o.modes;
  const std::array<double, 4> us = {0.0, o.u1, o.u2, 1.0};

  // Sample the four curves: C0 is the single centre point; curves i = 1..3 at M angles.
  std::vector<double> angles(m_count);
  for (int m = 0; m < m_count; ++m) angles[m] = PdePatch::sample_angle(m, m_count);
  std::array<std::vector<Vec3>, 4> curves;
  curves[0].assign(m_count, Vec3{});
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  bool sampler_threw = false;
  auto take = [&](const Vec2& p, Vec3* out) {
    try {
      *out = sampler(p);
    } catch (...) {
      sampler_threw = true;
      return false;
    }
    ++result.sampler_calls;
    if (!finite(*out)) return false;
    for (int c = 0; c < 3; ++c) {
      lo[c] = std::min(lo[c], (*out)[c]);
      hi[c] = std::max(hi[c], (*out)[c]);
    }
    return true;
  };
  const Error non_finite_error = make_error(ErrorKind::cannot_process, "pde_sampler_non_finite",
                                            "the boundary-condition sampler returned a non-finite point");
  const Error threw_error =
      make_error(ErrorKind::cannot_process, "pde_sampler_failed", "the boundary-condition sampler failed");
  auto non_finite = [&]() { return sampler_threw ? threw_error : non_finite_error; };
  Vec3 centre;
  if (!take(Vec2{0, 0}, &centre)) return non_finite();
  std::fill(curves[0].begin(), curves[0].end(), centre);
  for (int i = 1; i < 4; ++i) {
    curves[i].resize(m_count);
    for (int m = 0; m < m_count; ++m)
      if (!take(parameter_triangle::from_polar({us[i], angles[m]}), &curves[i][m])) return non_finite();
  }
  result.patch_diagonal = norm(hi - lo);

  const Error solve_failed = make_error(ErrorKind::cannot_process, "pde_solve_failed",
                                        "a PDE patch coefficient system could not be solved");
  // Centre regularity (PdePatchOptions::centre_regularity): the series is fitted to D = C - S.
  // S is fitted to C1 only: what it misses there is all that h fades away inside C1, and outside
  // C1 the series meets D exactly whatever S does. C1 is a triangle, no conic, so the five
  // quadratic coefficients are determined.
  std::array<std::vector<Vec3>, 4> data = curves;
  Vec3 centre_data = centre;
  if (o.centre_regularity) {
    Eigen::Matrix<double, 5, 5> normal_matrix = Eigen::Matrix<double, 5, 5>::Zero();
    Eigen::Matrix<double, 5, 3> rhs = Eigen::Matrix<double, 5, 3>::Zero();
    for (int m = 0; m < m_count; ++m) {
      const Vec2 p = parameter_triangle::from_polar({o.u1, angles[m]});
      Eigen::Matrix<double, 5, 1> row;
      row << p.x, p.y, p.x * p.x, p.x * p.y, p.y * p.y;
      const Vec3 d = curves[1][m] - centre;
      normal_matrix += row * row.transpose();
      rhs += row * Eigen::RowVector3d(d.x, d.y, d.z);
    }
    const Eigen::Matrix<double, 5, 3> coef = normal_matrix.ldlt().solve(rhs);
    if (!coef.allFinite()) return solve_failed;
    Vec3* ref = PdePatchBuilder::reference(patch);
    ref[0] = centre;
    for (int k = 0; k < 5; ++k) ref[k + 1] = Vec3{coef(k, 0), coef(k, 1), coef(k, 2)};
    PdePatchBuilder::has_reference(patch) = true;
    PdePatchBuilder::fade_u(patch) = o.u1;
    centre_data = Vec3{};
    std::fill(data[0].begin(), data[0].end(), Vec3{});
    for (int i = 1; i < 4; ++i)
      for (int m = 0; m < m_count; ++m)
        data[i][m] -= reference_at(ref, parameter_triangle::from_polar({us[i], angles[m]}));
  }

  // DFT coefficients of each curve for modes 0..N; exact on the samples since M >= 2N+1.
  std::vector<std::array<Vec3, 4>> cos_coef(n_modes + 1), sin_coef(n_modes + 1);
  for (int n = 0; n <= n_modes; ++n) {
    const double scale = (n == 0 ? 1.0 : 2.0) / m_count;
    for (int i = 0; i < 4; ++i) {
      Vec3 c, s;
      if (i == 0) {
        if (n == 0) c = centre_data;  // a point has no oscillating part: exact zeros for n >= 1
      } else {
        for (int m = 0; m < m_count; ++m) {
          c += data[i][m] * std::cos(n * angles[m]);
          s += data[i][m] * std::sin(n * angles[m]);
        }
        c *= scale;
        s *= scale;
      }
      cos_coef[n][i] = c;
      sin_coef[n][i] = s;
    }
  }

  // Mode 0: cubic through the four mean values.
  {
    Mat4 vandermonde;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) vandermonde(i, j) = std::pow(us[i], j);
    Eigen::FullPivLU<Mat4> lu(vandermonde);
    if (!lu.isInvertible()) return solve_failed;
    const auto c = solve_with(lu.inverse(), cos_coef[0]);
    Vec3* a0 = PdePatchBuilder::a0(patch);
    for (int j = 0; j < 4; ++j) a0[j] = c[j];
  }
  auto& rate = PdePatchBuilder::rate(patch);
  auto& alpha = PdePatchBuilder::alpha(patch);
  auto& beta = PdePatchBuilder::beta(patch);
  rate.assign(n_modes, 0.0);
  alpha.assign(n_modes, {});
  beta.assign(n_modes, {});
  for (int n = 1; n <= n_modes; ++n) {
    const double r = o.a * n;
    const ModeSystem sys = mode_system(r, us);
    if (!(sys.lebesgue <= o.max_amplification)) continue;  // dropped: the remainder takes its share
    rate[n - 1] = r;
    alpha[n - 1] = solve_with(sys.inverse, cos_coef[n]);
    beta[n - 1] = solve_with(sys.inverse, sin_coef[n]);
    ++result.modes_used;
  }

  // Remainder rate: a(N+1), lowered (bisection; the Lebesgue constant grows with the rate) when
  // that amplifies beyond the bound.
  double w = o.a * (n_modes + 1);
  ModeSystem rem = mode_system(w, us);
  if (!(rem.lebesgue <= o.max_amplification)) {
    double good = kMinRate, bad = w;
    ModeSystem good_sys = mode_system(good, us);
    for (int it = 0; it < 60 && bad - good > 1e-6 * bad; ++it) {
      const double mid = 0.5 * (good + bad);
      ModeSystem s = mode_system(mid, us);
      if (s.lebesgue <= o.max_amplification) {
        good = mid;
        good_sys = s;
      } else {
        bad = mid;
      }
    }
    w = good;
    rem = good_sys;
    result.remainder_rate_clamped = true;
    if (!rem.inverse.allFinite()) return solve_failed;
  }
  PdePatchBuilder::w(patch) = w;
  PdePatchBuilder::v0(patch) = kFirstSampleAngle;
  result.remainder_rate = w;

  auto& remainder = PdePatchBuilder::remainder(patch);
  remainder.resize(m_count);
  const Vec3* a0 = PdePatchBuilder::a0(patch);
  for (int m = 0; m < m_count; ++m) {
    std::array<Vec3, 4> residual;
    for (int i = 0; i < 4; ++i) residual[i] = data[i][m] - truncated(a0, rate, alpha, beta, us[i], angles[m]);
    remainder[m] = solve_with(rem.inverse, residual);
  }

  // What the fit achieved: exactness on the curves, and distance to the sampler elsewhere.
  const double unit = result.patch_diagonal > 0 ? result.patch_diagonal : 1.0;
  double curve_err = 0;
  for (int i = 0; i < 4; ++i)
    for (int m = 0; m < m_count; ++m)
      curve_err = std::max(curve_err, distance(patch.position_uv(us[i], angles[m]), curves[i][m]));
  result.curve_residual = curve_err / unit;
  if (o.guard_level >= 0 && !run_fold_guard(patch, o, take, result)) return non_finite();
  if (o.residual_test_level >= 0) {
    const int g = 1 << o.residual_test_level;
    double max_err = 0, sum_sq = 0;
    for (int i = 0; i <= g; ++i) {
      for (int j = 0; i + j <= g; ++j) {
        const Vec2 p = parameter_triangle::from_barycentric(
            {static_cast<double>(i) / g, static_cast<double>(j) / g, static_cast<double>(g - i - j) / g});
        Vec3 s;
        if (!take(p, &s)) return non_finite();
        const Vec3 q = patch.position(p);
        const double e = distance(q + (s - q) * patch.blend_weight(p), s);
        max_err = std::max(max_err, e);
        sum_sq += e * e;
        ++result.test_points;
      }
    }
    result.max_residual = max_err / unit;
    result.rms_residual = std::sqrt(sum_sq / result.test_points) / unit;
  }
  if (!std::isfinite(result.curve_residual) || !std::isfinite(result.max_residual)) return solve_failed;
  return result;
}

namespace {

// Linear interpolation of the remainder coefficients at angle v: the two samples and the weight.
struct RemainderSpan {
  std::size_t m0 = 0, m1 = 0;
  double f = 0;
  double dv_scale = 0;  // d f / d v
};

RemainderSpan remainder_span(std::size_t count, double v0, double v) {
  RemainderSpan s;
  const double steps = static_cast<double>(count);
  double t = (v - v0) / kTwoPi;
  t -= std::floor(t);
  double x = t * steps;
  auto m = static_cast<std::size_t>(x);
  if (m >= count) m = count - 1;  // t rounded up to 1
  s.m0 = m;
  s.m1 = (m + 1) % count;
  s.f = x - static_cast<double>(m);
  s.dv_scale = steps / kTwoPi;
  return s;
}

}  // namespace

double PdePatch::sample_angle(int m, int samples) { return kFirstSampleAngle + kTwoPi * m / samples; }

Vec3 PdePatch::position_uv(double u, double v) const {
  const Vec3 d = series_uv(u, v);
  if (!has_reference_) return d;
  return reference_at(reference_, parameter_triangle::from_polar({u, v})) + d * fade_at(u, fade_u_).h;
}

double PdePatch::blend_weight(const Vec2& parameter_point) const {
  if (weights_.empty()) return 0.0;
  // Hat-function interpolation on the guard grid, in the grid coordinates (x, y) = g (b0, b1).
  const int g = weight_g_;
  const auto b = parameter_triangle::to_barycentric(parameter_point);
  double x = std::max(b[0], 0.0) * g, y = std::max(b[1], 0.0) * g;
  if (x + y > g) {
    const double s = g / (x + y);
    x *= s;
    y *= s;
  }
  int i = static_cast<int>(std::floor(x)), j = static_cast<int>(std::floor(y));
  if (i + j >= g) {  // a node on the side opposite corner 2: use the cell below it
    if (i > 0)
      --i;
    else
      --j;
  }
  const double fx = x - i, fy = y - j;
  if (fx + fy <= 1.0)
    return weights_[grid_node(g, i, j)] * (1.0 - fx - fy) + weights_[grid_node(g, i + 1, j)] * fx +
           weights_[grid_node(g, i, j + 1)] * fy;
  return weights_[grid_node(g, i + 1, j + 1)] * (fx + fy - 1.0) +
         weights_[grid_node(g, i + 1, j)] * (1.0 - fy) + weights_[grid_node(g, i, j + 1)] * (1.0 - fx);
}

Vec3 PdePatch::position(const Vec2& parameter_point, const PdeSampler& surface) const {
  const double w = blend_weight(parameter_point);
  // Weights are 1 or 0 exactly away from the fades; a fraction off by rounding is not a blend.
  if (w <= kWeightRounding) return position(parameter_point);
  if (w >= 1.0 - kWeightRounding) return surface(parameter_point);
  const Vec3 p = position(parameter_point);
  return p + (surface(parameter_point) - p) * w;
}

Vec3 PdePatch::series_uv(double u, double v) const {
  Vec3 p = truncated(a0_, rate_, alpha_, beta_, u, v);
  if (remainder_.empty()) return p;
  const RemainderSpan s = remainder_span(remainder_.size(), v0_, v);
  const auto b = basis(w_, u);
  for (int j = 0; j < 4; ++j) p += (remainder_[s.m0][j] * (1.0 - s.f) + remainder_[s.m1][j] * s.f) * b[j];
  return p;
}

Vec3 PdePatch::position(const Vec2& parameter_point) const {
  const auto q = parameter_triangle::to_polar(parameter_point);
  return position_uv(q.u, q.v);
}

void PdePatch::derivatives_uv(double u, double v, Vec3* du, Vec3* dv) const {
  Vec3 pu, pv;
  series_derivatives_uv(u, v, &pu, &pv);
  if (has_reference_) {
    // P = S(u q(v)) + h(u) D(u, v).
    Vec2 q, dq;
    boundary_point_and_derivative(v, &q, &dq);
    Vec3 sx, sy;
    reference_gradient(reference_, q * u, &sx, &sy);
    const Fade f = fade_at(u, fade_u_);
    const Vec3 d = f.dh != 0 ? series_uv(u, v) : Vec3{};
    pu = sx * q.x + sy * q.y + d * f.dh + pu * f.h;
    pv = (sx * dq.x + sy * dq.y) * u + pv * f.h;
  }

  if (du) *du = pu;
  if (dv) *dv = pv;
}

void PdePatch::series_derivatives_uv(double u, double v, Vec3* du, Vec3* dv) const {
  Vec3 pu = a0_[1] + (a0_[2] * 2.0 + a0_[3] * (3.0 * u)) * u;
  Vec3 pv;
  for (std::size_t k = 0; k < rate_.size(); ++k) {
    if (rate_[k] == 0) continue;
    const auto b = basis(rate_[k], u);
    const auto bu = basis_du(rate_[k], u);
    const double n = static_cast<double>(k + 1);
    const double c = std::cos(n * v), s = std::sin(n * v);
    for (int j = 0; j < 4; ++j) {
      pu += alpha_[k][j] * (bu[j] * c) + beta_[k][j] * (bu[j] * s);
      pv += alpha_[k][j] * (-n * b[j] * s) + beta_[k][j] * (n * b[j] * c);
    }
  }
  if (!remainder_.empty()) {
    const RemainderSpan s = remainder_span(remainder_.size(), v0_, v);
    const auto b = basis(w_, u);
    const auto bu = basis_du(w_, u);
    for (int j = 0; j < 4; ++j) {
      const Vec3 r = remainder_[s.m0][j] * (1.0 - s.f) + remainder_[s.m1][j] * s.f;
      const Vec3 r_v = (remainder_[s.m1][j] - remainder_[s.m0][j]) * s.dv_scale;
      pu += r * bu[j];
      pv += r_v * b[j];
    }
  }
  if (du) *du = pu;
  if (dv) *dv = pv;
}

Vec3 PdePatch::normal_uv(double u, double v) const {
  if (u > kCentreU) {
    Vec3 du, dv;
    derivatives_uv(u, v, &du, &dv);
    return normalized(cross(du, dv));
  }
  // At the centre P(u, v) ~ P(0) + u D(v) with D = dP/du(0, v): the tangent plane is spanned by
  // D over all directions. Directions a quarter turn apart are positively oriented like (x, y), so
  // summing D(v) x D(v + pi/2) over six directions gives the limit normal without sign trouble.
  constexpr int kDirections = 6;
  Vec3 n;
  for (int k = 0; k < kDirections; ++k) {
    const double vk = kTwoPi * k / kDirections;
    Vec3 d1, d2;
    derivatives_uv(0.0, vk, &d1, nullptr);
    derivatives_uv(0.0, vk + std::numbers::pi / 2.0, &d2, nullptr);
    n += cross(d1, d2);
  }
  return normalized(n);
}

Vec3 PdePatch::normal(const Vec2& parameter_point) const {
  const auto q = parameter_triangle::to_polar(parameter_point);
  return normal_uv(q.u, q.v);
}

}  // namespace pdemesh
