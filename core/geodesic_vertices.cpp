// Vertex distances and pseudo-sources of the exact geodesics, shared by both methods: offer()
// keeps a vertex's shortest distance with the record of how it was reached (a window, straight
// from the source, or directly from a neighbour) and notices ties of distinct geodesics; emit()
// restarts the front at a pseudo-source (saddle, boundary or degenerate-neighbourhood vertex)
// with windows into its shadow only: the directions in which a shortest path can bend there
// (Mitchell, Mount, Papadimitriou; Surazhsky et al. §3).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include "core/geodesic_internal.h"

namespace pdemesh::geodesic {

// Pseudo-sources emit windows only into their shadow: the directions that make an angle of at
// least pi on both sides with the incoming geodesic (a shortest path can bend at a vertex only
// there; Mitchell-Mount-Papadimitriou). The shadow is widened by this margin (radians) against
// rounding in the incoming direction; emitting a little more is always correct.
constexpr double kShadowMargin = 1e-3;
// Distances within this relative amount count as ties: a pseudo-source reached by two geodesics
// of (nearly) equal length has two incoming directions and emits everywhere. Its event is also
// delayed by this much so that every tie has arrived before it emits.
constexpr double kTie = 1e-9;

// First write to v in this query: record it for the next reset and settle its pseudo-source
// flag (a vertex between allowed and forbidden faces lies on the region's boundary).
void Solver::touch(VertexId v) {
  vstamp[v] = query_stamp;
  touched_vertices.push_back(v);
  std::uint8_t p = vflags[v];
  if (mask != Mask::none) {
    bool any_in = false, any_out = false;
    for (std::uint32_t i = vf_offset[v]; i < vf_offset[v + 1]; ++i)
      (mask_allows(vf_faces[i]) ? any_in : any_out) = true;
    if (any_in && any_out) p = 1;
  }
  pseudo[v] = p;
}

// Angle, in v's fan, of the direction from v back along its shortest path; false if unknown.
bool Solver::incoming_angle(VertexId v, const Record& r, double& theta) const {
  const std::uint32_t b = fan_offset[v], e_ = fan_offset[v + 1];
  if (b == e_) return false;
  if (r.kind == Record::direct) {
    if (r.origin == kInvalidId) return false;
    for (std::uint32_t i = b; i < e_; ++i) {
      if (fan[i].first == r.origin) return theta = fan[i].start, true;
      if (fan[i].second == r.origin) return theta = fan[i].start + fan[i].angle, true;
    }
    return false;
  }
  WalkFace wf;
  if (r.kind != Record::window || !start_face(r, wf)) return false;
  auto p2 = [&](VertexId x) { return wf.p[x == wf.c[0] ? 0 : x == wf.c[1] ? 1 : 2]; };
  for (std::uint32_t i = b; i < e_; ++i) {
    if (fan[i].face != wf.f) continue;
    const Vec2 pv = p2(v), e1 = p2(fan[i].first) - pv, e2 = p2(fan[i].second) - pv;
    const Vec2 dir = Vec2{r.sx, -r.sy} - pv;
    const double sgn = cross2(e1, e2) >= 0 ? 1.0 : -1.0;
    theta = fan[i].start + std::atan2(sgn * cross2(e1, dir), dot2(e1, dir));
    return true;
  }
  return false;
}

// Two records of (nearly) the same distance that arrive from different directions.
bool Solver::distinct_directions(VertexId v, const Record& a, const Record& b) const {
  double ta = 0, tb = 0;
  // The same record twice (adjacent pieces of one trimmed window both reach v, or a pseudo-source
  // offers a neighbour from both faces of their edge): one direction. (When its angle cannot be
  // told, v emits everywhere anyway: emit() needs the angle of its record to limit the shadow.)
  if (a.kind == b.kind && a.window_side == b.window_side && a.start_side == b.start_side &&
      a.edge == b.edge && a.origin == b.origin && a.sx == b.sx && a.sy == b.sy)
    return false;
  if (!incoming_angle(v, a, ta) || !incoming_angle(v, b, tb)) return true;
  double diff = std::abs(ta - tb);
  if (fan_closed[v]) {
    const std::uint32_t last = fan_offset[v + 1] - 1;
    const double total = fan[last].start + fan[last].angle;
    diff = std::fmod(diff, total);
    diff = std::min(diff, total - diff);
  }
  return diff > kShadowMargin;
}

// A path of length d to v, reached as r says. A pseudo-source reached by two geodesics of
// (nearly) the same length from distinct directions is tied (it emits everywhere). The windows
// method schedules the vertex's event; the front method queues it, or, when it has already
// emitted (settled), has it emit again once it got shorter or tied (later, not from inside a
// crossing: a chain of such vertices would otherwise recurse).
void Solver::offer(VertexId v, double d, const Record& r) {
  if (vstamp[v] != query_stamp) touch(v);
  if (!(d < dist[v])) {
    if (pseudo[v] && !tied[v] && d <= dist[v] * (1 + kTie) && distinct_directions(v, r, rec[v])) {
      tied[v] = 1;
      if (front_mode && front_settled[v]) front_reemit.push_back(v);
    }
    return;
  }
  const double old = dist[v];
  bool emit_again = false;
  if (pseudo[v]) {
    const bool near = std::isfinite(old) && d >= old * (1 - kTie);
    const bool was_tied = tied[v];
    tied[v] = near && (tied[v] || distinct_directions(v, r, rec[v]));
    emit_again = d < old * (1 - kTrimTolerance) || (tied[v] && !was_tied);
  }
  dist[v] = d;
  rec[v] = r;
  if (front_mode) {
    if (!front_settled[v])
      heap.push({d, v, 0});
    else if (emit_again)
      front_reemit.push_back(v);
    return;
  }
  if (is_target[v]) targets_dirty = true;
  const double key = d * (1 + kTie);
  if (pseudo[v] && key < event_key[v] - kTrimTolerance * d) {
    event_key[v] = key;
    heap.push({key, v | kVertexEventBit, 0});
  }
}

// A pseudo-source: a window on the far edge of every face around v, and its neighbours directly.
void Solver::emit(VertexId v) {
  ++stats.pseudo_sources;
  const double sigma = dist[v];
  // The shadow, as angular intervals of v's fan (everything when it cannot be told).
  double theta = 0;
  const bool limited = !tied[v] && vflags[v] == pseudo[v] && incoming_angle(v, rec[v], theta);
  std::array<std::array<double, 2>, 2> shadow{};
  int shadows = 0;
  double total = 0;
  if (limited) {
    const std::uint32_t last = fan_offset[v + 1] - 1;
    total = fan[last].start + fan[last].angle;
    if (fan_closed[v]) {
      shadow[shadows++] = {theta + kPi - kShadowMargin, theta + total - kPi + kShadowMargin};
    } else {
      shadow[shadows++] = {theta + kPi - kShadowMargin, kInf};
      shadow[shadows++] = {-kInf, theta - kPi + kShadowMargin};
    }
  }
  // Emits the window of face g's far edge, restricted to the shadow's directions.
  auto emit_face = [&](FaceId g, std::uint32_t far_edge) {
    if (!limited) {
      emit_window_from_point(far_edge, g, pos[v], sigma, v, 0.0, 1.0);
      return;
    }
    for (std::uint32_t i = fan_offset[v]; i < fan_offset[v + 1]; ++i) {
      const FanEntry& fe = fan[i];
      if (fe.face != g) continue;
      const double lo = fe.start, hi = fe.start + fe.angle;
      const Edge& e = edges[far_edge];
      const Vec2 F{fe.l1, 0}, Q = fe.q;
      auto param = [&](double phi) {  // where the ray at angle phi from (v, first) meets the far edge
        if (phi <= 0) return 0.0;
        if (phi >= fe.angle) return 1.0;
        const Vec2 dir{std::cos(phi), std::sin(phi)};
        const double den = cross2(Q - F, dir);
        if (!(std::abs(den) > 0)) return phi < 0.5 * fe.angle ? 0.0 : 1.0;
        return std::clamp(cross2(dir, F) / den, 0.0, 1.0);
      };
      for (int k = 0; k < shadows; ++k) {
        for (int wrap = -1; wrap <= 1; ++wrap) {
          if (!fan_closed[v] && wrap != 0) continue;
          const double shift = wrap * total;
          const double a = std::max(lo, shadow[k][0] + shift), b = std::min(hi, shadow[k][1] + shift);
          if (!(a <= b)) continue;
          double t0 = param(a - lo), t1 = param(b - lo);
          if (e.v[0] != fe.first) std::swap(t0, t1), t0 = 1 - t0, t1 = 1 - t1;
          emit_window_from_point(far_edge, g, pos[v], sigma, v, t0, t1);
        }
      }
      return;
    }
    emit_window_from_point(far_edge, g, pos[v], sigma, v, 0.0, 1.0);
  };
  for (std::uint32_t i = vf_offset[v]; i < vf_offset[v + 1]; ++i) {
    const FaceId g = vf_faces[i];
    if (!face_allowed(g)) continue;
    int k = 0;
    while (k < 3 && faces[g][k] != v) ++k;
    if (k == 3) continue;
    for (int j = 1; j <= 2; ++j) {
      const VertexId n = faces[g][(k + j) % 3];
      offer(n, sigma + distance(pos[v], pos[n]), direct_record(v));
    }
    const std::uint32_t far_edge = face_edges[g][(k + 1) % 3];
    // v on the line of its far edge (a zero-area face): a window there would have its source on
    // the edge, and its rays would run along it; it reaches the face beyond only through the
    // source point itself, which the trimming can take from it at a tie. So v emits into that
    // face directly, as a point of its edge does (everywhere: always correct).
    if (const FaceId beyond = on_far_edge_line(g, far_edge, v); beyond != kInvalidId) {
      if (face_allowed(beyond)) {
        for (int j = 0; j < 3; ++j) {
          const std::uint32_t be = face_edges[beyond][j];
          if (be != far_edge) emit_window_from_point(be, beyond, pos[v], sigma, v, 0.0, 1.0);
        }
      }
      continue;
    }
    emit_face(g, far_edge);
  }
}

// The face across far_edge from g when v (a corner of g) lies on far_edge's line within the
// degenerate-face tolerance; kInvalidId otherwise.
FaceId Solver::on_far_edge_line(FaceId g, std::uint32_t far_edge, VertexId v) const {
  const Edge& e = edges[far_edge];
  if (!(e.length > tiny_edge)) return kInvalidId;
  const Vec3 a3 = pos[e.v[0]];
  const Vec3 u = (pos[e.v[1]] - a3) / e.length;
  const double off = norm(cross(u, pos[v] - a3));
  if (off > kDegenerateArea * e.length) return kInvalidId;
  // Strictly between the edge's ends: at an end (a zero-length edge) the window there is a
  // vertex's own emission, and the rule for tiny edges handles it.
  const double along = dot(u, pos[v] - a3) / e.length;
  if (!(along > kEndpointTolerance && along < 1 - kEndpointTolerance)) return kInvalidId;
  return e.f[0] == g ? e.f[1] : e.f[0];
}

// A window covering edge `edge_id` whose source is the 3D point p of face g (on g's side).
// t0, t1: the covered part of the edge, as fractions from e.v[0].
void Solver::emit_window_from_point(std::uint32_t edge_id, FaceId g, const Vec3& p, double sigma,
                                    VertexId origin, double t0, double t1) {
  Window w;
  if (!window_from_point(edge_id, g, p, sigma, origin, t0, t1, w)) return;
  if (front_mode)
    front_append(w);
  else
    insert(w);
}

bool Solver::window_from_point(std::uint32_t edge_id, FaceId g, const Vec3& p, double sigma, VertexId origin,
                               double t0, double t1, Window& w) const {
  const Edge& e = edges[edge_id];
  if (e.length <= tiny_edge || !(t1 - t0 > kMinWidth)) return false;
  const Vec3 a3 = pos[e.v[0]];
  const Vec3 u = (pos[e.v[1]] - a3) / e.length;
  const Vec3 ap = p - a3;
  w.edge = edge_id;
  w.b0 = t0 * e.length;
  w.b1 = t1 * e.length;
  w.sx = dot(ap, u);
  w.sy = norm(cross(u, ap));
  w.sigma = sigma;
  w.origin = origin;
  w.side = e.f[0] == g ? 1 : 0;
  return true;
}

}  // namespace pdemesh::geodesic
