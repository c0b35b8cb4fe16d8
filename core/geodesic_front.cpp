// The front method (GeodesicMethod::front): vertex-oriented triangle propagation, after Qin, Han,
// Yu, Yu, Zhang, "Fast and exact discrete geodesic computation based on triangle-oriented
// wavefront propagation" (SIGGRAPH 2016), written from the paper's ideas. The windows are the
// windows method's, but a window is only a crossing still to be made: every edge has one list per
// side of the windows waiting to cross into that side's face. A list crosses its face as one
// batch and is then empty; its windows are trimmed against each other only (front_trim), never
// against those that crossed before. The queue entry, run splice and retirement per window of the
// windows method are gone. What keeps the number of windows down (1.30 M on bunny_hr, as many as
// the windows method's):
// - The trimming within a list: a list gathers the children of the two other edges of the face
//   behind, whose rays overlap.
// - A window is dropped when a path through an end vertex of its edge is shorter at every point
//   of it (dominated()).
// - One angle, one split: of a list's windows, the one with the shortest path to the face's
//   opposite vertex c cuts the face along that path, from the point sp where it crosses the
//   edge to c. A ray of any window that crosses this path is at least as long as the path there
//   (else the ray followed by the path's rest would reach c sooner than the shortest path
//   through the list), so from there on it lies on no shortest path: what lies before sp goes
//   on only through the child edge at v[0], what lies after sp only through the one at v[1].
// - A list crosses only once an end of its edge is settled, and vertices are settled in order
//   of distance (a vertex queue), so windows cross in about the order of their distance and the
//   dominance test meets good vertex distances.
// The order is only about right, so a settled vertex can still get a shorter distance; a
// pseudo-source then emits again (into its shadow, with emit(); a tie that arrives after it
// emitted makes it emit everywhere).
// Exact at the vertices: every window is a real path and every rule drops only rays that lie on
// no shortest path. The tests compare it with the windows method and with CGAL; on the dragon it
// agrees with the published VTP code to 3e-13 at all 435k vertices.
#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include "core/geodesic_internal.h"
#include "core/geodesic_kernels.h"

namespace pdemesh::geodesic {

std::uint32_t Solver::front_new(const Window& w) {
  std::uint32_t id;
  if (!front_free_ids.empty()) {
    id = front_free_ids.back();
    front_free_ids.pop_back();
    front_pool[id] = w;
  } else {
    id = static_cast<std::uint32_t>(front_pool.size());
    front_pool.push_back(w);
    front_next.push_back(kNoWindow);
    front_r.push_back({});
  }
  ++stats.windows_created;
  ++alive_windows;
  stats.windows_peak = std::max(stats.windows_peak, alive_windows);
  return id;
}

void Solver::front_free(std::uint32_t id) {
  --alive_windows;
  front_free_ids.push_back(id);
}

// Appends w to its list; a vertex it reaches at an end gets its distance, except `known` and
// `known2`: vertices its parent window gave the same distance along the same line (the top of
// the face it crossed, which both children of the split reach, or an end of the parent's edge
// where the parent began). Offering them again is a tie of a geodesic with itself, and telling
// that from a real tie costs two angle computations.
void Solver::front_append(Window w, VertexId known, VertexId known2) {
  const Edge& e = edges[w.edge];
  const double len = e.length;
  const std::uint8_t came_from = static_cast<std::uint8_t>(1 - w.side);
  if (w.b0 <= kEndpointTolerance * len) {
    w.b0 = 0;
    if (e.v[0] != known && e.v[0] != known2)
      offer(e.v[0], window_distance(w, 0), window_record(w, came_from));
  }
  if (w.b1 >= (1 - kEndpointTolerance) * len) {
    w.b1 = len;
    if (e.v[1] != known && e.v[1] != known2)
      offer(e.v[1], window_distance(w, len), window_record(w, came_from));
  }
  const FaceId f = e.f[w.side];
  if (!face_allowed(f)) return;  // a boundary edge: nothing to cross into
  const std::uint32_t id = front_new(w);
  front_next[id] = kNoWindow;
  front_r[id] = {len2(w.b0 - w.sx, w.sy), len2(w.b1 - w.sx, w.sy)};
  FrontList& list = front_lists[w.edge][w.side];
  if (list.tail == kNoWindow) {
    list.head = id;
  } else {
    front_next[list.tail] = id;
  }
  list.tail = id;
  if (!list.queued) {
    if (front_settled[e.v[0]] || front_settled[e.v[1]]) {
      list.queued = true;
      front_fifo.push_back(w.edge * 2 + w.side);
    } else {
      front_waiting[w.edge] |= static_cast<std::uint8_t>(1u << w.side);
    }
  }
}

// Trims the windows of one list against each other, as insert() does on an edge, so that each
// point of the edge keeps the shortest of them: a list gathers the windows of several crossings
// (the two other edges of the face behind, pseudo-sources) whose rays overlap. `pieces` stays
// sorted and disjoint, so a window meets only the pieces it overlaps.
void Solver::front_trim(const PodVector<std::uint32_t>& ids, double len, PodVector<FrontPiece>& pieces) {
  const double min_width = kMinWidth * len;
  const Edge& e = edges[fwin(ids[0]).edge];
  PodVector<FrontPiece>& in = front_repl;
  in.clear();
  for (const std::uint32_t id : ids) {
    const Window& w = fwin(id);
    const FrontPiece p{w.b0, w.b1, front_r[id][0], front_r[id][1], id};
    // Dominated already: it would lose everywhere anyway, and the test is cheaper.
    if (!dominated(e, w.b0, w.b1, w.sigma + p.r0, w.sigma + p.r1)) in.push_back(p);
  }
  for (std::size_t i = 1; i < in.size(); ++i)  // a handful, mostly in order already: insertion sort
    for (std::size_t k = i; k > 0 && in[k].b0 < in[k - 1].b0; --k) std::swap(in[k], in[k - 1]);
  // A sweep by start: each piece is trimmed against the last one kept, which starts before it.
  // The common outcomes (one of the two is shorter on the whole overlap, or they cross once) cut
  // them apart; anything else keeps both as they are (always correct, only more work).
  pieces.clear();
  for (FrontPiece p : in) {
    const Window& w = fwin(p.id);
    bool keep = true;
    while (!pieces.empty()) {
      FrontPiece& o = pieces.back();
      if (!(o.b1 > p.b0)) break;
      // The cuts below take o to start at or before p (the order of `in`). A piece cut from the
      // left can start after a later one: then the two are not compared, and both stay.
      if (o.b0 > p.b0) break;
      const Window& ow = fwin(o.id);
      const double lo = p.b0, hi = std::min(o.b1, p.b1);
      const double rn0 = p.r0, rn1 = hi == p.b1 ? p.r1 : len2(hi - w.sx, w.sy);
      const double ro0 = lo == o.b0 ? o.r0 : len2(lo - ow.sx, ow.sy),
                   ro1 = hi == o.b1 ? o.r1 : len2(hi - ow.sx, ow.sy);
      Intervals& wins = wins_scratch;
      new_wins(w, ow, lo, hi, rn0, rn1, ro0, ro1, len, wins);
      if (wins.n == 0) {  // o is as short on the whole overlap
        if (!(p.b1 - hi > min_width))
          keep = false;
        else
          p.b0 = hi, p.r0 = rn1;
        break;
      }
      if (wins.n != 1) break;
      const double x0 = wins.v[0][0], x1 = wins.v[0][1];
      if (x0 == lo && x1 == hi) {  // p is shorter on the whole overlap
        if (o.b1 > p.b1) {         // o goes on after p
          const FrontPiece tail{hi, o.b1, ro1, o.r1, o.id};
          o.b1 = lo, o.r1 = ro0;
          if (!(o.b1 - o.b0 > min_width)) pieces.pop_back();
          pieces.push_back(p);
          pieces.push_back(tail);
          keep = false;
          break;
        }
        o.b1 = lo, o.r1 = ro0;
        if (!(o.b1 - o.b0 > min_width)) {
          pieces.pop_back();
          continue;  // the piece before o ends before o started: no overlap, but look
        }
        break;
      }
      if (x1 == hi && hi == o.b1) {  // they cross once: o is shorter before x0, p after
        o.b1 = x0, o.r1 = len2(x0 - ow.sx, ow.sy);
        p.b0 = x0, p.r0 = len2(x0 - w.sx, w.sy);
        break;
      }
      break;  // another shape: both stay
    }
    if (keep) pieces.push_back(p);
  }
  // A piece cut from the left can now start after the next one: the split at sp (front_cross)
  // needs them in order of start again. Rare, and nearly in order: insertion sort.
  for (std::size_t i = 1; i < pieces.size(); ++i)
    for (std::size_t k = i; k > 0 && pieces[k].b0 < pieces[k - 1].b0; --k)
      std::swap(pieces[k], pieces[k - 1]);
}

// The list of edge `eid`, side `side`, crosses its face.
void Solver::front_cross(std::uint32_t eid, int side) {
  FrontList& list = front_lists[eid][side];
  PodVector<std::uint32_t>& ids = front_ids;
  ids.clear();
  for (std::uint32_t id = list.head; id != kNoWindow; id = front_next[id]) ids.push_back(id);
  list = FrontList{};
  const Edge& e = edges[eid];
  const FaceId f = e.f[side];
  const double len = e.length;
  const Vec2 c2 = opp2[eid][side];
  PodVector<FrontPiece>& pieces = front_pieces;
  if (ids.size() > 1) {
    front_trim(ids, len, pieces);
  } else {
    pieces.clear();
    pieces.push_back({fwin(ids[0]).b0, fwin(ids[0]).b1, front_r[ids[0]][0], front_r[ids[0]][1], ids[0]});
  }
  // 1. Drop the dominated pieces; the shortest path to c through the others, and where it
  //    crosses the edge. A path through a piece's end bends there: it is a real path, so it
  //    serves for the split, but not as c's record (a record is a straight line to a source).
  PodVector<FrontItem>& items = front_items;
  items.clear();
  double best = kInf, sp = 0;
  std::uint32_t best_straight = kNoWindow;
  for (std::uint32_t i = 0; i < pieces.size(); ++i) {
    const FrontPiece& p = pieces[i];
    const Window& w = fwin(p.id);
    const double nd0 = p.r0, nd1 = p.r1;
    if (dominated(e, p.b0, p.b1, w.sigma + nd0, w.sigma + nd1)) continue;
    const Vec2 r{c2.x - w.sx, c2.y + w.sy};  // from the source to c
    const Vec2 d0{p.b0 - w.sx, w.sy}, d1{p.b1 - w.sx, w.sy};
    const double rc = norm2(r);
    items.push_back({i, p.id, nd0, nd1, rc, w.sx, w.sy, w.sigma, w.origin});
    double dc, x;
    bool straight = false;
    if (cross2(d0, r) <= kConeSlack * nd0 * rc && cross2(d1, r) >= -kConeSlack * nd1 * rc) {
      dc = w.sigma + rc;
      straight = true;
      x = r.y > 0 ? std::clamp(w.sx + r.x * (w.sy / r.y), p.b0, p.b1) : std::clamp(c2.x, p.b0, p.b1);
    } else if (cross2(d0, r) > 0) {  // c lies beyond the ray through b0
      x = p.b0;
      dc = w.sigma + nd0 + len2(c2.x - p.b0, c2.y);
    } else {
      x = p.b1;
      dc = w.sigma + nd1 + len2(c2.x - p.b1, c2.y);
    }
    if (dc < best) {
      best = dc;
      sp = x;
      best_straight = straight ? p.id : kNoWindow;
    }
  }
  if (best_straight != kNoWindow)
    offer(e.opp[side], best, window_record(fwin(best_straight), static_cast<std::uint8_t>(side)));
  for (const std::uint32_t id : ids) front_free(id);
  // 2. Split at sp and cross: the part before sp through the child edge at v[0] (a, c), the part
  //    after it through the one at v[1] (b, c). Each child list gets its windows in its own order
  //    (the trimming sorts them by start), so the pieces are walked forward or backward.
  // Rounding must not leave a gap at sp: the two parts overlap by a sliver.
  const double overlap = kMinWidth * len;
  const Vec2 a2{0, 0}, b2{len, 0};
  stats.windows_propagated += items.size();
  // The pieces are sorted by start: those that start before sp (part 0) are a prefix, and those
  // that end after it (part 1) almost a suffix (a piece kept overlapping a longer one may end
  // earlier: the test stays, but it is almost always true).
  std::size_t before = 0;
  while (before < items.size() && pieces[items[before].id].b0 < sp + overlap) ++before;
  std::size_t after = 0;
  while (after < items.size() && !(pieces[items[after].id].b1 > sp - overlap)) ++after;
  // The child edges: c is corner k of f; the edge of corners (k, k+1) and of (k+2, k).
  const Triangle& t = faces[f];
  const VertexId c = e.opp[side];
  const int k = t[0] == c ? 0 : (t[1] == c ? 1 : 2);
  const std::uint32_t e_next = face_edges[f][k], e_prev = face_edges[f][(k + 2) % 3];
  const bool next_at_v0 = t[(k + 1) % 3] == e.v[0];
  for (int part = 0; part < 2; ++part) {
    const std::uint32_t ce = (part == 0) == next_at_v0 ? e_next : e_prev;
    if (edges[ce].length <= tiny_edge) continue;
    const Vec2 corner = part == 0 ? a2 : b2;
    // The child edge's ends in this frame; walking e's pieces forward moves along it from the
    // corner toward c when its v[0] is the corner, so the order is forward exactly then (for
    // the part at v[1] the walk moves from c toward b: forward when its v[0] is c).
    const bool from_corner = edges[ce].v[0] == e.v[part];
    const Vec2 p0 = from_corner ? corner : c2, p1 = from_corner ? c2 : corner;
    const bool forward = part == 0 ? from_corner : !from_corner;
    const std::size_t lo_i = part == 0 ? 0 : after, hi_i = part == 0 ? before : items.size();
    for (std::size_t j = lo_i; j < hi_i; ++j) {
      const FrontItem& it = items[forward ? j : lo_i + hi_i - 1 - j];
      const FrontPiece& p = pieces[it.id];
      double b0 = p.b0, b1 = p.b1, nd0 = it.nd0, nd1 = it.nd1;
      if (part == 0) {
        if (b1 > sp + overlap) b1 = sp + overlap, nd1 = len2(b1 - it.sx, it.sy);
      } else {
        if (!(b1 > sp - overlap)) continue;
        if (b0 < sp - overlap) b0 = sp - overlap, nd0 = len2(b0 - it.sx, it.sy);
      }
      // Only scales of the cone slack: bounds by the triangle inequality do.
      const double reach = std::max(part == 0 ? p.r0 + p.b0 : p.r1 + (len - p.b1), it.rc);
      const Crossing cr{a2, b2, c2,   {it.sx, -it.sy}, {b0 - it.sx, it.sy}, {b1 - it.sx, it.sy}, nd0, nd1,
                        0,  0,  it.rc};
      Window child;
      if (child_across(it.sigma, it.origin, cr, f, ce, edges[ce], p0, p1, part == 0 ? b2 : a2, reach, 0.0,
                       child))
        front_append(child, it.window == best_straight ? c : kInvalidId,
                     part == 0 ? (p.b0 == 0 ? e.v[0] : kInvalidId) : (p.b1 == len ? e.v[1] : kInvalidId));
    }
  }
}

// The front method's propagation from `source` (state reset by run()).
void Solver::front_run(VertexId source, std::size_t max_windows) {
  const std::size_t nv = pos.size();
  front_mode = true;
  front_pool.clear();
  front_free_ids.clear();
  front_next.clear();
  front_r.clear();
  front_settled.assign(nv, 0);
  front_lists.assign(edges.size(), {});
  front_waiting.assign(edges.size(), 0);
  front_fifo.clear();
  front_fifo_next = 0;
  front_reemit.clear();
  touch(source);
  dist[source] = 0;
  rec[source].kind = Record::source;
  heap.push({0.0, source, 0});
  stats.stop_reason = "exhausted";
  while (!heap.empty()) {
    const QueueEntry top = heap.top();
    heap.pop();
    const VertexId v = top.id;
    if (front_settled[v] || top.key != dist[v]) continue;
    front_settled[v] = 1;
    if (pseudo[v] || v == source) emit(v);
    // The waiting lists of v's edges may cross now.
    for (std::uint32_t i = ve_offset[v]; i < ve_offset[v + 1]; ++i) {
      const std::uint32_t ed = ve_edges[i].edge;
      const std::uint8_t waiting = front_waiting[ed];
      if (waiting == 0) continue;
      front_waiting[ed] = 0;
      for (int side = 0; side < 2; ++side) {
        if (!(waiting & (1u << side))) continue;
        FrontList& list = front_lists[ed][side];
        if (list.head != kNoWindow && !list.queued) {
          list.queued = true;
          front_fifo.push_back(ed * 2 + side);
        }
      }
    }
    while (front_fifo_next < front_fifo.size() || !front_reemit.empty()) {
      if (max_windows != 0 && stats.windows_created >= max_windows) {
        stats.stop_reason = "window_cap";
        return;
      }
      if (!front_reemit.empty()) {
        const VertexId u = front_reemit.back();
        front_reemit.pop_back();
        emit(u);
        continue;
      }
      const std::uint32_t code = front_fifo[front_fifo_next++];
      // The next list's edge data is read soon: start loading it (the edges of a crossing are
      // spread over the arrays, and their first reads were the crossing's largest stalls).
      if (front_fifo_next < front_fifo.size()) {
        const std::uint32_t next = front_fifo[front_fifo_next] >> 1;
        __builtin_prefetch(&edges[next]);
        __builtin_prefetch(&opp2[next]);
        __builtin_prefetch(&front_lists[next]);
      }
      front_cross(code >> 1, static_cast<int>(code & 1));
    }
    front_fifo.clear();
    front_fifo_next = 0;
  }
}

}  // namespace pdemesh::geodesic
