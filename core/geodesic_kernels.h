// The two geometric kernels of the exact geodesics, shared by both methods (core/geodesic_windows.cpp
// and core/geodesic_front.cpp), where they spend most of their time: where a new window is shorter
// than an old one on their overlap (trimming), and the window that a window's rays make on the next
// edge (crossing a face). Functions with internal linkage: each method's file gets its own copy,
// which the compiler inlines and specialises for that file's callers as when the solver was one
// file (as members of the shared Solver they were not inlined: 6 % more instructions in the
// windows method, callgrind on bunny_hr).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <utility>

#include "core/geodesic_internal.h"

namespace pdemesh::geodesic {
namespace {

// Relative margin (of the distances compared) under which bounds on two windows' distances are
// not trusted to decide a trim: a few hundred rounding errors, far below kTrimTolerance.
constexpr double kBoundMargin = 1e-14;

// The window that the rays of a window (source sigma, origin; its crossing cr) make on edge ce_id
// = ce, one of the two other edges of its face f, when its cone is widened by cone_slack; false
// when they miss it. The child edge's ends p0 (its v[0]) and p1 and the face's third corner are
// given in the window's frame, `reach` is a bound of the distance from the source to the child
// edge's ends (the slack's scale).
inline bool child_across(double sigma, VertexId origin, const Crossing& cr, FaceId f, std::uint32_t ce_id,
                         const Edge& ce, Vec2 p0, Vec2 p1, Vec2 third, double reach, double cone_slack,
                         Window& child) {
  const Vec2 s = cr.s, d0 = cr.d0, d1 = cr.d1;
  const Vec2 q = p1 - p0;
  double lo = 0, hi = 1;
  // cross(d0, P(t) - s) <= slack and -cross(d1, P(t) - s) <= slack: both linear in t.
  auto clip = [&](double a, double k_t, double slack) {
    if (k_t > 0) {
      hi = std::min(hi, (slack - a) / k_t);
    } else if (k_t < 0) {
      lo = std::max(lo, (slack - a) / k_t);
    } else if (a > slack) {
      hi = -1;
    }
  };
  clip(cross2(d0, p0 - s), cross2(d0, q), cone_slack * cr.nd0 * reach);
  clip(-cross2(d1, p0 - s), -cross2(d1, q), cone_slack * cr.nd1 * reach);
  if (!(hi - lo > kMinWidth)) return false;
  // The wedges left between this window and a touching neighbour (Crossing::gap0/gap1): their
  // part of the child edge joins the child (the rays there leave the window's interval at its
  // end point, by a tiny angle: their straight distances are off by its square).
  auto widen = [&](Vec2 d, Vec2 e, Vec2 at, bool at_b1) {
    const double keep_lo = lo, keep_hi = hi;
    lo = 0, hi = 1;
    // Clockwise of d and counterclockwise of e at b1 (mirrored at b0), as half-planes in t.
    const double sgn = at_b1 ? 1.0 : -1.0;
    clip(sgn * cross2(d, p0 - at), sgn * cross2(d, q), 0.0);
    clip(-sgn * cross2(e, p0 - at), -sgn * cross2(e, q), 0.0);
    const double wlo = lo, whi = hi;
    lo = keep_lo, hi = keep_hi;
    if (whi > wlo && wlo <= hi + kMinWidth && whi >= lo - kMinWidth)
      lo = std::min(lo, wlo), hi = std::max(hi, whi);
  };
  if (cr.gap0) widen(d0, cr.e0, s + d0, false);
  if (cr.gap1) widen(d1, cr.e1, s + d1, true);
  const double ql = norm2(q);
  const Vec2 uq = q * (1.0 / ql);
  const Vec2 sc = s - p0;
  // The source must lie on f's side of the child edge (the child propagates away from f).
  // A cone that reaches the child edge only through the slack, at its end vertex, can put it
  // on the other side: such a child describes no straight path and is dropped.
  // A zero-area f has no side: crossing it is crossing straight into the next face, and the
  // source is behind the child edge as seen from there.
  const double f_side = cross2(uq, third - p0);
  double sy_signed = cross2(uq, sc);
  if (std::abs(f_side) <= kDegenerateArea * ql * ql)
    sy_signed = std::abs(sy_signed);
  else if (f_side < 0)
    sy_signed = -sy_signed;
  if (sy_signed < -kConeSlack * reach) return false;
  child.edge = ce_id;
  child.b0 = lo * ce.length;
  child.b1 = hi * ce.length;
  child.sx = dot2(sc, uq);
  child.sy = std::max(0.0, sy_signed);
  child.sigma = sigma;
  child.origin = origin;
  child.side = ce.f[0] == f ? 1 : 0;
  return true;
}

// Splits the overlap [lo, hi] of windows n (new) and o (old) into the parts where n is shorter,
// written to `kept` (an out-parameter: returning the 520-byte struct by value copied it, and
// `Intervals{}` zeroed it, on every overlap). rn0 = |(lo - n.sx, n.sy)|, rn1 the same at hi, ro0
// and ro1 for o: the distances from each source to lo and hi, given (the callers mostly have them).
// Out of line, as when both methods called one copy: inlined into the front method's crossing
// (its one caller there) it saved 2 % of the method's instructions and cost about 2 % of its time.
[[gnu::noinline]] inline void new_wins(const Window& n, const Window& o, double lo, double hi, double rn0,
                                       double rn1, double ro0, double ro1, double edge_len, Intervals& kept) {
  kept.n = 0;
  // g < 0 where the new window is shorter by more than the tolerance.
  auto g = [&](double x) {
    const double dold = window_distance(o, x);
    return window_distance(n, x) - dold + kTrimTolerance * (dold + edge_len);
  };
  // Most overlaps are won or lost as a whole. The distance of a window over [lo, hi] is convex,
  // so its extremes are bounded by the end values and the foot of the source; when these bounds
  // settle the sign of g with a margin far above rounding, the sampling below would find that
  // same sign everywhere, and the answer is known without it.
  // g's values at lo and hi, and +1 / -1 when its slope bounds prove it (and dn - do) strictly
  // increasing / decreasing on [lo, hi].
  double g_lo = 0, g_hi = 0;
  int monotone = 0;
  {
    const double dn0 = n.sigma + rn0, dn1 = n.sigma + rn1;  // window_distance at lo and hi
    const double do0 = o.sigma + ro0, do1 = o.sigma + ro1;
    const double dn_min = n.sx > lo && n.sx < hi ? n.sigma + n.sy : std::min(dn0, dn1);
    const double do_min = o.sx > lo && o.sx < hi ? o.sigma + o.sy : std::min(do0, do1);
    const double dn_max = std::max(dn0, dn1), do_max = std::max(do0, do1);
    const double margin = kBoundMargin * (dn_max + do_max + edge_len);
    if (dn_min - do_max + kTrimTolerance * (do_min + edge_len) >= margin) return;
    if (dn_max - do_min + kTrimTolerance * (do_max + edge_len) < -margin) {
      if (hi - lo > kMinWidth * edge_len) kept.add(lo, hi);
      return;
    }
    // Tighter bounds from the slopes (nine overlaps in ten got past the ones above): a
    // window's distance is convex, so its slope over [lo, hi] lies between its end slopes, and
    // g' = dn' - (1 - tol) do' lies in [s_lo, s_hi]. Between its end values g then stays
    // above the two lines through them with these slopes (and below the other two).
    auto slope = [](double x, double sx, double r, double none) {
      return r > 0 ? std::clamp((x - sx) / r, -1.0, 1.0) : none;
    };
    const double c = 1 - kTrimTolerance;
    const double s_lo = slope(lo, n.sx, rn0, -1.0) - c * slope(hi, o.sx, ro1, 1.0);
    const double s_hi = slope(hi, n.sx, rn1, 1.0) - c * slope(lo, o.sx, ro0, -1.0);
    const double g0 = dn0 - c * do0 + kTrimTolerance * edge_len,
                 g1 = dn1 - c * do1 + kTrimTolerance * edge_len;
    const double width = hi - lo;
    // Lowest value of a function with end values ga, gb over [lo, hi] and slope in [sl, sh].
    auto lowest = [width](double ga, double gb, double sl, double sh) {
      if (sl >= 0) return ga;
      if (sh <= 0) return gb;
      const double t = std::clamp((ga - gb + sh * width) / (sh - sl), 0.0, width);
      return std::max(ga + sl * t, gb - sh * (width - t));
    };
    if (lowest(g0, g1, s_lo, s_hi) >= margin) return;
    if (-lowest(-g0, -g1, -s_hi, -s_lo) < -margin) {
      if (hi - lo > kMinWidth * edge_len) kept.add(lo, hi);
      return;
    }
    g_lo = g0, g_hi = g1;
    if (s_lo > 2 * kTrimTolerance)
      monotone = 1;
    else if (s_hi < -2 * kTrimTolerance)
      monotone = -1;
  }
  std::array<double, 16> xs{lo, hi};
  int count = 2;
  auto add_split = [&](double x) {
    if (x > lo && x < hi && count < static_cast<int>(xs.size())) xs[count++] = x;
  };
  // Candidate crossings: sigma_n + |(x - pn, hn)| = sigma_o + |(x - po, ho)|. In y = x - po,
  // squaring twice gives a quadratic whose real roots include every crossing. Spurious roots are
  // harmless (each piece is classified by evaluating both distances); missed roots are not, so
  // the equal-sigma case (the most common one: one pseudo-source, two unfoldings) is solved as
  // the linear equation it is, a slightly negative discriminant counts as a double root, and each
  // root is polished by Newton steps on the unsquared equation.
  const double a = o.sigma - n.sigma;
  const double pn = n.sx - o.sx;
  const double alpha = -2.0 * pn;
  const double beta = pn * pn + n.sy * n.sy - o.sy * o.sy - a * a;
  auto polish = [&](double y) {
    double x = y + o.sx;
    for (int it = 0; it < 3; ++it) {
      const double rn = len2(x - n.sx, n.sy), ro = len2(x - o.sx, o.sy);
      if (!(rn > 0) || !(ro > 0)) break;
      const double h = (n.sigma + rn) - (o.sigma + ro);
      // Equal to a few rounding errors: a Newton step could only move x by about as much.
      if (std::abs(h) <= 4e-16 * (n.sigma + rn + o.sigma + ro)) break;
      const double dh = (x - n.sx) / rn - (x - o.sx) / ro;
      if (!(std::abs(dh) > 1e-300)) break;
      const double step = h / dh;
      if (!std::isfinite(step)) break;
      // Converged to the last bit: further steps would repeat this one exactly.
      if (x - step == x) break;
      x -= step;
    }
    if (std::isfinite(x)) add_split(x);
  };
  if (std::abs(a) <= 1e-15 * (std::abs(n.sigma) + std::abs(o.sigma))) {
    if (alpha != 0) polish(-beta / alpha);
  } else {
    const double qa = alpha * alpha - 4 * a * a, qb = 2 * alpha * beta,
                 qc = beta * beta - 4 * a * a * o.sy * o.sy;
    if (qa != 0) {
      double disc = qb * qb - 4 * qa * qc;
      if (disc < 0 && disc >= -1e-9 * (qb * qb + std::abs(4 * qa * qc))) disc = 0;
      if (disc >= 0) {
        const double sq = std::sqrt(disc);
        const double q = -0.5 * (qb + (qb >= 0 ? sq : -sq));
        if (q != 0) {
          polish(q / qa);
          polish(qc / q);
        } else {
          polish(0.0);
        }
      }
    } else if (qb != 0) {
      polish(-qc / qb);
    }
  }
  for (int i = 1; i < count; ++i)  // a handful of values: insertion sort
    for (int j = i; j > 0 && xs[j] < xs[j - 1]; --j) std::swap(xs[j], xs[j - 1]);
  // Crossing windows (nine in ten of the overlaps that get here): dn - do is monotone, its one
  // root lies in (lo, hi) and g changes sign, so the new window is shorter on one side of the
  // root only. No crossing can have been missed, and the sampling below is not needed. (The
  // root is where the two are equal; the tolerance would move the cut by at most tolerance /
  // slope, within which neither is shorter by more than the tolerance.)
  if (monotone != 0 && count == 3 && (g_lo < 0) != (g_hi < 0)) {
    const double x = xs[1];
    const double a = g_lo < 0 ? lo : x, b = g_lo < 0 ? x : hi;
    if (b - a > kMinWidth * edge_len) kept.add(a, b);
    return;
  }
  // Guard against a crossing the algebra still missed: three samples per piece must agree,
  // otherwise the sign change between two of them is found by bisection.
  std::array<double, 16> cut{};
  // A piece left whole keeps its middle sample, so that the classification below can reuse
  // it where it is the very same point (g is then the same value).
  std::array<double, 16> mid_x;
  std::array<std::uint8_t, 16> mid_known{}, mid_in;
  int cuts = 0;
  for (int i = 0; i + 1 < count; ++i) {
    const double x0 = xs[i], x1 = xs[i + 1];
    const int piece = cuts;
    cut[cuts++] = x0;
    if (!(x1 - x0 > 0)) continue;
    double prev_x = x0 + 0.25 * (x1 - x0);
    bool prev_in = g(prev_x) < 0;
    for (int k = 2; k <= 3; ++k) {
      const double x = x0 + 0.25 * k * (x1 - x0);
      const bool in = g(x) < 0;
      if (k == 2) mid_x[piece] = x, mid_in[piece] = in;
      if (in != prev_in && cuts < static_cast<int>(cut.size()) - 2) {
        double l = prev_x, r = x;
        for (int it = 0; it < 60 && r - l > 1e-15 * edge_len; ++it) {
          const double mid = 0.5 * (l + r);
          ((g(mid) < 0) == prev_in ? l : r) = mid;
        }
        cut[cuts++] = 0.5 * (l + r);
      }
      prev_x = x;
      prev_in = in;
    }
    mid_known[piece] = cuts == piece + 1;
  }
  cut[cuts++] = hi;
  Intervals out;
  for (int i = 0; i + 1 < cuts; ++i) {
    const double x0 = cut[i], x1 = cut[i + 1];
    if (!(x1 - x0 > 0)) continue;
    const double xm = 0.5 * (x0 + x1);
    if (mid_known[i] && xm == mid_x[i] ? mid_in[i] != 0 : g(xm) < 0) {
      if (out.n > 0 && out.v[out.n - 1][1] >= x0) {
        out.v[out.n - 1][1] = x1;
      } else {
        out.add(x0, x1);
      }
    }
  }
  // Slivers below the minimum width are not worth a window of their own.
  const double min_width = kMinWidth * edge_len;
  for (int i = 0; i < out.n; ++i)
    if (out.v[i][1] - out.v[i][0] > min_width) kept.add(out.v[i][0], out.v[i][1]);
}

// The same, computing those distances.
inline void new_wins(const Window& n, const Window& o, double lo, double hi, double edge_len,
                     Intervals& kept) {
  new_wins(n, o, lo, hi, len2(lo - n.sx, n.sy), len2(hi - n.sx, n.sy), len2(lo - o.sx, o.sy),
           len2(hi - o.sx, o.sy), edge_len, kept);
}

}  // namespace
}  // namespace pdemesh::geodesic
