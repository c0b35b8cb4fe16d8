// Path tracing for the exact geodesics (core/geodesic.h, GeodesicSolver::trace_path): from a
// vertex, follow its record back to the source: along the straight line to the record's unfolded
// source, face after face, to the pseudo-source it came from, and so on until the source.
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "core/geodesic_internal.h"

namespace pdemesh::geodesic {

// An edge crossing within this fraction of the edge's length of a vertex is reported
// as passing through the vertex (a geodesic along a grid diagonal passes exactly through vertices).
constexpr double kVertexSnap = 1e-10;
// The unfolded source is recognised as a corner of the current face when it lies
// within this fraction of the face's perimeter from it (unfolding errors are ~1e-14 per face; a
// geodesic that wraps around and meets the corner's unfolding elsewhere is farther by far).
constexpr double kSourceMatch = 1e-6;
// Tolerance on the edge parameter and on the ray parameter when choosing where the
// straight line leaves a face.
constexpr double kCrossingTolerance = 1e-9;
// The current point counts as lying on a side of the face within this fraction of
// the face's perimeter (it was computed on that side, so only rounding separates them).
constexpr double kOnSide = 1e-12;

void Solver::append(std::vector<SurfacePoint>& path, const SurfacePoint& p) {
  if (p.kind == SurfacePoint::Kind::vertex && !path.empty() &&
      path.back().kind == SurfacePoint::Kind::vertex && path.back().vertex == p.vertex)
    return;
  path.push_back(p);
}

// Whether p lies in the laid-out face, or within `tol` of it.
bool Solver::point_in_face(const WalkFace& wf, Vec2 p, double tol) {
  // Within tol of a side (a zero-area face has no inside: only this).
  for (int j = 0; j < 3; ++j) {
    const Vec2 a = wf.p[j], q = wf.p[(j + 1) % 3] - a;
    const double qq = dot2(q, q);
    const double t = qq > 0 ? std::clamp(dot2(p - a, q) / qq, 0.0, 1.0) : 0.0;
    if (norm2(a + q * t - p) <= tol) return true;
  }
  const double area2 = cross2(wf.p[1] - wf.p[0], wf.p[2] - wf.p[0]);
  if (!(std::abs(area2) > 0)) return false;
  const double sgn = area2 > 0 ? 1.0 : -1.0;
  for (int j = 0; j < 3; ++j) {
    const Vec2 a = wf.p[j], b = wf.p[(j + 1) % 3];
    if (sgn * cross2(b - a, p - a) < 0) return false;
  }
  return true;
}

// Walks from vertex `from` along the straight unfolded line to the record's source; appends the
// edge crossings and the end point. Returns false when the walk does not arrive.
bool Solver::walk(VertexId from, const Record& r, std::vector<SurfacePoint>& path) const {
  const Vec2 s{r.sx, -r.sy};
  WalkFace wf;
  if (!start_face(r, wf)) return false;
  int at = -1;
  for (int k = 0; k < 3; ++k)
    if (wf.c[k] == from) at = k;
  if (at < 0) return false;
  Vec2 p = wf.p[at];
  int entry = -1;  // edge (corner j, j+1) we came in through
  const std::size_t max_steps = 4 * faces.size() + 16;
  for (std::size_t step = 0; step < max_steps; ++step) {
    const double perimeter = norm2(wf.p[1] - wf.p[0]) + norm2(wf.p[2] - wf.p[1]) + norm2(wf.p[0] - wf.p[2]);
    if (r.origin != kInvalidId) {
      for (int k = 0; k < 3; ++k) {
        if (wf.c[k] == r.origin && norm2(wf.p[k] - s) <= kSourceMatch * perimeter) {
          append(path, SurfacePoint::at_vertex(r.origin));
          return true;
        }
      }
      // A pseudo-source on the line of an edge of this face (it emitted across a zero-area face
      // into this one, see emit()): the line ends inside the face, at the origin.
      if (point_in_face(wf, s, kSourceMatch * perimeter)) {
        append(path, SurfacePoint::at_vertex(r.origin));
        return true;
      }
    } else if (wf.f == source_faces[0] || wf.f == source_faces[1]) {
      path.push_back(source_point);
      return true;
    }
    const Vec2 dir = s - p;
    const double dir_len = norm2(dir);
    int best = -1;
    double best_t = 0;
    // P on a side of the face (at a vertex, or on the entry edge): the line leaves through that
    // side right away when it points to the side's outer half-plane. This is what walks the fan
    // around a vertex the path passes through, in the right rotational direction.
    for (int j = 0; j < 3 && best < 0; ++j) {
      if (j == entry) continue;
      const Vec2 q0 = wf.p[j], q = wf.p[(j + 1) % 3] - q0;
      const double ql2 = dot2(q, q);
      if (!(ql2 > 0)) continue;
      const double t = std::clamp(dot2(p - q0, q) / ql2, 0.0, 1.0);
      if (norm2(q0 + q * t - p) > kOnSide * perimeter) continue;
      const double inner = cross2(q, wf.p[(j + 2) % 3] - q0);
      const double out = cross2(q, dir);
      if (std::abs(out) <= kOnSide * std::sqrt(ql2) * dir_len) continue;  // runs along the side
      if ((inner > 0 && out < 0) || (inner < 0 && out > 0)) best = j, best_t = t;
    }
    if (best < 0) {
      double best_u = -kInf;
      int fallback = -1;
      double fallback_violation = kInf, fallback_t = 0;
      for (int j = 0; j < 3; ++j) {
        if (j == entry) continue;
        const Vec2 q0 = wf.p[j], q = wf.p[(j + 1) % 3] - q0;
        const double den = cross2(dir, q);
        if (den == 0) continue;
        const double uu = cross2(q0 - p, q) / den;
        const double t = cross2(q0 - p, dir) / den;
        if (t >= -kCrossingTolerance && t <= 1 + kCrossingTolerance && uu >= -kCrossingTolerance) {
          if (uu > best_u) best = j, best_u = uu, best_t = t;
        } else {
          const double violation = std::max({-t, t - 1, -uu, 0.0});
          if (violation < fallback_violation) fallback = j, fallback_violation = violation, fallback_t = t;
        }
      }
      if (best < 0) {
        if (fallback < 0) return false;
        best = fallback;
        best_t = fallback_t;
      }
    }
    const double t = std::clamp(best_t, 0.0, 1.0);
    const VertexId qa = wf.c[best], qb = wf.c[(best + 1) % 3];
    if (t <= kVertexSnap) {
      append(path, SurfacePoint::at_vertex(qa));
    } else if (t >= 1 - kVertexSnap) {
      append(path, SurfacePoint::at_vertex(qb));
    } else {
      path.push_back(SurfacePoint::on_edge(qa, qb, t));
    }
    const Vec2 q0 = wf.p[best], q1 = wf.p[(best + 1) % 3];
    p = q0 + (q1 - q0) * t;
    // Unfold the face across the crossed edge.
    const Edge& ce = edges[face_edges[wf.f][best]];
    const int side = ce.f[0] == wf.f ? 1 : 0;
    const FaceId g = ce.f[side];
    if (g == kInvalidId) return false;
    const VertexId n = ce.opp[side];
    const Vec3 qa3 = pos[qa];
    const double len = distance(qa3, pos[qb]);
    const Vec2 q = q1 - q0;
    const double ql = norm2(q);
    if (!(len > 0) || !(ql > 0)) return false;
    const Vec3 u3 = (pos[qb] - qa3) / len;
    const Vec3 an = pos[n] - qa3;
    const double along = dot(an, u3), perp = norm(cross(u3, an));
    const Vec2 uq = q * (1.0 / ql), nq{-uq.y, uq.x};
    double third_side = cross2(q, wf.p[(best + 2) % 3] - q0);
    if (std::abs(third_side) <= 1e-14 * ql * ql) third_side = -cross2(q, s - q0);
    const Vec2 np = q0 + uq * along + nq * (third_side > 0 ? -perp : perp);
    WalkFace next;
    next.f = g;
    int next_entry = -1;
    for (int k = 0; k < 3; ++k) {
      const VertexId v = faces[g][k];
      next.c[k] = v;
      next.p[k] = v == qa ? q0 : (v == qb ? q1 : np);
    }
    for (int k = 0; k < 3; ++k) {
      const VertexId x = next.c[k], y = next.c[(k + 1) % 3];
      if ((x == qa && y == qb) || (x == qb && y == qa)) next_entry = k;
    }
    wf = next;
    entry = next_entry;
  }
  return false;
}

Result<std::vector<SurfacePoint>> Solver::trace(VertexId target) const {
  if (!has_run)
    return make_error(ErrorKind::invalid_option, "geodesic_no_propagation",
                      "trace_path needs a propagate() first");
  if (target >= pos.size())
    return make_error(ErrorKind::invalid_option, "geodesic_bad_target", "the target vertex does not exist");
  if (!complete && !(dist[target] <= settled) && !(last_targets_final && is_target[target]))
    return make_error(ErrorKind::cannot_process, "geodesic_target_not_settled",
                      "the propagation stopped before the target's distance was final");
  if (!std::isfinite(dist[target]))
    return make_error(ErrorKind::cannot_process, "geodesic_unreachable",
                      "the target is not reachable from the source");
  std::vector<SurfacePoint> path;
  path.push_back(SurfacePoint::at_vertex(target));
  VertexId cur = target;
  for (std::size_t guard = 0; guard <= pos.size() + 1; ++guard) {
    const Record& r = rec[cur];
    switch (r.kind) {
      case Record::source: return path;
      case Record::direct:
        if (r.origin == kInvalidId) {
          path.push_back(source_point);
          return path;
        }
        append(path, SurfacePoint::at_vertex(r.origin));
        cur = r.origin;
        break;
      case Record::window:
        if (!walk(cur, r, path)) break;
        if (r.origin == kInvalidId) return path;
        cur = r.origin;
        continue;
      case Record::none: break;
    }
    if (r.kind == Record::window || r.kind == Record::none) {
      return make_error(ErrorKind::internal, "geodesic_trace_failed",
                        "the shortest path could not be traced back to the source");
    }
  }
  return make_error(ErrorKind::internal, "geodesic_trace_failed",
                    "the shortest path did not reach the source");
}

}  // namespace pdemesh::geodesic
