// Edge-graph fallback paths on the cut surface (layout_internal.h): the shortest edge path between
// two sectors, which always exists by the refinement invariant (layout.cpp), and its replacement by
// the exact geodesic inside a corridor of original faces around it.
#include "core/layout_internal.h"

#include <algorithm>
#include <functional>
#include <iterator>
#include <queue>
#include <vector>

#include "core/geodesic.h"

namespace pdemesh::layout_detail {

// A* with the straight-line distance to b as the estimate: every edge path is at least that long
// and the estimate is consistent (triangle inequality), so the path is a shortest one, as with
// Dijkstra, but the search grows towards b instead of over the whole disk of the path's length
// around a (dragon, 2,000-face base, edge-path layout: path tracing and cutting 2.2 -> 1.3 s).
// Where several edge paths have exactly the same length (marching-cubes scans have many equal
// edges) the two searches may return different ones.
bool trace_edge_path(const CutMesh& m, VertexId a, const std::vector<VertexId>& allowed_a, VertexId b,
                     const std::vector<VertexId>& allowed_b, const std::vector<VertexId>& cells,
                     DijkstraWorkspace& ws, std::vector<VertexId>& path) {
  ws.ensure(m.vertex_count());
  struct Item {
    double estimate;  // distance so far + straight line to b
    double d;         // distance so far
    VertexId v;
    bool operator>(const Item& o) const { return estimate != o.estimate ? estimate > o.estimate : v > o.v; }
  };
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> heap;
  const Vec3 target = m.pos[b];
  auto usable = [&](VertexId w) {
    if (m.blocked[w]) return false;
    return cells.empty() || contains(cells, m.cell[w]);
  };
  auto relax = [&](VertexId w, double d, VertexId from) {
    if (d < ws.dist[w]) {
      if (ws.dist[w] == kInf) ws.touched.push_back(w);
      ws.dist[w] = d;
      ws.pred[w] = from;
      heap.push({d + distance(m.pos[w], target), d, w});
    }
  };
  ws.dist[a] = 0;
  ws.touched.push_back(a);
  for (VertexId w : allowed_a) {
    if (w == b) {
      if (contains(allowed_b, a)) relax(b, distance(m.pos[a], m.pos[b]), a);
    } else if (usable(w)) {
      relax(w, distance(m.pos[a], m.pos[w]), a);
    }
  }
  bool found = false;
  while (!heap.empty()) {
    const double d = heap.top().d;
    const VertexId u = heap.top().v;
    heap.pop();
    if (d > ws.dist[u]) continue;
    if (u == b) {
      found = true;
      break;
    }
    m.spokes(u, ws.spokes);
    for (const Spoke& s : ws.spokes) {
      const VertexId w = s.w;
      if (w == a || m.spoke_cut(s)) continue;
      if (w == b) {
        if (contains(allowed_b, u)) relax(b, d + distance(m.pos[u], m.pos[b]), u);
      } else if (usable(w)) {
        relax(w, d + distance(m.pos[u], m.pos[w]), u);
      }
    }
  }
  path.clear();
  if (found) {
    for (VertexId v = b; v != kNone; v = (v == a ? kNone : ws.pred[v])) path.push_back(v);
    std::reverse(path.begin(), path.end());
  }
  ws.reset();
  return found && path.front() == a;
}

// An edge-graph path zigzags at the scale of the original triangles, and the levels sample it
// finer than that (bunny_hr, 200 base faces: level 5 has about two samples per original edge), so
// the zigzag turns into sliver triangles along the path (level-5 min Q 0.002 with edge paths vs
// 0.11 with geodesics). The exact geodesic from a to b inside a corridor of original faces around
// the edge path is straight wherever the corridor allows; it is inserted exactly like a geodesic,
// with every check (cut, blocked vertices, sectors, topology), and committed as a fallback path.
// A wider corridor (one more ring) is tried first; false: keep the edge path.
Result<bool> LayoutBuilder::try_straightened(std::uint32_t e, const std::vector<VertexId>& edge_path) {
  if (edge_path.size() < 3) return false;  // a single mesh edge is already straight
  if (!solver().status()) return false;
  const BaseEdge& be = edges_[e];
  std::vector<Spoke> sp;
  std::vector<VertexId> inner(edge_path.begin() + 1, edge_path.end() - 1), ring;
  // An original face is left out when one of its pieces touches the cut or another base vertex
  // (a blocked vertex other than a, b): the shortest path would hug the accepted path there and
  // be refused. Every piece of a face split by an accepted path has a point of that path as a
  // corner, so such faces are all caught through the pieces next to the corridor.
  std::vector<FaceId> dirty;
  auto faces_around = [&](const std::vector<VertexId>& vs, std::vector<FaceId>& out) {
    for (VertexId v : vs) {
      cut_.spokes(v, sp);
      for (const Spoke& s : sp)
        for (std::uint32_t h : {s.out, s.in}) {
          if (h == kNone) continue;
          // Pieces at a or b stay: the end sectors may be a face or two wide, all of them next to
          // the paths already leaving a and b (a crossing there is caught below).
          bool touches_cut = false, at_end = false;
          for (VertexId c : cut_.tri[h / 3]) {
            touches_cut |= cut_.blocked[c] != 0 && c != be.a && c != be.b;
            at_end |= c == be.a || c == be.b;
          }
          touches_cut &= !at_end;
          (touches_cut ? dirty : out).push_back(cut_.parent[h / 3]);
        }
    }
  };
  std::vector<FaceId> narrow;
  faces_around(inner, narrow);
  for (VertexId v : inner) {
    cut_.spokes(v, sp);
    for (const Spoke& s : sp)
      if (!cut_.blocked[s.w]) ring.push_back(s.w);
  }
  std::vector<FaceId> wide = narrow;
  faces_around(ring, wide);
  std::sort(dirty.begin(), dirty.end());
  dirty.erase(std::unique(dirty.begin(), dirty.end()), dirty.end());
  for (std::vector<FaceId>* c : {&narrow, &wide}) {
    std::sort(c->begin(), c->end());
    c->erase(std::unique(c->begin(), c->end()), c->end());
    std::vector<FaceId> clean;
    std::set_difference(c->begin(), c->end(), dirty.begin(), dirty.end(), std::back_inserter(clean));
    *c = std::move(clean);
  }
  GeodesicOptions gopt;
  gopt.targets = {be.b};
  gopt.targets_only = true;
  gopt.dense_distance = false;
  // A face crossed by an accepted path may still be in the corridor (its piece next to the edge
  // path does not touch the cut); where the corridor geodesic meets the cut, that face is taken
  // out and the geodesic recomputed, a few times at most.
  constexpr int kCorridorRetries = 8;
  const bool one_corridor = narrow.size() == wide.size();  // no ring to add: try it once
  for (std::vector<FaceId>* corridor : {&wide, &narrow}) {
    if (corridor == &narrow && one_corridor) break;
    for (int attempt = 0; attempt <= kCorridorRetries; ++attempt) {
      gopt.allowed_face_list = *corridor;
      Result<GeodesicResult> g = solver().propagate(be.a, gopt);
      if (!g || !g->targets_settled) break;
      Result<std::vector<SurfacePoint>> p = solver().trace_path(be.b);
      if (!p || p->size() < 2) break;
      std::reverse(p->begin(), p->end());
      if (p->front().kind != SurfacePoint::Kind::vertex || p->front().vertex != be.a ||
          p->back().kind != SurfacePoint::Kind::vertex || p->back().vertex != be.b)
        break;
      std::vector<VertexId> verts;
      int reason = 0;
      cut_.begin();
      if (Status s = insert_polyline(e, *p, verts, reason); !s) return s.error();
      if (reason == kAccepted) {
        Result<bool> kept = keep_if_topology_ok(e, verts, LayoutPath::Kind::fallback);
        if (!kept) return kept.error();
        if (*kept) {
          ++stats_.fallback_paths;
          ++stats_.straightened_paths;
          straightened_[e] = 1;
          return true;
        }
        cut_.rollback();
        break;
      }
      cut_.rollback();
      auto it = std::lower_bound(corridor->begin(), corridor->end(), refused_face_);
      if (reason != kRefusedCut || it == corridor->end() || *it != refused_face_) break;
      corridor->erase(it);
    }
  }
  return false;
}

}  // namespace pdemesh::layout_detail
