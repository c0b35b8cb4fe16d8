// Patch layout (PIPELINE.md §2; paper §2.3; Praun, Sweldens, Schröder 2001, "Consistent mesh
// parameterizations", for tracing on the progressively cut surface).
//
// The original is held as a mutable half-edge mesh ("cut mesh"). An accepted path marks its edges
// as cut (labelled with the path id) and its vertices as blocked; nothing is duplicated, a vertex on
// the cut simply has one sector per pair of consecutive cut edges around it. So "trace on the
// surface cut open along the accepted paths" means: never use a cut edge, never pass through a
// blocked vertex, and leave / arrive through the spokes of the sector the base rotation asks for.
//
// Refinement invariant (why splits happen): after every accepted path, no uncut edge joins two
// blocked vertices (such edges are split at their midpoint). Then every face that is not a finished
// patch has a free vertex, free vertices of one cut component are connected, and every sector at a
// base vertex has an uncut spoke: an edge-graph path always exists between two sectors of one
// component. That is what makes the edge-graph fallback total.
#include "core/layout.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <functional>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "core/layout_internal.h"

namespace pdemesh::layout_detail {

namespace {

// Rounds of taking accepted paths out around edges no candidate path fits (see rip_up_around)
// before the layout gives up: the dragon's 2,000-face split-decimated base needs one.
constexpr std::size_t kMaxRipUps = 8;

}  // namespace

Error internal_error(const std::string& what) {
  return make_error(ErrorKind::internal, "layout_internal", "patch layout invariant broken: " + what);
}

Status LayoutBuilder::setup() {
  if (in_.original == nullptr)
    return make_error(ErrorKind::invalid_input, "layout_bad_input", "no original mesh given");
  const TriangleMesh& orig = *in_.original;
  n_orig_ = orig.vertex_count();
  if (orig.faces.empty() || in_.base_faces.empty())
    return make_error(ErrorKind::invalid_input, "layout_bad_input",
                      "the original or the base mesh has no faces");
  if (!in_.collapsed_into.empty() && in_.collapsed_into.size() != n_orig_)
    return make_error(ErrorKind::invalid_input, "layout_bad_input",
                      "the decimation forest does not have one entry per original vertex");
  if (Status s = cut_.build(orig.positions, orig.faces); !s) return s;
  cut_.orig_tri = orig.faces;
  cut_.loc.resize(n_orig_);
  for (VertexId v = 0; v < n_orig_; ++v) {
    cut_.loc[v].kind = Location::Kind::vertex;
    cut_.loc[v].a = v;
  }

  compact_.assign(n_orig_, kNone);
  std::vector<Triangle> compact_faces;
  compact_faces.reserve(in_.base_faces.size());
  for (const Triangle& f : in_.base_faces) {
    Triangle cf{};
    for (int k = 0; k < 3; ++k) {
      const VertexId v = f[k];
      if (v >= n_orig_)
        return make_error(ErrorKind::invalid_input, "layout_bad_input",
                          "a base face refers to a vertex that is not an original vertex");
      if (cut_.vface[v] == kNone)
        return make_error(ErrorKind::invalid_input, "layout_bad_input",
                          "a base vertex is not used by any original face");
      if (compact_[v] == kNone) {
        compact_[v] = static_cast<std::uint32_t>(base_vertices_.size());
        base_vertices_.push_back(v);
      }
      cf[k] = compact_[v];
    }
    compact_faces.push_back(cf);
  }
  std::vector<Vec3> bpos;
  for (VertexId v : base_vertices_) bpos.push_back(orig.positions[v]);
  if (Status s = base_.build(std::move(bpos), compact_faces); !s)
    return make_error(ErrorKind::invalid_input, s.error().code, "base mesh: " + s.error().message);

  for (std::uint32_t h = 0; h < 3 * base_.face_count(); ++h) {
    const std::uint32_t ca = base_.src(h), cb = base_.dst(h);
    if (base_.opp[h] != kNone && ca > cb) continue;
    BaseEdge e;
    e.ca = ca;
    e.cb = cb;
    e.a = base_vertices_[ca];
    e.b = base_vertices_[cb];
    e.left = h / 3;
    e.right = base_.opp[h] == kNone ? kNone : base_.opp[h] / 3;
    e.boundary = base_.opp[h] == kNone;
    e.fixed = e.boundary;
    if (e.a > e.b) {
      std::swap(e.a, e.b);
      std::swap(e.ca, e.cb);
      std::swap(e.left, e.right);
    }
    e.length = distance(orig.positions[e.a], orig.positions[e.b]);
    const std::uint64_t key = (std::uint64_t{std::min(ca, cb)} << 32) | std::max(ca, cb);
    edge_index_[key] = static_cast<std::uint32_t>(edges_.size());
    edges_.push_back(e);
  }
  accepted_.assign(edges_.size(), 0);
  straightened_.assign(edges_.size(), 0);
  forest_restricted_.assign(edges_.size(), 0);
  paths_.resize(edges_.size());
  cut_uf_.resize(base_vertices_.size());
  std::iota(cut_uf_.begin(), cut_uf_.end(), 0u);

  // Decimation-forest regions: each original vertex belongs to the base vertex at its tree's root.
  cut_.cell.assign(n_orig_, kNone);
  if (!in_.collapsed_into.empty()) {
    for (VertexId v = 0; v < n_orig_; ++v) {
      VertexId r = v;
      std::size_t steps = 0;
      while (in_.collapsed_into[r] != kNone && steps <= n_orig_) {
        r = in_.collapsed_into[r];
        if (r >= n_orig_)
          return make_error(ErrorKind::invalid_input, "layout_bad_input",
                            "the decimation forest refers to a vertex that does not exist");
        ++steps;
      }
      if (steps > n_orig_)
        return make_error(ErrorKind::invalid_input, "layout_bad_input", "the decimation forest has a cycle");
      cut_.cell[v] = r;
    }
  }
  for (VertexId v : base_vertices_) cut_.blocked[v] = 1;
  return Status::success();
}

// Marks path verts (a -> b or b -> a order does not matter) as the cut of base edge e.
Status LayoutBuilder::mark_path(std::uint32_t e, const std::vector<VertexId>& verts) {
  for (std::size_t i = 0; i + 1 < verts.size(); ++i) {
    const std::uint32_t h = cut_.find_halfedge(verts[i], verts[i + 1], scratch_);
    if (h == kNone) return internal_error("a path step is not a mesh edge");
    cut_.set_label(h, static_cast<std::int32_t>(e));
    if (cut_.opp[h] != kNone) cut_.set_label(cut_.opp[h], static_cast<std::int32_t>(e));
  }
  for (VertexId v : verts) cut_.block(v);
  return Status::success();
}

void LayoutBuilder::mark_base(std::uint32_t e, std::int32_t value) {
  const std::uint32_t h = base_.find_halfedge(edges_[e].ca, edges_[e].cb, scratch_);
  base_.label[h] = value;
  if (base_.opp[h] != kNone) base_.label[base_.opp[h]] = value;
}

Status LayoutBuilder::accept_boundary_paths() {
  for (std::uint32_t e = 0; e < edges_.size(); ++e) {
    if (!edges_[e].boundary) continue;
    // The base boundary half-edge runs x -> y with the base face on its left; the original's
    // boundary chain from x in the same sense must reach y before any other base vertex.
    const std::uint32_t bh = base_.find_halfedge(edges_[e].ca, edges_[e].cb, scratch_);
    std::uint32_t hx = bh;
    if (base_.opp[hx] != kNone) return internal_error("boundary edge with two faces");
    const VertexId x = base_vertices_[base_.src(hx)];
    const VertexId y = base_vertices_[base_.dst(hx)];
    std::vector<VertexId> chain{x};
    VertexId v = x;
    for (;;) {
      cut_.spokes(v, scratch_);
      const Spoke& first = scratch_.front();
      if (first.in != kNone)
        return make_error(ErrorKind::invalid_input, "layout_boundary_mismatch",
                          "a base boundary vertex is not on the original mesh boundary");
      v = first.w;
      chain.push_back(v);
      if (base_id(v) != kNone) break;
      if (chain.size() > n_orig_) return internal_error("boundary chain does not close");
    }
    if (v != y)
      return make_error(
          ErrorKind::invalid_input, "layout_boundary_mismatch",
          "a base boundary edge does not follow the original boundary chain between its vertices");
    if (x > y) std::reverse(chain.begin(), chain.end());
    if (Status s = mark_path(e, chain); !s) return s;
    mark_base(e, static_cast<std::int32_t>(e));
    LayoutPath& p = paths_[e];
    p.base_a = edges_[e].a;
    p.base_b = edges_[e].b;
    p.vertices = std::move(chain);
    p.kind = LayoutPath::Kind::boundary;
    accepted_[e] = 1;
    cut_uf_[cut_component(edges_[e].ca)] = cut_component(edges_[e].cb);
    ++stats_.boundary_paths;
  }
  for (std::uint32_t h = 0; h < cut_.opp.size(); ++h) {
    if (cut_.opp[h] == kNone && cut_.label[h] < 0)
      return make_error(ErrorKind::invalid_input, "layout_boundary_mismatch",
                        "an original boundary loop is not covered by base boundary edges");
  }
  return Status::success();
}

// The given chains (LayoutInput::fixed_paths), before anything is traced: each is a chain of
// original edges, so marking it cuts the original along it with no point inserted.
Status LayoutBuilder::accept_fixed_paths() {
  for (const std::vector<VertexId>& given : in_.fixed_paths) {
    bool usable = given.size() >= 2;
    for (VertexId v : given) usable = usable && v < n_orig_;
    const std::uint32_t e = usable ? edge_of(base_id(given.front()), base_id(given.back())) : kNone;
    if (e == kNone || accepted_[e] || edges_[e].boundary) {
      ++stats_.fixed_refused;
      continue;
    }
    // Inner vertices must be free (no base vertex, no other chain) and every step an uncut edge.
    for (std::size_t i = 1; i + 1 < given.size() && usable; ++i) usable = !cut_.blocked[given[i]];
    for (std::size_t i = 0; i + 1 < given.size() && usable; ++i) {
      const std::uint32_t h = cut_.find_halfedge(given[i], given[i + 1], scratch_);
      usable = h != kNone && !cut_.is_cut(h);
    }
    if (!usable) {
      ++stats_.fixed_refused;
      continue;
    }
    std::vector<VertexId> chain = given;
    if (chain.front() > chain.back()) std::reverse(chain.begin(), chain.end());
    if (Status s = mark_path(e, chain); !s) return s;
    mark_base(e, static_cast<std::int32_t>(e));
    LayoutPath& p = paths_[e];
    p.base_a = edges_[e].a;
    p.base_b = edges_[e].b;
    p.vertices = std::move(chain);
    p.kind = LayoutPath::Kind::fixed;
    edges_[e].fixed = true;
    accepted_[e] = 1;
    cut_uf_[cut_component(edges_[e].ca)] = cut_component(edges_[e].cb);
    ++stats_.fixed_paths;
  }
  return Status::success();
}

// Restores the refinement invariant at v: split every uncut edge from v to a blocked vertex.
Status LayoutBuilder::refine_around(VertexId v) {
  std::vector<Spoke> sp;
  for (std::size_t guard = 0; guard < 4096; ++guard) {
    if (cut_.vface[v] == kNone) return Status::success();
    cut_.spokes(v, sp);
    bool split = false;
    for (const Spoke& s : sp) {
      if (cut_.spoke_cut(s) || !cut_.blocked[s.w]) continue;
      cut_.split_edge(s.out, 0.5);
      ++stats_.refinement_splits;
      split = true;
      break;
    }
    if (!split) return Status::success();
  }
  return internal_error("refinement did not terminate");
}

// Spokes at one end of base edge e through which a path may leave: those of the sector between
// the accepted base edges that precede and follow e in the base rotation.
Status LayoutBuilder::sector(std::uint32_t e, bool at_a, std::vector<VertexId>& allowed) {
  allowed.clear();
  const std::uint32_t c = at_a ? edges_[e].ca : edges_[e].cb;
  const std::uint32_t other = at_a ? edges_[e].cb : edges_[e].ca;
  const VertexId v = base_vertices_[c];
  std::vector<Spoke> bsp;
  base_.spokes(c, bsp);
  const std::size_t k = bsp.size();
  std::size_t ib = k;
  for (std::size_t i = 0; i < k; ++i)
    if (bsp[i].w == other) ib = i;
  if (ib == k) return internal_error("base edge missing from its rotation");
  auto acc = [&](std::size_t i) { return accepted_[edge_of(c, bsp[i].w)] != 0; };
  std::vector<Spoke> ms;
  cut_.spokes(v, ms);
  std::size_t np = k, nn = k;
  for (std::size_t d = 1; d < k && np == k; ++d)
    if (acc((ib + k - d) % k)) np = (ib + k - d) % k;
  for (std::size_t d = 1; d < k && nn == k; ++d)
    if (acc((ib + d) % k)) nn = (ib + d) % k;
  if (np == k) {
    for (const Spoke& s : ms) {
      if (cut_.spoke_cut(s)) return internal_error("cut spoke at a base vertex without accepted paths");
      allowed.push_back(s.w);
    }
    return Status::success();
  }
  const auto ep = static_cast<std::int32_t>(edge_of(c, bsp[np].w));
  const auto en = static_cast<std::int32_t>(edge_of(c, bsp[nn].w));
  const std::size_t n = ms.size();
  std::size_t sp = n, sn = n;
  for (std::size_t i = 0; i < n; ++i) {
    if (!cut_.spoke_cut(ms[i])) continue;
    if (cut_.spoke_label(ms[i]) == ep) sp = i;
    if (cut_.spoke_label(ms[i]) == en) sn = i;
  }
  if (sp == n || sn == n) return internal_error("accepted path missing at its base vertex");
  for (std::size_t i = (sp + 1) % n; i != sn; i = (i + 1) % n) {
    if (cut_.spoke_cut(ms[i])) return internal_error("paths around a base vertex are out of order");
    allowed.push_back(ms[i].w);
  }
  return Status::success();
}

Status LayoutBuilder::commit_path(std::uint32_t e, std::vector<VertexId> verts, LayoutPath::Kind kind) {
  cut_.commit();
  accepted_[e] = 1;
  cut_uf_[cut_component(edges_[e].ca)] = cut_component(edges_[e].cb);
  LayoutPath& p = paths_[e];
  p.base_a = edges_[e].a;
  p.base_b = edges_[e].b;
  p.vertices = std::move(verts);
  p.kind = kind;
  for (VertexId v : p.vertices)
    if (Status s = refine_around(v); !s) return s;
  return Status::success();
}

// Every check of a path is local to the moment it is accepted: the cut original and the cut base
// agree in Euler characteristic, boundary loops and sectors, not in everything that matters for the
// edges still to come. Around the scan's tiny handles (the dragon, 2,000 base faces from the split
// decimation: base edges of 1-2 original edges near a tunnel) this can leave edges that no
// candidate fits, every one refused by the topology comparison. Then the accepted interior paths
// ending at any of their base vertices are taken out again (edges uncut, inner vertices freed, the
// refinement invariant restored), and the stuck edges are traced first: on the dragon one round
// (30 stuck edges, 102 paths re-traced) completes the layout.
Status LayoutBuilder::rip_up_around(const std::vector<std::uint32_t>& stuck,
                                    std::vector<std::uint32_t>& ripped) {
  std::vector<VertexId> ends;
  for (std::uint32_t e : stuck) {
    ends.push_back(edges_[e].a);
    ends.push_back(edges_[e].b);
  }
  std::sort(ends.begin(), ends.end());
  ends.erase(std::unique(ends.begin(), ends.end()), ends.end());
  auto is_end = [&](VertexId v) { return std::binary_search(ends.begin(), ends.end(), v); };
  for (std::uint32_t e = 0; e < edges_.size(); ++e) {
    if (!accepted_[e] || edges_[e].fixed || (!is_end(edges_[e].a) && !is_end(edges_[e].b))) continue;
    const std::vector<VertexId>& vs = paths_[e].vertices;
    for (std::size_t i = 0; i + 1 < vs.size(); ++i) {
      const std::uint32_t h = cut_.find_halfedge(vs[i], vs[i + 1], scratch_);
      if (h == kNone) return internal_error("a path step is not a mesh edge");
      cut_.set_label(h, -1);
      if (cut_.opp[h] != kNone) cut_.set_label(cut_.opp[h], -1);
    }
    for (std::size_t i = 1; i + 1 < vs.size(); ++i) cut_.unblock(vs[i]);
    mark_base(e, -1);
    accepted_[e] = 0;
    if (paths_[e].kind == LayoutPath::Kind::geodesic)
      --stats_.geodesic_paths;
    else
      --stats_.fallback_paths;
    stats_.straightened_paths -= straightened_[e];
    stats_.forest_restricted_paths -= forest_restricted_[e];
    straightened_[e] = forest_restricted_[e] = 0;
    paths_[e] = LayoutPath{};
    ripped.push_back(e);
  }
  stats_.ripped_paths += ripped.size();
  // Union-find cannot split: rebuilt from the paths still accepted.
  std::iota(cut_uf_.begin(), cut_uf_.end(), 0u);
  for (std::uint32_t e = 0; e < edges_.size(); ++e)
    if (accepted_[e]) cut_uf_[cut_component(edges_[e].ca)] = cut_component(edges_[e].cb);
  // A path that was a single edge between two base vertices is now an uncut edge joining two
  // blocked vertices: split again.
  for (VertexId v : ends)
    if (Status s = refine_around(v); !s) return s;
  return Status::success();
}

// Tries the candidates for edge e in order; false when none gives a valid cut yet (retry later).
Result<bool> LayoutBuilder::try_edge(std::uint32_t e) {
  const BaseEdge& be = edges_[e];
  std::vector<VertexId> allowed_a, allowed_b, verts;
  if (Status s = sector(e, true, allowed_a); !s) return s.error();
  if (Status s = sector(e, false, allowed_b); !s) return s.error();

  if (opt_.use_geodesics && !geodesic_[e].empty()) {
    int reason = 0;
    cut_.begin();
    if (Status s = insert_geodesic(e, verts, reason); !s) return s.error();
    if (reason == kAccepted) {
      Result<bool> kept = keep_if_topology_ok(e, verts, LayoutPath::Kind::geodesic);
      if (!kept) return kept.error();
      if (*kept) {
        ++stats_.geodesic_paths;
        return true;
      }
      ++stats_.geodesic_refused_topology;
    } else if (reason == kRefusedCut) {
      ++stats_.geodesic_refused_cut;
    } else if (reason == kRefusedSector) {
      ++stats_.geodesic_refused_sector;
    } else {
      ++stats_.geodesic_unavailable;
    }
    cut_.rollback();
    // The sectors' spoke lists were computed before the tentative insertion; still valid after
    // the rollback since the rollback restores the exact previous mesh.
  } else if (opt_.use_geodesics) {
    ++stats_.geodesic_unavailable;
  }

  std::vector<VertexId> cells_all;
  std::vector<VertexId> cells_forest;
  if (!in_.collapsed_into.empty()) {
    cells_forest = {be.a, be.b};
    for (FaceId f : {be.left, be.right}) {
      if (f == kNone) continue;
      for (VertexId v : in_.base_faces[f]) cells_forest.push_back(v);
    }
  }
  for (int attempt = 0; attempt < 2; ++attempt) {
    const std::vector<VertexId>& cells = attempt == 0 ? cells_all : cells_forest;
    if (attempt == 1 && cells.empty()) break;
    if (!trace_edge_path(cut_, be.a, allowed_a, be.b, allowed_b, cells, ws_, verts)) continue;
    if (opt_.straighten_fallbacks && opt_.use_geodesics) {
      Result<bool> straight = try_straightened(e, verts);
      if (!straight) return straight.error();
      if (*straight) {
        if (attempt == 1) {
          ++stats_.forest_restricted_paths;
          forest_restricted_[e] = 1;
        }
        return true;
      }
    }
    cut_.begin();
    Result<bool> kept = keep_if_topology_ok(e, verts, LayoutPath::Kind::fallback);
    if (!kept) return kept.error();
    if (*kept) {
      ++stats_.fallback_paths;
      if (attempt == 1) {
        ++stats_.forest_restricted_paths;
        forest_restricted_[e] = 1;
      }
      return true;
    }
    cut_.rollback();
  }
  return false;
}

// Marks verts as the cut of base edge e (journal on) and commits it when the cut original still
// matches the cut base mesh; otherwise takes the base mark back and returns false (the caller
// rolls the journal back).
Result<bool> LayoutBuilder::keep_if_topology_ok(std::uint32_t e, const std::vector<VertexId>& verts,
                                                LayoutPath::Kind kind) {
  mark_base(e, static_cast<std::int32_t>(e));
  if (Status s = mark_path(e, verts); !s) return s.error();
  if (!topology_ok(e, verts)) {
    mark_base(e, -1);
    ++stats_.topology_rejections;
    return false;
  }
  if (Status s = commit_path(e, verts, kind); !s) return s.error();
  return true;
}

Result<PatchLayout> LayoutBuilder::run() {
  const auto t0 = std::chrono::steady_clock::now();
  if (Status s = setup(); !s) return s.error();
  if (Status s = accept_boundary_paths(); !s) return s.error();
  if (Status s = accept_fixed_paths(); !s) return s.error();
  for (VertexId v : base_vertices_)
    if (Status s = refine_around(v); !s) return s.error();
  for (std::uint32_t e = 0; e < edges_.size(); ++e)
    if (accepted_[e])
      for (VertexId v : paths_[e].vertices)
        if (Status s = refine_around(v); !s) return s.error();

  geodesic_.assign(edges_.size(), {});
  if (opt_.use_geodesics)
    if (Status s = compute_geodesics(); !s) return s.error();

  // Order: a spanning forest first (Kruskal, boundary chains already joined), then the rest;
  // shortest first within each group, so short, unambiguous paths claim the surface first.
  std::vector<std::uint32_t> interior;
  for (std::uint32_t e = 0; e < edges_.size(); ++e)
    if (!accepted_[e]) interior.push_back(e);
  std::stable_sort(interior.begin(), interior.end(),
                   [&](std::uint32_t x, std::uint32_t y) { return edges_[x].length < edges_[y].length; });
  std::vector<std::uint32_t> uf(base_vertices_.size());
  std::iota(uf.begin(), uf.end(), 0u);
  std::function<std::uint32_t(std::uint32_t)> find = [&](std::uint32_t x) {
    while (uf[x] != x) x = uf[x] = uf[uf[x]];
    return x;
  };
  for (std::uint32_t e = 0; e < edges_.size(); ++e)
    if (accepted_[e]) uf[find(edges_[e].ca)] = find(edges_[e].cb);
  std::vector<std::uint32_t> order, rest;
  for (std::uint32_t e : interior) {
    const std::uint32_t x = find(edges_[e].ca), y = find(edges_[e].cb);
    if (x != y) {
      uf[x] = y;
      order.push_back(e);
    } else {
      rest.push_back(e);
    }
  }
  order.insert(order.end(), rest.begin(), rest.end());

  // See LayoutOptions::max_inserted_per_vertex: checked after every path, since once the
  // cascade starts each path costs more than all before it.
  const double max_inserted = opt_.max_inserted_per_vertex > 0
                                  ? opt_.max_inserted_per_vertex * static_cast<double>(n_orig_) + 65536.0
                                  : kInf;
  auto outgrown = [&]() -> std::optional<Error> {
    const std::size_t inserted = cut_.vertex_count() - n_orig_;
    if (static_cast<double>(inserted) <= max_inserted) return std::nullopt;
    return make_error(ErrorKind::cannot_process, "layout_too_complex",
                      "the paths between base vertices were squeezed between each other until " +
                          std::to_string(inserted) + " points had been inserted for " +
                          std::to_string(n_orig_) + " original vertices; another base mesh may lay out");
  };
  std::vector<std::uint32_t> queue = std::move(order);
  std::size_t rip_ups = 0;
  while (!queue.empty()) {
    std::vector<std::uint32_t> deferred;
    for (std::uint32_t e : queue) {
      Result<bool> ok = try_edge(e);
      if (!ok) return ok.error();
      if (!*ok) deferred.push_back(e);
      if (std::optional<Error> error = outgrown()) return *error;
    }
    if (deferred.size() == queue.size() && rip_ups < kMaxRipUps) {
      ++rip_ups;
      std::vector<std::uint32_t> ripped;
      if (Status s = rip_up_around(deferred, ripped); !s) return s.error();
      if (!ripped.empty()) {
        // The stuck edges first, then the paths taken out, shortest first again.
        std::stable_sort(ripped.begin(), ripped.end(), [&](std::uint32_t x, std::uint32_t y) {
          return edges_[x].length < edges_[y].length;
        });
        deferred.insert(deferred.end(), ripped.begin(), ripped.end());
        queue = std::move(deferred);
        continue;
      }
    }
    if (deferred.size() == queue.size()) {
      const BaseEdge& be = edges_[deferred.front()];
      return make_error(ErrorKind::cannot_process, "layout_invalid",
                        "no valid path found for base edge between original vertices " +
                            std::to_string(be.a) + " and " + std::to_string(be.b) + " (" +
                            std::to_string(deferred.size()) + " base edges left without a path)");
    }
    stats_.deferred_edges += deferred.size();
    queue = std::move(deferred);
  }

  const auto t_recut = std::chrono::steady_clock::now();
  if (opt_.recut_fallbacks && opt_.use_geodesics) {
    std::vector<std::uint32_t> fallbacks;
    for (std::uint32_t e = 0; e < edges_.size(); ++e)
      if (paths_[e].kind == LayoutPath::Kind::fallback) fallbacks.push_back(e);
    for (std::size_t i = 0; i < fallbacks.size(); ++i) {
      const std::uint32_t e = fallbacks[i];
      if (!presolved_current(e))
        presolve_ahead(i, fallbacks.size(), [&](std::size_t j) { return fallbacks[j]; });
      Result<bool> recut = recut_along_diagonal(e, RecutGoal::keep_corners);
      if (!recut) return recut.error();
      if (*recut) ++stats_.recut_paths;
    }
  }
  if (opt_.recut_thin_corners || opt_.recut_wide_corners)
    if (Status s = recut_bad_corners(); !s) return s.error();
  if (opt_.recut_bulging_sides)
    if (Status s = recut_bulging_sides(); !s) return s.error();
  stats_.recut_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_recut).count();
  presolved_ = {};
  presolve_scratch_ = {};
  if (std::optional<Error> error = outgrown()) return *error;

  Result<PatchLayout> out = extract();
  if (out) {
    out->stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return out;
}

Result<PatchLayout> LayoutBuilder::extract() {
  const auto t0 = std::chrono::steady_clock::now();
  PatchLayout L;
  const std::size_t nf = cut_.face_count();
  const std::size_t nb = in_.base_faces.size();

  // Arc fractions; interior path vertex -> (path, index) for orienting cut half-edges.
  std::vector<std::pair<std::uint32_t, std::uint32_t>> on_path(cut_.vertex_count(), {kNone, kNone});
  for (std::uint32_t e = 0; e < paths_.size(); ++e) {
    LayoutPath& p = paths_[e];
    if (p.vertices.size() < 2 || p.vertices.front() != p.base_a || p.vertices.back() != p.base_b)
      return internal_error("a path does not run between its base vertices");
    p.arc_fraction.assign(p.vertices.size(), 0.0);
    double total = 0;
    for (std::size_t i = 1; i < p.vertices.size(); ++i) {
      total += distance(cut_.pos[p.vertices[i - 1]], cut_.pos[p.vertices[i]]);
      p.arc_fraction[i] = total;
    }
    for (double& f : p.arc_fraction) f = total > 0 ? f / total : 0.0;
    p.arc_fraction.back() = 1.0;
    for (std::uint32_t i = 1; i + 1 < p.vertices.size(); ++i) {
      if (on_path[p.vertices[i]].first != kNone) return internal_error("two paths share a vertex");
      on_path[p.vertices[i]] = {e, i};
    }
  }
  auto index_on = [&](std::uint32_t e, VertexId v) -> std::uint32_t {
    const LayoutPath& p = paths_[e];
    if (v == p.base_a) return 0;
    if (v == p.base_b) return static_cast<std::uint32_t>(p.vertices.size() - 1);
    return on_path[v].first == e ? on_path[v].second : kNone;
  };

  // Regions: faces connected across uncut edges; each is named by the base face on the left of
  // any of its cut half-edges (which, with the path's direction, is a directed base edge).
  const SurfaceTopology topo = cut_topology(cut_, [this](VertexId v) { return base_id(v); });
  const std::size_t nr = topo.components.size();
  std::vector<std::uint32_t> region_face(nr, kNone);
  std::vector<std::uint32_t> face_region_count(nb, 0);
  std::size_t bad = 0;
  std::string first_problem;
  auto note = [&](const std::string& what) {
    ++bad;
    if (first_problem.empty()) first_problem = what;
  };
  std::vector<std::uint8_t> region_bad(nr, 0);
  for (std::uint32_t h = 0; h < 3 * nf; ++h) {
    if (!cut_.is_cut(h)) continue;
    const std::uint32_t r = topo.face_component[h / 3];
    const std::int32_t lab = cut_.label[h];
    if (lab < 0) return internal_error("unlabelled cut edge");
    const auto e = static_cast<std::uint32_t>(lab);
    const std::uint32_t iu = index_on(e, cut_.src(h)), iv = index_on(e, cut_.dst(h));
    if (iu == kNone || iv == kNone) return internal_error("cut edge not on its path");
    const bool forward = iv == iu + 1;
    const FaceId bf = forward ? edges_[e].left : edges_[e].right;
    if (bf == kNone) {
      region_bad[r] = 1;
      continue;
    }
    if (region_face[r] == kNone)
      region_face[r] = bf;
    else if (region_face[r] != bf)
      region_bad[r] = 1;
  }
  for (std::uint32_t r = 0; r < nr; ++r) {
    if (region_bad[r] || region_face[r] == kNone) {
      note("a region of the cut is bounded by paths of different base faces");
      continue;
    }
    ++face_region_count[region_face[r]];
  }
  for (std::size_t k = 0; k < nb; ++k)
    if (face_region_count[k] != 1)
      note("a base face has " + std::to_string(face_region_count[k]) + " regions");

  L.face_patch.assign(nf, kNone);
  for (FaceId f = 0; f < nf; ++f) {
    const std::uint32_t r = topo.face_component[f];
    if (!region_bad[r] && region_face[r] != kNone) L.face_patch[f] = region_face[r];
  }

  // Patches.
  L.patches.resize(nb);
  L.face_paths.resize(nb);
  std::vector<std::vector<FaceId>> faces_of(nb);
  for (FaceId f = 0; f < nf; ++f)
    if (L.face_patch[f] != kNone) faces_of[L.face_patch[f]].push_back(f);
  std::vector<VertexId> local(cut_.vertex_count(), kNone);
  double patch_area = 0;
  for (std::size_t k = 0; k < nb && bad == 0; ++k) {
    PatchDisk& P = L.patches[k];
    const Triangle& bfv = in_.base_faces[k];
    std::size_t side_edges = 0;
    for (int s = 0; s < 3; ++s) {
      const VertexId x = bfv[s], y = bfv[(s + 1) % 3];
      const std::uint32_t e = edge_of(compact_[x], compact_[y]);
      L.face_paths[k][s] = e;
      const LayoutPath& p = paths_[e];
      std::vector<VertexId> side = p.vertices;
      std::vector<double> frac = p.arc_fraction;
      if (x != p.base_a) {
        std::reverse(side.begin(), side.end());
        std::reverse(frac.begin(), frac.end());
        for (double& f : frac) f = 1.0 - f;
      }
      for (std::size_t i = 0; i + 1 < side.size(); ++i) {
        const std::uint32_t h = cut_.find_halfedge(side[i], side[i + 1], scratch_);
        if (h == kNone || cut_.src(h) != side[i] || L.face_patch[h / 3] != k) {
          note("a patch side does not run counter-clockwise along its patch");
          break;
        }
      }
      side_edges += side.size() - 1;
      P.sides[s] = std::move(side);
      P.side_fractions[s] = std::move(frac);
    }
    std::size_t boundary_halfedges = 0, interior_halfedges = 0;
    for (FaceId f : faces_of[k]) {
      Triangle lt{};
      for (int i = 0; i < 3; ++i) {
        const VertexId v = cut_.tri[f][i];
        if (local[v] == kNone) {
          local[v] = static_cast<VertexId>(P.positions.size());
          P.positions.push_back(cut_.pos[v]);
          P.source_vertex.push_back(v);
        }
        lt[i] = local[v];
        const std::uint32_t h = 3 * f + i;
        if (cut_.is_cut(h))
          ++boundary_halfedges;
        else
          ++interior_halfedges;
      }
      P.faces.push_back(lt);
      P.source_face.push_back(f);
      patch_area +=
          triangle_area(cut_.pos[cut_.tri[f][0]], cut_.pos[cut_.tri[f][1]], cut_.pos[cut_.tri[f][2]]);
    }
    for (int s = 0; s < 3; ++s)
      for (VertexId& v : P.sides[s]) {
        if (local[v] == kNone) {
          note("a patch side vertex is not in its patch");
          v = 0;
        } else {
          v = local[v];
        }
      }
    const long long V = static_cast<long long>(P.positions.size());
    const long long E = static_cast<long long>(boundary_halfedges + interior_halfedges / 2);
    const long long F = static_cast<long long>(P.faces.size());
    if (V - E + F != 1 || boundary_halfedges != side_edges) {
      note("a patch is not a disk bounded by its three paths");
      ++stats_.non_disk_patches;
    }
    if (P.sides[0].front() != local[bfv[0]] || P.sides[1].front() != local[bfv[1]] ||
        P.sides[2].front() != local[bfv[2]])
      note("a patch corner is not its base face's vertex");
    for (VertexId v : P.source_vertex) local[v] = kNone;
  }
  if (bad) {
    return make_error(ErrorKind::cannot_process, "layout_invalid_patch",
                      "the cut along the paths failed its checks (" + std::to_string(bad) +
                          " problems; first: " + first_problem + ")");
  }
  double area = 0;
  const TriangleMesh& orig = *in_.original;
  for (const Triangle& t : orig.faces)
    area += triangle_area(orig.positions[t[0]], orig.positions[t[1]], orig.positions[t[2]]);
  stats_.area_relative_error = area > 0 ? std::abs(patch_area - area) / area : 0.0;

  stats_.patches = nb;
  stats_.paths = paths_.size();
  stats_.points_inserted = cut_.vertex_count() - n_orig_;
  L.cut_mesh.positions = cut_.pos;
  L.cut_mesh.faces = cut_.tri;
  L.cut_face_original = cut_.parent;
  L.cut_vertex_original.reserve(cut_.loc.size());
  for (const Location& l : cut_.loc) {
    switch (l.kind) {
      case Location::Kind::vertex: L.cut_vertex_original.push_back(SurfacePoint::at_vertex(l.a)); break;
      case Location::Kind::edge: L.cut_vertex_original.push_back(SurfacePoint::on_edge(l.a, l.b, l.t)); break;
      case Location::Kind::face:
        L.cut_vertex_original.push_back(SurfacePoint::in_face(l.face, l.bary));
        break;
    }
  }
  L.paths = std::move(paths_);
  stats_.extract_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  L.stats = stats_;
  return L;
}

}  // namespace pdemesh::layout_detail

namespace pdemesh {

Result<PatchLayout> build_layout(const LayoutInput& input, const LayoutOptions& options) {
  layout_detail::LayoutBuilder builder(input, options);
  return builder.run();
}

}  // namespace pdemesh
