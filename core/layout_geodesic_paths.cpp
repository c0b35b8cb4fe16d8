// Exact geodesics as layout paths (layout_internal.h): one propagation per base vertex, then each
// base edge's geodesic inserted into the cut mesh and checked against the cut and the sectors.
#include "core/layout_internal.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <thread>
#include <vector>

#include "core/geodesic.h"
#include "core/parallel.h"

namespace pdemesh::layout_detail {

// One exact-geodesic propagation per base vertex, to its neighbours with a larger original id
// (so each base edge is traced once), stopped as soon as those targets are settled. With a
// decimation forest the propagation is restricted to the forest regions of the vertex and its base
// neighbours: the base edges' geodesics run there (a geodesic leaving that region would cross other
// base vertices' regions and most likely be refused anyway), and the window count of an
// unrestricted propagation grows with the whole surface it sweeps before the targets settle.
Status LayoutBuilder::compute_geodesics() {
  const auto t0 = std::chrono::steady_clock::now();
  GeodesicSolver& solver = this->solver();  // also used by the straightening, later
  if (!solver.status()) {
    stats_.geodesic_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return Status::success();  // every edge falls back; counted as unavailable
  }
  const std::size_t nf = in_.original->face_count();
  const std::size_t nb = base_vertices_.size();
  // Faces of each forest region (a face belongs to the regions of its corners), CSR.
  std::vector<std::uint32_t> region_start, region_faces;
  const bool restrict = !in_.collapsed_into.empty();
  if (restrict) {
    region_start.assign(nb + 1, 0);
    auto regions_of = [&](FaceId f, std::array<std::uint32_t, 3>& r) {
      int n = 0;
      for (VertexId v : in_.original->faces[f]) {
        const std::uint32_t c = base_id(cut_.cell[v]);
        if (c == kNone) continue;
        bool dup = false;
        for (int k = 0; k < n; ++k) dup = dup || r[k] == c;
        if (!dup) r[n++] = c;
      }
      return n;
    };
    std::array<std::uint32_t, 3> r{};
    for (FaceId f = 0; f < nf; ++f) {
      const int n = regions_of(f, r);
      for (int k = 0; k < n; ++k) ++region_start[r[k] + 1];
    }
    for (std::size_t c = 0; c < nb; ++c) region_start[c + 1] += region_start[c];
    region_faces.resize(region_start[nb]);
    std::vector<std::uint32_t> fill(region_start.begin(), region_start.end() - 1);
    for (FaceId f = 0; f < nf; ++f) {
      const int n = regions_of(f, r);
      for (int k = 0; k < n; ++k) region_faces[fill[r[k]]++] = f;
    }
  }
  std::vector<std::vector<std::uint32_t>> edges_from(nb);
  for (std::uint32_t e = 0; e < edges_.size(); ++e)
    if (!edges_[e].fixed) edges_from[edges_[e].ca].push_back(e);
  // The propagations are independent (each writes only its own edges' geodesics): spread them
  // over threads, each with its own solver, face mask and scratch.
  const int n_threads = std::max(1, std::min<int>(resolve_thread_count(opt_.threads), static_cast<int>(nb)));
  std::atomic<std::uint32_t> next_vertex{0};
  std::vector<std::size_t> windows(n_threads, 0);
  auto work = [&](int t, GeodesicSolver& my_solver) {
    GeodesicOptions gopt;
    gopt.dense_distance = false;  // only the paths are read: a query costs what it touches
    gopt.targets_only = true;     // and only those to the targets
    std::vector<Spoke> bsp;
    std::vector<std::uint32_t> region;
    for (;;) {
      const std::uint32_t c = next_vertex.fetch_add(1);
      if (c >= nb) break;
      if (edges_from[c].empty()) continue;
      gopt.targets.clear();
      for (std::uint32_t e : edges_from[c]) gopt.targets.push_back(edges_[e].b);
      region.assign(1, c);
      if (restrict) {
        base_.spokes(c, bsp);
        for (const Spoke& s : bsp) region.push_back(s.w);
        gopt.allowed_face_list.clear();
        for (std::uint32_t r : region)
          gopt.allowed_face_list.insert(gopt.allowed_face_list.end(), region_faces.begin() + region_start[r],
                                        region_faces.begin() + region_start[r + 1]);
      }
      Result<GeodesicResult> g = my_solver.propagate(base_vertices_[c], gopt);
      if (g) {
        windows[t] += g->windows_created;
        for (std::uint32_t e : edges_from[c]) {
          Result<std::vector<SurfacePoint>> p = my_solver.trace_path(edges_[e].b);
          if (!p || p->size() < 2) continue;
          std::reverse(p->begin(), p->end());
          if (p->front().kind != SurfacePoint::Kind::vertex || p->front().vertex != edges_[e].a ||
              p->back().kind != SurfacePoint::Kind::vertex || p->back().vertex != edges_[e].b)
            continue;
          edges_[e].length = path_length(*in_.original, *p);
          geodesic_[e] = std::move(*p);
        }
      }
    }
  };
  std::vector<std::thread> pool;
  std::vector<std::unique_ptr<GeodesicSolver>> solvers;
  for (int t = 1; t < n_threads; ++t)
    solvers.push_back(std::make_unique<GeodesicSolver>(solver.copy_precomputation()));
  for (int t = 1; t < n_threads; ++t) pool.emplace_back(work, t, std::ref(*solvers[t - 1]));
  work(0, solver);
  for (std::thread& th : pool) th.join();
  for (std::size_t w : windows) stats_.geodesic_windows += w;
  stats_.geodesic_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Status::success();
}

// Inserts the geodesic of edge e into the cut mesh (journal on): the polyline is walked straight
// from point to point inside the original face holding both, and every current edge it meets
// becomes a vertex (split there, or snapped onto an end of that edge), so the polyline becomes a
// chain of mesh edges. Meeting a cut edge is crossing an accepted path, meeting a blocked vertex is
// touching the cut or another base vertex: both refuse the geodesic, as does leaving / arriving
// outside the sector the base rotation asks for.
Status LayoutBuilder::insert_polyline(std::uint32_t e, const std::vector<SurfacePoint>& g,
                                      std::vector<VertexId>& verts, int& reason) {
  const VertexId a = edges_[e].a, b = edges_[e].b;
  const double snap = opt_.snap_fraction;
  verts.assign(1, a);
  reason = kUnavailable;
  refused_face_ = kNone;
  std::vector<Spoke> sp;
  for (std::size_t i = 1; i < g.size(); ++i) {
    const SurfacePoint& q = g[i];
    const bool last = i + 1 == g.size();
    Location lq;
    if (q.kind == SurfacePoint::Kind::vertex) {
      lq.kind = Location::Kind::vertex;
      lq.a = q.vertex;
    } else if (q.kind == SurfacePoint::Kind::edge) {
      lq.kind = Location::Kind::edge;
      lq.a = std::min(q.edge_a, q.edge_b);
      lq.b = std::max(q.edge_a, q.edge_b);
      lq.t = q.edge_a < q.edge_b ? q.t : 1 - q.t;
      if (lq.t <= 0) {
        lq.kind = Location::Kind::vertex;
      } else if (lq.t >= 1) {
        lq.kind = Location::Kind::vertex;
        lq.a = lq.b;
      }
    } else {
      return Status::success();  // face points only occur at face sources: not ours
    }
    auto in_closure = [&](FaceId f) {
      const Triangle& t = cut_.orig_tri[f];
      auto has = [&](VertexId v) { return t[0] == v || t[1] == v || t[2] == v; };
      return lq.kind == Location::Kind::vertex ? has(lq.a) : (has(lq.a) && has(lq.b));
    };
    // Walk straight from the current vertex towards q inside the original face that holds both,
    // splitting every current edge the segment crosses (crossing a cut edge = crossing a path).
    bool reached = false;
    for (std::size_t guard = 0; guard < 1024 && !reached; ++guard) {
      const VertexId cur = verts.back();
      if (lq.kind == Location::Kind::vertex && lq.a == cur) break;
      // The current face (cur, x, y) whose corner at cur holds the direction towards q.
      cut_.spokes(cur, sp);
      std::uint32_t best_h = kNone;
      std::array<double, 3> best_l{};
      double best_score = -kInf;
      for (const Spoke& s : sp) {
        if (s.out == kNone) continue;
        const FaceId F = cut_.parent[s.out / 3];
        if (!in_closure(F)) continue;
        const VertexId x = cut_.dst(s.out), y = cut_.dst(CutMesh::next(s.out));
        const auto pc = cut_.bary_in(F, cut_.loc[cur]), px = cut_.bary_in(F, cut_.loc[x]),
                   py = cut_.bary_in(F, cut_.loc[y]), pq = cut_.bary_in(F, lq);
        // Affine 2D coordinates (the first two barycentrics of F) are enough for ratios.
        const double ux = px[0] - pc[0], vx = px[1] - pc[1], uy = py[0] - pc[0], vy = py[1] - pc[1];
        const double uq = pq[0] - pc[0], vq = pq[1] - pc[1];
        const double det = ux * vy - uy * vx;
        if (std::abs(det) < 1e-300) continue;
        const double lx = (uq * vy - uy * vq) / det, ly = (ux * vq - uq * vx) / det;
        const double score = std::min(lx, ly);
        if (score > best_score) {
          best_score = score;
          best_h = s.out;
          best_l = {1 - lx - ly, lx, ly};
        }
      }
      if (best_h == kNone || best_score < -kOnEdge) return Status::success();
      const std::uint32_t h_cx = best_h, h_xy = CutMesh::next(best_h), h_yc = CutMesh::prev(best_h);
      const VertexId x = cut_.dst(h_cx), y = cut_.dst(h_xy);
      const auto [lc, lx, ly] = best_l;
      VertexId nxt = kNone;
      std::uint32_t split_h = kNone;
      double split_s = 0;
      if (lc < -kOnEdge) {  // q lies beyond edge x - y: cross it
        const double s = ly / (lx + ly);
        if (s <= snap)
          nxt = x;
        else if (s >= 1 - snap)
          nxt = y;
        else {
          split_h = h_xy;
          split_s = s;
        }
      } else {
        reached = true;
        if (lc <= kOnEdge) {  // q on edge x - y
          const double s = ly / (lx + ly);
          if (s <= snap)
            nxt = x;
          else if (s >= 1 - snap)
            nxt = y;
          else {
            split_h = h_xy;
            split_s = s;
          }
        } else if (ly <= kOnEdge) {  // on edge cur - x
          if (lx <= snap) break;
          if (lx >= 1 - snap)
            nxt = x;
          else {
            split_h = h_cx;
            split_s = lx;
          }
        } else if (lx <= kOnEdge) {  // on edge cur - y
          if (ly <= snap) break;
          if (ly >= 1 - snap)
            nxt = y;
          else {
            split_h = h_yc;
            split_s = lc;
          }
        } else {
          return Status::success();  // strictly inside a face: not a polyline of edge crossings
        }
      }
      if (split_h != kNone) {
        if (cut_.is_cut(split_h)) {
          refused_face_ = cut_.parent[split_h / 3];
          reason = kRefusedCut;
          return Status::success();
        }
        nxt = cut_.split_edge(split_h, split_s);
      } else {
        if (nxt == cur) continue;
        const std::uint32_t h = cut_.find_halfedge(cur, nxt, sp);
        if (h == kNone) return Status::success();
        const bool arrival = nxt == b && last && reached;
        if (cut_.is_cut(h) || (cut_.blocked[nxt] && !arrival)) {
          refused_face_ = cut_.parent[h / 3];
          reason = kRefusedCut;
          return Status::success();
        }
      }
      if (std::find(verts.begin(), verts.end(), nxt) != verts.end()) {
        reason = kRefusedCut;
        return Status::success();
      }
      verts.push_back(nxt);
    }
    const bool at_q = lq.kind == Location::Kind::vertex ? verts.back() == lq.a : reached;
    if (!at_q) return Status::success();
    if (verts.back() == b && !last) {
      reason = kRefusedCut;
      return Status::success();
    }
  }
  if (verts.back() != b || verts.size() < 2) return Status::success();
  std::vector<VertexId> allowed;
  if (Status s = sector(e, true, allowed); !s) return s;
  if (!contains(allowed, verts[1])) {
    reason = kRefusedSector;
    return Status::success();
  }
  if (Status s = sector(e, false, allowed); !s) return s;
  if (!contains(allowed, verts[verts.size() - 2])) {
    reason = kRefusedSector;
    return Status::success();
  }
  reason = kAccepted;
  return Status::success();
}

}  // namespace pdemesh::layout_detail
