// The windows method (GeodesicMethod::windows; Surazhsky et al. §3, after Mitchell, Mount,
// Papadimitriou): windows are propagated across faces in order of their smallest distance (one
// monotone queue of windows and pseudo-source events), and every edge keeps its windows sorted and
// trimmed against each other so that each point of it keeps the shortest (insert): the exact
// field on every edge, in order, so a query can stop at its targets or a distance. Edges the
// front has passed free their windows (retire_passed_edges); targets_only queries drop windows
// that lie on no path to a target (off_every_ellipse).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <utility>
#include <vector>

#include "core/geodesic_internal.h"
#include "core/geodesic_kernels.h"

namespace pdemesh::geodesic {

// targets_only: a window is dropped only when its lower bound toward every target exceeds that
// target's best known distance by this relative amount; far above rounding and above kTie, so
// windows that tie with a shortest path (they decide how a pseudo-source emits) are kept.
constexpr double kEllipseMargin = 1e-6;
// Retiring an edge (freeing its windows once the front has passed it): the edge goes when the
// smallest key still to be propagated exceeds the largest distance its windows hold by this
// relative amount. Every window made later has at least roughly that key (a child is at least as
// far as its parent, up to the cone slack; a pseudo-source emits at its distance, at most kTie
// before its event), so it would lose to the old windows at every point of the edge.
constexpr double kRetireMargin = 1e-6;
// A window that reaches a retired edge is dropped when its smallest distance exceeds the edge's
// largest by this relative amount: then it is longer than the old windows everywhere by far more
// than kTrimTolerance, and than the end vertices' distances by more than kTie, so keeping the old
// windows would have dropped it too and it would set nothing.
constexpr double kRetiredDrop = 2e-9;
// Largest angle (radians) between a window's boundary ray and its neighbour's at a shared end
// for which the wedge between them is given to the window. Trimming places the end between two
// windows whose fields are equal along a line (a saddle's shadow boundary: the passing front
// and the pseudo-source) anywhere within their tie tolerance, and their boundary rays through it
// can then part by up to ~1e-6 rad; wider wedges are not that and are left alone.
constexpr double kGapAngle = 1e-5;

std::uint32_t Solver::new_window(const Window& w) {
  std::uint32_t id;
  if (!free_windows.empty()) {
    id = free_windows.back();
    free_windows.pop_back();
    const std::uint32_t version = windows[id].version + 1;
    windows[id] = w;
    windows[id].version = version;
  } else {
    id = static_cast<std::uint32_t>(windows.size());
    windows.push_back(w);
    windows[id].version = 0;
  }
  windows[id].alive = true;
  ++stats.windows_created;
  ++alive_windows;
  stats.windows_peak = std::max(stats.windows_peak, alive_windows);
  return id;
}

// Replaces the entries [first, stop) of the edge's run by `repl` (sorted, disjoint from the rest).
void Solver::splice_entries(std::uint32_t edge, std::uint32_t first, std::uint32_t stop,
                            const std::vector<ReplEntry>& repl) {
  EdgeSlot& sl = edge_slot[edge];
  const std::uint32_t n = sl.count - (stop - first) + static_cast<std::uint32_t>(repl.size());
  const bool grow = sl.run == nullptr || n > SlotArena::capacity(sl.cap_class);
  if (grow) {
    if (n == 0) return;
    int k = sl.cap_class;
    while (SlotArena::capacity(k) < n) ++k;
    SlotEntry* dst = slot_arena.allocate(k);
    if (sl.run == nullptr) {
      touched_edges.push_back(edge);
      if (retiring) {
        retire_queue.push({sl.max_distance, edge, 0});
      }
    } else {
      std::copy(sl.run, sl.run + first, dst);
      std::copy(sl.run + stop, sl.run + sl.count, dst + first + repl.size());
      slot_arena.release(sl.run, sl.cap_class);
    }
    for (std::size_t i = 0; i < repl.size(); ++i) dst[first + i] = repl[i].e;
    sl.run = dst;
    sl.cap_class = static_cast<std::uint8_t>(k);
  } else {
    if (stop != first + repl.size())
      std::memmove(sl.run + first + repl.size(), sl.run + stop, (sl.count - stop) * sizeof(SlotEntry));
    for (std::size_t i = 0; i < repl.size(); ++i) sl.run[first + i] = repl[i].e;
  }
  sl.count = n;
}

// Inserts a window on its edge: sets the vertices it reaches, drops it if a vertex gives a
// shorter path everywhere, trims it against the windows already there (both directions).
void Solver::insert(Window w) {
  const Edge& e = edges[w.edge];
  const double len = e.length;
  if (EdgeSlot& sl = edge_slot[w.edge]; sl.retired) {
    if (window_key(w) > sl.max_distance * (1 + kRetiredDrop) + kMinWidth * len) return;
    // Not provably longer (no window came this close in the meshes measured): the edge takes
    // windows again, and no edge is retired for the rest of the query, since an edge retired
    // and refilled over and over loses the trimming that bounds the work. Distances stay exact
    // (every window is a real path, and the windows of shortest paths are not the ones lost).
    sl.retired = false;
    retiring = false;
    ++retire_fallbacks;
  }
  if (w.b0 <= kEndpointTolerance * len) {
    w.b0 = 0;
    offer(e.v[0], window_distance(w, 0), window_record(w, static_cast<std::uint8_t>(1 - w.side)));
  }
  if (w.b1 >= (1 - kEndpointTolerance) * len) {
    w.b1 = len;
    offer(e.v[1], window_distance(w, len), window_record(w, static_cast<std::uint8_t>(1 - w.side)));
  }
  const double d_b0 = window_distance(w, w.b0), d_b1 = window_distance(w, w.b1);
  if (dominated(w, d_b0, d_b1)) return;
  // window_key(w), from the end distances already at hand (sigma + min(r0, r1) and
  // min(sigma + r0, sigma + r1) round alike).
  const double key = w.sx >= w.b0 && w.sx <= w.b1 ? w.sigma + w.sy : std::min(d_b0, d_b1);
  if (beyond_bounds(key) || (targets_only && off_every_ellipse(w, key))) {
    pruned = true;
    return;
  }

  const double min_width = kMinWidth * len;
  Intervals pieces;
  pieces.add(w.b0, w.b1);
  std::vector<Window>& extra = split_scratch;  // pieces of old windows split in two
  extra.clear();
  const EdgeSlot slot = edge_slot[w.edge];
  const SlotEntry* run = slot.run;
  std::uint32_t first = 0;
  while (first < slot.count && !(run[first].b1 > w.b0)) ++first;
  std::vector<ReplEntry>& repl = slot_scratch;
  repl.clear();
  bool changed = false;
  std::uint32_t j = first;
  for (; j < slot.count && pieces.n > 0; ++j) {
    // Entry j starts where entry j - 1 ends or later.
    if (j > first && !(run[j - 1].b1 < w.b1)) break;
    const SlotEntry en = run[j];
    const std::uint32_t id = en.id;
    const double en_b0 = windows[id].b0;
    if (!(en_b0 < w.b1)) break;
    const double lo = std::max(en_b0, w.b0), hi = std::min(en.b1, w.b1);
    if (!(hi - lo > 0)) {
      repl.push_back({en_b0, en});
      continue;
    }
    Intervals& wins = wins_scratch;
    new_wins(w, windows[id], lo, hi, len, wins);
    // The old window keeps the overlap except where the new one wins.
    if (wins.n == 0) {
      pieces.subtract(lo, hi, min_width);
      repl.push_back({en_b0, en});
      continue;
    }
    {
      Intervals keep_new;
      keep_new.add(lo, hi);
      for (int i = 0; i < wins.n; ++i) keep_new.subtract(wins.v[i][0], wins.v[i][1], 0.0);
      for (int i = 0; i < keep_new.n; ++i) pieces.subtract(keep_new.v[i][0], keep_new.v[i][1], min_width);
    }
    changed = true;
    Intervals old_rest;
    old_rest.add(en_b0, en.b1);
    for (int i = 0; i < wins.n; ++i) old_rest.subtract(wins.v[i][0], wins.v[i][1], min_width);
    Window& o = windows[id];
    if (old_rest.n == 0) {
      o.alive = false;
      o.queued = false;
      ++o.version;
      --alive_windows;
      free_windows.push_back(id);
      continue;
    }
    // A trimmed window whose smallest distance did not change keeps its queue entry: the entry
    // of a new version would have the same key and id, so it would leave the queue at the same
    // point of the pop sequence (QueueEntry's total order); a quarter of the pushes were these.
    const double old_key = o.queued ? window_key(o) : 0.0;
    o.b0 = old_rest.v[0][0];
    o.b1 = old_rest.v[0][1];
    if (!o.queued) {
      ++o.version;
    } else if (window_key(o) != old_key) {
      ++o.version;
      push_window(id);
    }
    repl.push_back({o.b0, {o.b1, id}});
    for (int i = 1; i < old_rest.n; ++i) {
      Window copy = o;
      copy.b0 = old_rest.v[i][0];
      copy.b1 = old_rest.v[i][1];
      extra.push_back(copy);
    }
  }
  for (std::size_t i = 0; i < extra.size(); ++i) {
    const bool queued = extra[i].queued;
    const std::uint32_t id = new_window(extra[i]);
    Window& c = windows[id];
    // Pieces of an already propagated window stay propagated.
    c.queued = queued;
    if (queued) push_window(id);
    repl.push_back({c.b0, {c.b1, id}});
  }
  const bool queued = face_allowed(e.f[w.side]);
  for (int i = 0; i < pieces.n; ++i) {
    Window piece = w;
    piece.b0 = pieces.v[i][0];
    piece.b1 = pieces.v[i][1];
    const std::uint32_t id = new_window(piece);
    windows[id].queued = queued;
    if (queued) {
      // Most windows go in whole: their key is known.
      if (piece.b0 == w.b0 && piece.b1 == w.b1)
        heap.push({key, id, windows[id].version});
      else
        push_window(id);
    }
    repl.push_back({piece.b0, {piece.b1, id}});
    changed = true;
  }
  if (!changed) return;
  if (pieces.n > 0) {
    double& m = edge_slot[w.edge].max_distance;
    m = std::max(m, std::max(d_b0, d_b1));
  }
  for (std::size_t i = 1; i < repl.size(); ++i)  // a handful of entries: insertion sort
    for (std::size_t k = i; k > 0 && repl[k].b0 < repl[k - 1].b0; --k) std::swap(repl[k], repl[k - 1]);
  splice_entries(w.edge, first, j, repl);
}

double Solver::target_bound() {
  if (targets_dirty) {
    target_max = 0;
    for (VertexId t : *targets_now) target_max = std::max(target_max, dist[t]);
    targets_dirty = false;
  }
  return target_max;
}

// Edge-graph Dijkstra from the source inside the allowed faces until every target is reached:
// real path lengths, so upper bounds of the targets' geodesic distances.
void Solver::seed_target_bounds(VertexId source) {
  const std::vector<VertexId>& targets = *targets_now;
  target_ub.assign(targets.size(), kInf);
  if (graph_dist.size() != pos.size()) graph_dist.assign(pos.size(), kInf);
  for (VertexId v : graph_touched) graph_dist[v] = kInf;
  graph_touched.clear();
  std::size_t left = 0;
  for (VertexId t : targets) left += t != source;
  std::vector<std::pair<double, VertexId>>& q = graph_queue;
  q.assign(1, {0.0, source});
  graph_dist[source] = 0;
  graph_touched.push_back(source);
  while (!q.empty() && left > 0) {
    std::pop_heap(q.begin(), q.end(), std::greater<>());
    const auto [d, v] = q.back();
    q.pop_back();
    if (d > graph_dist[v]) continue;
    if (is_target[v]) {
      for (std::size_t i = 0; i < targets.size(); ++i)
        if (targets[i] == v && target_ub[i] == kInf) target_ub[i] = d, left -= v != source;
    }
    // The edges at v with an allowed face, with their stored lengths (the same value as the
    // distance of the end points: the difference of the positions only changes sign). Walking
    // v's edges instead of its faces' edges relaxes each once instead of twice; Dijkstra's
    // distances do not depend on the order of the relaxations.
    for (std::uint32_t i = ve_offset[v]; i < ve_offset[v + 1]; ++i) {
      const VertexEdge& ve = ve_edges[i];
      if (mask != Mask::none) {
        const Edge& ed = edges[ve.edge];
        if (!mask_allows(ed.f[0]) && !(ed.f[1] != kInvalidId && mask_allows(ed.f[1]))) continue;
      }
      const VertexId n = ve.other;
      const double nd = d + ve.length;
      if (nd < graph_dist[n]) {
        if (graph_dist[n] == kInf) graph_touched.push_back(n);
        graph_dist[n] = nd;
        q.push_back({nd, n});
        std::push_heap(q.begin(), q.end(), std::greater<>());
      }
    }
  }
  for (std::size_t i = 0; i < targets.size(); ++i)
    if (targets[i] == source) target_ub[i] = 0;
}

// For every target, the window's smallest distance (`key`) plus the straight 3D distance from its
// piece of edge to the target exceeds the target's best known distance (the edge-graph seed, then
// the windows'): it lies on no shortest path to a target (an ellipse test instead of the disk).
bool Solver::off_every_ellipse(const Window& w, double key) {
  const Edge& e = edges[w.edge];
  if (!(e.length > 0)) return false;
  const Vec3 a3 = pos[e.v[0]];
  const Vec3 u = (pos[e.v[1]] - a3) / e.length;
  const std::vector<VertexId>& targets = *targets_now;
  const std::size_t count = targets.size();
  // The answer is an "and" over the targets, so their order is free: the target that kept the
  // last window is tried first (neighbouring windows mostly lead to the same target).
  for (std::size_t k = 0; k < count; ++k) {
    const std::size_t i = (ellipse_first + k) % count;
    const double ub = std::min(target_ub[i], dist[targets[i]]);
    if (!std::isfinite(ub)) return ellipse_first = i, false;
    // Straight distance from the target to the window's piece of the edge.
    const Vec3 at = pos[targets[i]] - a3;
    const double x = std::clamp(dot(at, u), w.b0, w.b1);
    const double lb = key + norm(at - u * x);
    if (lb <= ub * (1 + kEllipseMargin)) return ellipse_first = i, false;
  }
  return true;
}

bool Solver::beyond_bounds(double key) {
  return key > max_distance_now || (!targets_now->empty() && key >= target_bound());
}

// Upper bound of the distance field on edge e (see retire_passed_edges); infinity when a window
// is still queued or a gap has no finite bound yet.
double Solver::field_bound(std::uint32_t e) const {
  const EdgeSlot& sl = edge_slot[e];
  const Edge& ed = edges[e];
  const double len = ed.length, min_width = kMinWidth * len;
  const double d0 = dist[ed.v[0]], d1 = dist[ed.v[1]];
  double bound = sl.max_distance, reach = 0;
  auto gap = [&](double a, double b) {
    if (b - a > min_width) bound = std::max(bound, std::min(d0 + b, d1 + (len - a)));
  };
  for (std::uint32_t i = 0; i < sl.count; ++i) {
    const Window& w = windows[sl.run[i].id];
    if (w.queued) return kInf;
    gap(reach, w.b0);
    reach = sl.run[i].b1;
  }
  gap(reach, len);
  return bound;
}

// Frees the windows of edges the front has passed (kRetireMargin): none of them can be trimmed
// or propagated again, so a full propagation keeps only the windows near its front. That is a
// few percent of all windows, so the pool stays in cache and is not first-touched at every
// window: on this VM the first touch of a page costs about 1 ms per MB. `front`: the key just
// popped (later keys are at least about it).
void Solver::retire_passed_edges(double front) {
  while (!retire_queue.empty() && retire_queue.top().key * (1 + kRetireMargin) < front) {
    const QueueEntry next = retire_queue.top();
    retire_queue.pop();
    const std::uint32_t e = next.id;
    EdgeSlot& sl = edge_slot[e];
    if (sl.retired || sl.run == nullptr) continue;  // an entry left from before a retirement
    // Farther windows arrived since it was scheduled: look again when the front is there. (Not
    // left to field_bound: its gap terms can be far larger now and shrink later, as the end
    // vertices' distances fall; rescheduling at them holds 50 % more windows on bunny_hr.)
    if (sl.max_distance > next.key) {
      retire_queue.push({sl.max_distance, e, 0});
      continue;
    }
    // The edge's field is bounded by its windows and, in the gaps between them (where windows
    // were dominated by a path through an end vertex, or none has come yet), by the paths
    // through its end vertices: min(d(v0) + x, d(v1) + len - x) <= min(d(v0) + b, d(v1) + len - a)
    // over a gap [a, b]. Every window must also have been propagated (its key is below the
    // front, so it has, unless it waits in the queue behind a trim).
    const double bound = field_bound(e);
    if (!(bound * (1 + kRetireMargin) < front)) {  // farther windows came, or a gap is open
      retire_queue.push({std::isfinite(bound) ? bound : front + retry_step, e, 0});
      continue;
    }
    sl.max_distance = bound;
    for (std::uint32_t i = 0; i < sl.count; ++i) {
      const std::uint32_t id = sl.run[i].id;
      Window& w = windows[id];
      w.alive = false;
      ++w.version;
      --alive_windows;
      free_windows.push_back(id);
    }
    slot_arena.release(sl.run, sl.cap_class);
    sl.run = nullptr;
    sl.count = 0;
    sl.cap_class = 0;
    sl.retired = true;
    ++retired_edges;
  }
}

void Solver::propagate_window(std::uint32_t id) {
  const Window w = windows[id];
  windows[id].queued = false;
  const Edge& e = edges[w.edge];
  const FaceId f = e.f[w.side];
  if (!face_allowed(f)) return;
  const Vec2 d0{w.b0 - w.sx, w.sy}, d1{w.b1 - w.sx, w.sy};
  // The lengths used below, each computed once (the same expressions as window_distance's, so
  // the same values): square roots were a large part of the propagation.
  const double nd0 = norm2(d0), nd1 = norm2(d1);
  if (dominated(w, w.sigma + nd0, w.sigma + nd1)) return;
  if (targets_only && off_every_ellipse(w)) {
    pruned = true;
    return;
  }
  ++stats.windows_propagated;
  const VertexId c = e.opp[w.side];
  const double len = e.length;
  const Vec2 a2{0, 0}, b2{len, 0}, c2 = opp2[w.edge][w.side];
  const Vec2 s{w.sx, -w.sy};
  const double ra = norm2(a2 - s), rb = norm2(b2 - s), rc = norm2(c2 - s);
  Crossing cr{a2, b2, c2, s, d0, d1, nd0, nd1, ra, rb, rc};
  find_gaps(id, w, cr);
  {
    const Vec2 r = c2 - s;  // c2 inside the (slack-widened) cone of the window
    bool inside = cross2(d0, r) <= kConeSlack * nd0 * rc && cross2(d1, r) >= -kConeSlack * nd1 * rc;
    // or in a wedge left open next to it (Crossing::gap0/gap1)
    if (!inside && cr.gap1) {
      const Vec2 pc = c2 - (s + d1);
      inside = cross2(d1, pc) < 0 && cross2(cr.e1, pc) >= 0;
    }
    if (!inside && cr.gap0) {
      const Vec2 pc = c2 - (s + d0);
      inside = cross2(d0, pc) > 0 && cross2(cr.e0, pc) <= 0;
    }
    if (inside) offer(c, w.sigma + rc, window_record(w, w.side));
  }

  for (int k = 0; k < 3; ++k) {
    const std::uint32_t ce_id = face_edges[f][k];
    if (ce_id == w.edge) continue;
    Window child;
    if (child_window(w, cr, f, ce_id, child)) insert(child);
  }
}

// Sets cr.gap0 / gap1 for window `id` from its neighbours in the edge's run.
void Solver::find_gaps(std::uint32_t id, const Window& w, Crossing& cr) const {
  const EdgeSlot& sl = edge_slot[w.edge];
  // The run is sorted by end: w's entry is the first that does not end before it.
  std::uint32_t i = static_cast<std::uint32_t>(
      std::partition_point(sl.run, sl.run + sl.count, [&](const SlotEntry& en) { return en.b1 < w.b1; }) -
      sl.run);
  if (i == sl.count || sl.run[i].id != id) {
    i = 0;
    while (i < sl.count && sl.run[i].id != id) ++i;
    if (i == sl.count) return;
  }
  auto direction_ok = [](Vec2 d, Vec2 e) {
    const double nd = norm2(d), ne = norm2(e);
    return nd > 0 && ne > 0 && std::abs(cross2(d, e)) <= kGapAngle * nd * ne && dot2(d, e) > 0;
  };
  if (i > 0 && sl.run[i - 1].b1 == w.b0) {  // touching (tested before the window is loaded)
    const SlotEntry& le = sl.run[i - 1];
    const Window& l = windows[le.id];
    if (l.side == w.side && l.origin != w.origin) {
      const Vec2 e{w.b0 - l.sx, l.sy};
      if (cross2(cr.d0, e) > 0 && direction_ok(cr.d0, e)) cr.gap0 = true, cr.e0 = e;
    }
  }
  if (i + 1 < sl.count) {
    const Window& r = windows[sl.run[i + 1].id];
    if (r.side == w.side && r.b0 == w.b1 && r.origin != w.origin) {
      const Vec2 e{w.b1 - r.sx, r.sy};
      if (cross2(cr.d1, e) < 0 && direction_ok(cr.d1, e)) cr.gap1 = true, cr.e1 = e;
    }
  }
}

// The window that w's rays (its cone, widened by kConeSlack) make on ce_id, one of the two
// other edges of w's face f; false when they miss it or it is a tiny edge.
bool Solver::child_window(const Window& w, const Crossing& cr, FaceId f, std::uint32_t ce_id,
                          Window& child) const {
  const Edge& e = edges[w.edge];
  const Edge& ce = edges[ce_id];
  if (ce.length <= tiny_edge) return false;
  auto pos2 = [&](VertexId v) { return v == e.v[0] ? cr.a2 : (v == e.v[1] ? cr.b2 : cr.c2); };
  auto dist2 = [&](VertexId v) { return v == e.v[0] ? cr.ra : (v == e.v[1] ? cr.rb : cr.rc); };
  const Vec2 third = ce.v[0] != e.v[0] && ce.v[1] != e.v[0]
                         ? cr.a2
                         : (ce.v[0] != e.v[1] && ce.v[1] != e.v[1] ? cr.b2 : cr.c2);
  return child_across(w.sigma, w.origin, cr, f, ce_id, ce, pos2(ce.v[0]), pos2(ce.v[1]), third,
                      std::max(dist2(ce.v[0]), dist2(ce.v[1])), kConeSlack, child);
}

// The windows method's propagation from the front run() seeded: windows and pseudo-source events
// in order of their smallest distance until the queue runs out or a stop bound is reached; sets
// the stop reason and how far the distances are final.
void Solver::windows_run(const GeodesicOptions& options) {
  const std::vector<VertexId>& targets = options.targets;
  complete = false;
  settled = 0;
  stats.stop_reason = "exhausted";
  while (!heap.empty()) {
    const QueueEntry top = heap.top();
    const bool is_vertex = (top.id & kVertexEventBit) != 0;
    const std::uint32_t id = top.id & ~kVertexEventBit;
    const bool stale =
        is_vertex ? (top.key != event_key[id]) : (!windows[id].alive || windows[id].version != top.version);
    if (stale) {
      heap.pop();
      continue;
    }
    if (!targets.empty()) {
      if (top.key >= target_bound()) {
        stats.stop_reason = "targets_settled";
        break;
      }
    }
    if (top.key > options.max_distance) {
      stats.stop_reason = "max_distance";
      break;
    }
    if (options.max_windows != 0 && stats.windows_created >= options.max_windows) {
      stats.stop_reason = "window_cap";
      break;
    }
    heap.pop();
    // The next entry's window is read right after this one is processed: start loading it
    // now (reading the popped window was the largest single cache miss of the loop).
    if (!heap.empty()) {
      const std::uint32_t next = heap.top().id;
      if (!(next & kVertexEventBit)) __builtin_prefetch(&windows[next]);
    }
    settled = std::max(settled, top.key);
    if (is_vertex) {
      emit(id);
    } else {
      propagate_window(id);
    }
    if (retiring) retire_passed_edges(top.key);
  }
  complete = heap.empty() || stats.stop_reason == "exhausted";
  if (complete) {
    stats.stop_reason = "exhausted";
    settled = kInf;
  } else {
    // Everything at most the next queued key is final.
    settled = heap.top().key;
  }
  if (pruned) {
    // Windows beyond the bounds were dropped: only what is within them is final.
    const double bound = std::min(max_distance_now, targets.empty() ? kInf : target_bound());
    if (complete) stats.stop_reason = bound == max_distance_now ? "max_distance" : "targets_settled";
    complete = false;
    settled = std::min(settled, bound);
    if (targets_only) settled = 0;
  }
  stats.complete = complete;
  stats.edges_retired = retired_edges;
  stats.retire_fallbacks = retire_fallbacks;
  stats.settled_distance = settled;
  stats.targets_settled = true;
  for (VertexId t : targets)
    if (!(dist[t] <= settled) && !(targets_only && stats.stop_reason == "targets_settled"))
      stats.targets_settled = false;
  last_targets_final = targets_only && stats.targets_settled;
}

}  // namespace pdemesh::geodesic
