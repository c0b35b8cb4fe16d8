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
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <functional>
#include <iterator>
#include <limits>
#include <memory>
#include <numeric>
#include <optional>
#include <queue>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include "core/geodesic.h"
#include "core/parallel.h"

namespace pdemesh {
namespace {

constexpr std::uint32_t kNone = kInvalidId;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = 3.14159265358979323846;

// Where a cut-mesh vertex lies on the ORIGINAL surface.
struct Location {
  enum class Kind : std::uint8_t { vertex, edge, face } kind = Kind::vertex;
  VertexId a = kNone;  // vertex: the original vertex; edge: lower original end id
  VertexId b = kNone;  // edge: higher original end id
  double t = 0;        // edge: 0 at a, 1 at b
  FaceId face = kNone;  // face: the original face
  std::array<double, 3> bary{};
};

struct Spoke {
  VertexId w = kNone;     // neighbour
  std::uint32_t out = kNone;  // half-edge v -> w (kNone at the end of a boundary fan)
  std::uint32_t in = kNone;   // half-edge w -> v (kNone at the start of a boundary fan)
};

// Half-edge h = 3 * face + corner, running from tri[f][corner] to tri[f][corner + 1].
class CutMesh {
 public:
  std::vector<Vec3> pos;
  std::vector<Triangle> tri;
  std::vector<std::uint32_t> opp;
  std::vector<std::int32_t> label;  // path id on cut edges (both halves), -1 otherwise
  std::vector<FaceId> parent;       // original face containing this face
  std::vector<FaceId> vface;        // one face around each vertex (kNone: unreferenced)
  std::vector<std::uint8_t> blocked;
  std::vector<Location> loc;        // empty for the base mesh
  std::vector<VertexId> cell;       // decimation-forest root (base vertex, original id) or kNone
  std::vector<Triangle> orig_tri;   // the original faces, for locations

  static std::uint32_t next(std::uint32_t h) { return h - h % 3 + (h % 3 + 1) % 3; }
  static std::uint32_t prev(std::uint32_t h) { return h - h % 3 + (h % 3 + 2) % 3; }
  VertexId src(std::uint32_t h) const { return tri[h / 3][h % 3]; }
  VertexId dst(std::uint32_t h) const { return tri[h / 3][(h % 3 + 1) % 3]; }
  bool is_cut(std::uint32_t h) const { return opp[h] == kNone || label[h] >= 0; }
  bool spoke_cut(const Spoke& s) const {
    return s.out == kNone || s.in == kNone || label[s.out] >= 0;
  }
  std::int32_t spoke_label(const Spoke& s) const {
    return s.out != kNone ? label[s.out] : label[s.in];
  }
  std::size_t vertex_count() const { return pos.size(); }
  std::size_t face_count() const { return tri.size(); }

  // Builds adjacency; refuses non-manifold or inconsistently oriented input.
  Status build(std::vector<Vec3> positions, const std::vector<Triangle>& faces) {
    pos = std::move(positions);
    tri = faces;
    const std::size_t nv = pos.size();
    const std::size_t nh = tri.size() * 3;
    opp.assign(nh, kNone);
    label.assign(nh, -1);
    parent.resize(tri.size());
    std::iota(parent.begin(), parent.end(), FaceId{0});
    vface.assign(nv, kNone);
    blocked.assign(nv, 0);
    std::vector<std::uint32_t> start(nv + 1, 0);
    for (std::size_t f = 0; f < tri.size(); ++f) {
      for (int i = 0; i < 3; ++i) {
        const VertexId v = tri[f][i];
        if (v >= nv) return make_error(ErrorKind::invalid_input, "layout_bad_input", "a face refers to a vertex that does not exist");
        ++start[v + 1];
      }
      if (tri[f][0] == tri[f][1] || tri[f][1] == tri[f][2] || tri[f][0] == tri[f][2])
        return make_error(ErrorKind::invalid_input, "layout_bad_input", "a face repeats a vertex");
    }
    for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
    std::vector<std::uint32_t> out(nh);
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::uint32_t h = 0; h < nh; ++h) out[fill[src(h)]++] = h;
    for (std::uint32_t h = 0; h < nh; ++h) {
      const VertexId u = src(h), v = dst(h);
      for (std::uint32_t k = start[u]; k < start[u + 1]; ++k) {
        if (out[k] != h && dst(out[k]) == v)
          return make_error(ErrorKind::invalid_input, "layout_non_manifold",
                            "an edge is used twice in the same direction (non-manifold edge or inconsistent orientation)");
      }
      for (std::uint32_t k = start[v]; k < start[v + 1]; ++k) {
        if (dst(out[k]) == u) {
          opp[h] = out[k];
          break;
        }
      }
      vface[u] = h / 3;
    }
    std::vector<Spoke> sp;
    for (VertexId v = 0; v < nv; ++v) {
      if (vface[v] == kNone) continue;
      bool boundary = false;
      spokes(v, sp, &boundary);
      const std::size_t faces_seen = boundary ? sp.size() - 1 : sp.size();
      if (faces_seen != start[v + 1] - start[v])
        return make_error(ErrorKind::invalid_input, "layout_non_manifold",
                          "a vertex has more than one fan of faces (non-manifold vertex)");
    }
    return Status::success();
  }

  std::uint32_t corner_halfedge(FaceId f, VertexId v) const {
    for (std::uint32_t i = 0; i < 3; ++i)
      if (tri[f][i] == v) return 3 * f + i;
    return kNone;
  }

  // Spokes of v in counter-clockwise order (seen from outside). For a boundary vertex the first
  // spoke is its outgoing boundary edge and the last its incoming one.
  void spokes(VertexId v, std::vector<Spoke>& out, bool* boundary = nullptr) const {
    out.clear();
    const std::uint32_t h0 = corner_halfedge(vface[v], v);
    std::uint32_t h = h0;
    bool is_boundary = false;
    for (;;) {
      if (opp[h] == kNone) {
        is_boundary = true;
        break;
      }
      const std::uint32_t g = next(opp[h]);
      if (g == h0) break;
      h = g;
    }
    if (!is_boundary) h = h0;
    const std::uint32_t first = h;
    for (;;) {
      out.push_back(Spoke{dst(h), h, opp[h]});
      const std::uint32_t p = prev(h);
      if (opp[p] == kNone) {
        out.push_back(Spoke{src(p), kNone, p});
        break;
      }
      h = opp[p];
      if (h == first) break;
    }
    if (boundary) *boundary = is_boundary;
  }

  std::uint32_t find_halfedge(VertexId u, VertexId v, std::vector<Spoke>& scratch) const {
    spokes(u, scratch);
    for (const Spoke& s : scratch)
      if (s.w == v) return s.out != kNone ? s.out : (s.in != kNone ? s.in : kNone);
    return kNone;
  }

  // ---- journal: tentative changes (a candidate path) can be undone exactly ----
  struct FaceRecord {
    FaceId f;
    Triangle t;
    std::array<std::uint32_t, 3> o;
    std::array<std::int32_t, 3> l;
  };
  bool journal_on = false;
  std::vector<FaceRecord> jfaces;
  std::vector<std::pair<VertexId, FaceId>> jvface;
  std::vector<VertexId> jblocked;
  std::vector<VertexId> junblocked;
  std::size_t mark_faces = 0, mark_vertices = 0;

  void begin() {
    journal_on = true;
    jfaces.clear();
    jvface.clear();
    jblocked.clear();
    junblocked.clear();
    mark_faces = tri.size();
    mark_vertices = pos.size();
  }
  void commit() { journal_on = false; }
  void rollback() {
    for (auto it = jfaces.rbegin(); it != jfaces.rend(); ++it) {
      tri[it->f] = it->t;
      for (int i = 0; i < 3; ++i) {
        opp[3 * it->f + i] = it->o[i];
        label[3 * it->f + i] = it->l[i];
      }
    }
    for (auto it = jvface.rbegin(); it != jvface.rend(); ++it) vface[it->first] = it->second;
    for (VertexId v : jblocked) blocked[v] = 0;
    for (VertexId v : junblocked) blocked[v] = 1;
    tri.resize(mark_faces);
    opp.resize(3 * mark_faces);
    label.resize(3 * mark_faces);
    parent.resize(mark_faces);
    pos.resize(mark_vertices);
    vface.resize(mark_vertices);
    blocked.resize(mark_vertices);
    if (!loc.empty()) loc.resize(mark_vertices);
    if (!cell.empty()) cell.resize(mark_vertices);
    journal_on = false;
  }
  void touch(FaceId f) {
    if (journal_on && f < mark_faces)
      jfaces.push_back(FaceRecord{f, tri[f], {opp[3 * f], opp[3 * f + 1], opp[3 * f + 2]},
                                  {label[3 * f], label[3 * f + 1], label[3 * f + 2]}});
  }
  void set_vface(VertexId v, FaceId f) {
    if (journal_on && v < mark_vertices) jvface.emplace_back(v, vface[v]);
    vface[v] = f;
  }
  void block(VertexId v) {
    if (blocked[v]) return;
    blocked[v] = 1;
    if (journal_on && v < mark_vertices) jblocked.push_back(v);
  }
  void unblock(VertexId v) {
    if (!blocked[v]) return;
    blocked[v] = 0;
    if (journal_on && v < mark_vertices) junblocked.push_back(v);
  }
  void set_label(std::uint32_t h, std::int32_t l) {
    touch(h / 3);
    label[h] = l;
  }

  // Barycentric coordinates of a located vertex in original face f.
  std::array<double, 3> bary_in(FaceId f, const Location& l) const {
    std::array<double, 3> r{};
    const Triangle& t = orig_tri[f];
    switch (l.kind) {
      case Location::Kind::vertex:
        for (int k = 0; k < 3; ++k)
          if (t[k] == l.a) r[k] = 1;
        break;
      case Location::Kind::edge:
        for (int k = 0; k < 3; ++k) {
          if (t[k] == l.a) r[k] = 1 - l.t;
          if (t[k] == l.b) r[k] = l.t;
        }
        break;
      case Location::Kind::face:
        r = l.bary;
        break;
    }
    return r;
  }

  // Location of the point at parameter s along half-edge h (0 at src, 1 at dst).
  Location location_on(std::uint32_t h, double s) const {
    const Location& lu = loc[src(h)];
    const Location& lv = loc[dst(h)];
    VertexId ea = kNone, eb = kNone;
    if (lu.kind == Location::Kind::edge) {
      ea = lu.a;
      eb = lu.b;
    } else if (lv.kind == Location::Kind::edge) {
      ea = lv.a;
      eb = lv.b;
    } else if (lu.kind == Location::Kind::vertex && lv.kind == Location::Kind::vertex) {
      ea = std::min(lu.a, lv.a);
      eb = std::max(lu.a, lv.a);
    }
    auto param = [&](const Location& l) -> double {
      if (l.kind == Location::Kind::vertex) return l.a == ea ? 0.0 : (l.a == eb ? 1.0 : -1.0);
      if (l.kind == Location::Kind::edge && l.a == ea && l.b == eb) return l.t;
      return -1.0;
    };
    Location r;
    if (ea != kNone) {
      const double tu = param(lu), tv = param(lv);
      if (tu >= 0 && tv >= 0) {
        r.kind = Location::Kind::edge;
        r.a = ea;
        r.b = eb;
        r.t = (1 - s) * tu + s * tv;
        return r;
      }
    }
    const FaceId f = parent[h / 3];
    const auto bu = bary_in(f, lu), bv = bary_in(f, lv);
    r.kind = Location::Kind::face;
    r.face = f;
    for (int k = 0; k < 3; ++k) r.bary[k] = (1 - s) * bu[k] + s * bv[k];
    return r;
  }

  // Splits the edge of half-edge h at parameter s (0 at src(h)); returns the new vertex. The new
  // vertex joins the opposite corners of both faces, so it is free and adds only free spokes.
  VertexId split_edge(std::uint32_t h, double s) {
    const VertexId m = static_cast<VertexId>(pos.size());
    const VertexId u = src(h), v = dst(h);
    pos.push_back(pos[u] * (1 - s) + pos[v] * s);
    if (!loc.empty()) loc.push_back(location_on(h, s));
    if (!cell.empty()) cell.push_back(s < 0.5 ? cell[u] : cell[v]);
    blocked.push_back(0);
    vface.push_back(kNone);
    const std::uint32_t g = opp[h];
    const std::int32_t lab = label[h];

    const FaceId f1 = h / 3;
    const std::uint32_t i = h % 3;
    const VertexId w = tri[f1][(i + 2) % 3];
    const std::uint32_t h1_vw = 3 * f1 + (i + 1) % 3;
    const std::uint32_t o_vw = opp[h1_vw];
    const std::int32_t l_vw = label[h1_vw];
    touch(f1);
    const FaceId f1n = static_cast<FaceId>(tri.size());
    tri.push_back(Triangle{m, v, w});
    opp.insert(opp.end(), {kNone, o_vw, h1_vw});
    label.insert(label.end(), {lab, l_vw, -1});
    parent.push_back(parent[f1]);
    tri[f1][(i + 1) % 3] = m;  // f1 = (u, m, w)
    opp[h1_vw] = 3 * f1n + 2;
    label[h1_vw] = -1;
    if (o_vw != kNone) {
      touch(o_vw / 3);
      opp[o_vw] = 3 * f1n + 1;
    }
    set_vface(m, f1);
    if (vface[v] == f1) set_vface(v, f1n);

    if (g != kNone) {
      const FaceId f2 = g / 3;
      const std::uint32_t j = g % 3;
      const VertexId z = tri[f2][(j + 2) % 3];
      const std::uint32_t h2_uz = 3 * f2 + (j + 1) % 3;
      const std::uint32_t o_uz = opp[h2_uz];
      const std::int32_t l_uz = label[h2_uz];
      touch(f2);
      const FaceId f2n = static_cast<FaceId>(tri.size());
      tri.push_back(Triangle{m, u, z});
      opp.insert(opp.end(), {h, o_uz, h2_uz});
      label.insert(label.end(), {lab, l_uz, -1});
      parent.push_back(parent[f2]);
      tri[f2][(j + 1) % 3] = m;  // f2 = (v, m, z)
      opp[h2_uz] = 3 * f2n + 2;
      label[h2_uz] = -1;
      if (o_uz != kNone) {
        touch(o_uz / 3);
        opp[o_uz] = 3 * f2n + 1;
      }
      // h (u -> m) pairs with f2n's m -> u; g (v -> m) pairs with f1n's m -> v.
      opp[h] = 3 * f2n;
      opp[g] = 3 * f1n;
      opp[3 * f1n] = g;
      if (vface[u] == f2) set_vface(u, f1);
    } else {
      opp[h] = kNone;
      opp[3 * f1n] = kNone;
    }
    return m;
  }
};

// ---- topology of a cut surface ------------------------------------------------------------------

struct ComponentTopology {
  long long chi = 0;
  long long loops = 0;
  std::vector<std::uint64_t> corners;  // sorted (base vertex << 32 | starting path label + 1)
  bool operator==(const ComponentTopology&) const = default;
};

struct SurfaceTopology {
  std::vector<ComponentTopology> components;  // in component id order
  std::vector<std::uint32_t> face_component;
};

// base_id(v): index of v as a base vertex, or kNone.
SurfaceTopology cut_topology(const CutMesh& m, const std::function<std::uint32_t(VertexId)>& base_id) {
  SurfaceTopology r;
  const std::size_t nf = m.face_count();
  r.face_component.assign(nf, kNone);
  std::vector<FaceId> stack;
  std::uint32_t nc = 0;
  for (FaceId f0 = 0; f0 < nf; ++f0) {
    if (r.face_component[f0] != kNone) continue;
    r.face_component[f0] = nc;
    stack.push_back(f0);
    while (!stack.empty()) {
      const FaceId f = stack.back();
      stack.pop_back();
      for (std::uint32_t k = 0; k < 3; ++k) {
        const std::uint32_t h = 3 * f + k;
        if (m.is_cut(h)) continue;
        const FaceId g = m.opp[h] / 3;
        if (r.face_component[g] == kNone) {
          r.face_component[g] = nc;
          stack.push_back(g);
        }
      }
    }
    ++nc;
  }
  r.components.assign(nc, {});
  for (FaceId f = 0; f < nf; ++f) {
    auto& c = r.components[r.face_component[f]];
    c.chi += 1;
    for (std::uint32_t k = 0; k < 3; ++k) {
      const std::uint32_t h = 3 * f + k;
      if (m.is_cut(h) || h < m.opp[h]) c.chi -= 1;
    }
  }
  std::vector<Spoke> sp;
  for (VertexId v = 0; v < m.vertex_count(); ++v) {
    if (m.vface[v] == kNone) continue;
    const std::uint32_t bid = base_id(v);
    if (!m.blocked[v] && bid == kNone) {
      r.components[r.face_component[m.vface[v]]].chi += 1;
      continue;
    }
    bool boundary = false;
    m.spokes(v, sp, &boundary);
    const std::size_t n_faces = boundary ? sp.size() - 1 : sp.size();
    bool any_cut = false;
    for (std::size_t i = 0; i < n_faces; ++i) {
      if (!m.spoke_cut(sp[i])) continue;
      any_cut = true;
      auto& c = r.components[r.face_component[sp[i].out / 3]];
      c.chi += 1;
      if (bid != kNone)
        c.corners.push_back((std::uint64_t{bid} << 32) | static_cast<std::uint32_t>(m.spoke_label(sp[i]) + 1));
    }
    if (!any_cut) {
      auto& c = r.components[r.face_component[m.vface[v]]];
      c.chi += 1;
      if (bid != kNone) c.corners.push_back(std::uint64_t{bid} << 32);
    }
  }
  std::vector<std::uint8_t> seen(3 * nf, 0);
  for (std::uint32_t h0 = 0; h0 < 3 * nf; ++h0) {
    if (seen[h0] || !m.is_cut(h0)) continue;
    r.components[r.face_component[h0 / 3]].loops += 1;
    std::uint32_t h = h0;
    do {
      seen[h] = 1;
      std::uint32_t g = CutMesh::next(h);
      while (!m.is_cut(g)) g = CutMesh::next(m.opp[g]);
      h = g;
    } while (h != h0);
  }
  for (auto& c : r.components) std::sort(c.corners.begin(), c.corners.end());
  return r;
}

// ---- edge-graph shortest paths on the cut surface -----------------------------------------------

struct DijkstraWorkspace {
  std::vector<double> dist;
  std::vector<VertexId> pred;
  std::vector<VertexId> touched;
  std::vector<Spoke> spokes;
  void ensure(std::size_t n) {
    if (dist.size() < n) {
      dist.resize(n, kInf);
      pred.resize(n, kNone);
    }
  }
  void reset() {
    for (VertexId v : touched) {
      dist[v] = kInf;
      pred[v] = kNone;
    }
    touched.clear();
  }
};

bool contains(const std::vector<VertexId>& v, VertexId x) {
  return std::find(v.begin(), v.end(), x) != v.end();
}

// Shortest edge path from a (leaving through a neighbour in allowed_a) to b (arriving from a
// neighbour in allowed_b) through free vertices only; cells (if not empty) restricts the free
// vertices to those decimation-forest regions.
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

// ---- the layout builder -------------------------------------------------------------------------

struct BaseEdge {
  VertexId a = kNone, b = kNone;    // original ids, a < b
  std::uint32_t ca = kNone, cb = kNone;  // compact base ids
  FaceId left = kNone, right = kNone;    // base faces holding a -> b and b -> a
  bool boundary = false;
  double length = 0;
};

// Outcome of inserting a geodesic (insert_geodesic's reason).
constexpr int kAccepted = 0;
constexpr int kUnavailable = 1;    // the polyline could not be located on the cut mesh
constexpr int kRefusedCut = 2;     // it touches or crosses the cut, or another base vertex
constexpr int kRefusedSector = 3;  // it leaves or arrives in the wrong sector

// Barycentric coordinates below this (in units of the face being tested) count as zero: a point
// of the geodesic lies on that face's edge. Far below any edge-parameter snap, far above rounding
// of coordinates that are themselves computed from edge parameters.
constexpr double kOnEdge = 1e-9;
// A patch corner narrower than this (degrees, at the levels' scale) and than half its base
// triangle's angle is a thin wedge worth re-cutting (a 12-degree corner in a 60-degree parameter
// corner already squeezes the levels' triangles there about fivefold).
constexpr double kThinCornerDeg = 12;
// A patch corner wider than this (degrees, at the levels' scale) and than its base triangle's
// angle by kWideCornerSlackDeg makes a cap of the levels' corner triangle (apex 160 degrees:
// Q ~ 0.2 for equal sides; 171 degrees: 0.09, bunny_hr.draco.glb level 3), so it is re-cut too.
constexpr double kWideCornerDeg = 160;
constexpr double kWideCornerSlackDeg = 15;
// Level 1's middle triangle joins the three sides' arc-length midpoints. When one side bulges far
// from its chord the three nearly line up (suzanne: a 178-degree middle triangle, level-1 min Q
// 0.018, in a base face of Q 0.68), so a base face whose middle triangle's Q is below this and
// below half its own has its most bulging side re-cut.
constexpr double kMiddleQuality = 0.15;

// Rounds of taking accepted paths out around edges no candidate path fits (see rip_up_around)
// before the layout gives up: the dragon's 2,000-face split-decimated base needs one.
constexpr std::size_t kMaxRipUps = 8;

Error internal_error(const std::string& what) {
  return make_error(ErrorKind::internal, "layout_internal", "patch layout invariant broken: " + what);
}

// Scratch of one square-map build: union-face flags and local vertex indices (all clear between
// builds), spokes.
struct RecutScratch {
  std::vector<std::uint8_t> in_union;
  std::vector<std::int64_t> local_of;
  std::vector<Spoke> spokes;
};

// The mean-value system mapping the two patches of a path onto the unit square (recut_along_diagonal).
struct SquareSystem {
  std::vector<FaceId> faces;     // the union's faces
  std::vector<VertexId> locals;  // local index -> cut-mesh vertex: the boundary loop, then the unknowns
  std::size_t first_unknown = 0;
  std::vector<double> pu, pv;    // per local index; the loop's are set, the unknowns' 0 until solved
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::VectorXd rhs_u, rhs_v;

  // Gives cut-mesh vertex v the next local index (parameters 0 until set or solved).
  void add_local(VertexId v, std::vector<std::int64_t>& local_of) {
    local_of[v] = static_cast<std::int64_t>(locals.size());
    locals.push_back(v);
    pu.push_back(0);
    pv.push_back(0);
  }
};

// Identifies a system bit for bit (two independent 64-bit hashes over its size, entries and right
// hand sides), so a solution computed earlier is reused only for exactly the same system.
std::array<std::uint64_t, 2> fingerprint(const SquareSystem& sq) {
  std::uint64_t h1 = 0xcbf29ce484222325ull, h2 = 0x9e3779b97f4a7c15ull;
  auto mix = [&](std::uint64_t w) {
    h1 = (h1 ^ w) * 0x100000001b3ull;
    h2 += w * 0xbf58476d1ce4e5b9ull;
    h2 = ((h2 << 31) | (h2 >> 33)) * 0x94d049bb133111ebull;
  };
  auto bits = [](double x) {
    std::uint64_t w;
    std::memcpy(&w, &x, sizeof w);
    return w;
  };
  mix(static_cast<std::uint64_t>(sq.rhs_u.size()));
  mix(sq.triplets.size());
  for (const Eigen::Triplet<double>& t : sq.triplets) {
    mix((static_cast<std::uint64_t>(static_cast<std::uint32_t>(t.row())) << 32) |
        static_cast<std::uint32_t>(t.col()));
    mix(bits(t.value()));
  }
  for (Eigen::Index r = 0; r < sq.rhs_u.size(); ++r) {
    mix(bits(sq.rhs_u[r]));
    mix(bits(sq.rhs_v[r]));
  }
  return {h1, h2};
}

// A square map solved ahead of its re-cut (presolve_ahead).
struct PresolvedSquare {
  bool valid = false;   // computed and not yet used
  bool solved = false;  // solve_square_system's answer
  std::array<std::uint64_t, 2> fingerprint{};
  std::array<std::uint32_t, 2> versions{};  // patch_version_ of the path's two patches when solved
  Eigen::VectorXd su, sv;
};

class LayoutBuilder {
 public:
  LayoutBuilder(const LayoutInput& in, const LayoutOptions& opt) : in_(in), opt_(opt) {}

  Result<PatchLayout> run();

 private:
  Status setup();
  Status accept_boundary_paths();
  Status refine_around(VertexId v);
  Status sector(std::uint32_t e, bool at_a, std::vector<VertexId>& allowed);
  Status mark_path(std::uint32_t e, const std::vector<VertexId>& verts);
  void mark_base(std::uint32_t e, std::int32_t value);
  bool topology_ok(std::uint32_t e, const std::vector<VertexId>& verts);
  // Scratch of topology_ok: face flags (all zero between calls) and the faces grown.
  std::vector<std::uint8_t> side_, base_side_;
  std::array<std::vector<FaceId>, 2> visited_, base_visited_;
  Result<bool> try_edge(std::uint32_t e);
  Result<bool> keep_if_topology_ok(std::uint32_t e, const std::vector<VertexId>& verts, LayoutPath::Kind kind);
  Status commit_path(std::uint32_t e, std::vector<VertexId> verts, LayoutPath::Kind kind);
  Status rip_up_around(const std::vector<std::uint32_t>& stuck, std::vector<std::uint32_t>& ripped);
  Result<PatchLayout> extract();
  Status compute_geodesics();
  Status insert_geodesic(std::uint32_t e, std::vector<VertexId>& verts, int& reason) {
    return insert_polyline(e, geodesic_[e], verts, reason);
  }
  Status insert_polyline(std::uint32_t e, const std::vector<SurfacePoint>& g, std::vector<VertexId>& verts,
                         int& reason);
  Result<bool> try_straightened(std::uint32_t e, const std::vector<VertexId>& edge_path);
  // must_improve: keep the new path only if the smallest corner along it grows; otherwise only if
  // it does not fall below min(what it was, kThinCornerDeg).
  // What a re-cut must achieve to be kept (see recut_along_diagonal).
  enum class RecutGoal { keep_corners, open_thin, narrow_wide, straighten };
  Result<bool> recut_along_diagonal(std::uint32_t e, RecutGoal goal);
  Result<bool> build_square_system(std::uint32_t e, RecutScratch& scratch, SquareSystem& sq) const;
  void presolve_ahead(std::size_t i, std::size_t count, const std::function<std::uint32_t(std::size_t)>& expected);
  bool presolved_current(std::uint32_t e) const;
  struct CornerSpan {
    double smallest = 180, widest = 0;  // degrees
  };
  CornerSpan corners_along(std::uint32_t e) const;
  CornerSpan corner_angles(VertexId v, std::uint32_t e1, std::uint32_t e2) const;
  Vec3 path_midpoint(std::uint32_t e) const;
  double middle_quality(FaceId f) const;
  Status recut_bulging_sides();
  Status recut_bad_corners();
  // Built by compute_geodesics (or by the first straightening) unless the caller gave one, and
  // reused by try_straightened.
  std::unique_ptr<GeodesicSolver> own_solver_;
  // The solver on the original: the caller's (LayoutInput::geodesic_solver) or one built here
  // on first use.
  GeodesicSolver& solver() {
    if (in_.geodesic_solver != nullptr) return *in_.geodesic_solver;
    if (!own_solver_) own_solver_ = std::make_unique<GeodesicSolver>(*in_.original);
    return *own_solver_;
  }
  FaceId refused_face_ = kNone;  // original face where insert_polyline met the cut, if it did

  // Union-find over base vertices joined by accepted paths.
  std::uint32_t cut_component(std::uint32_t c) {
    while (cut_uf_[c] != c) c = cut_uf_[c] = cut_uf_[cut_uf_[c]];
    return c;
  }
  std::vector<std::uint32_t> cut_uf_;

  std::uint32_t base_id(VertexId v) const {
    return v < compact_.size() ? compact_[v] : kNone;
  }

  const LayoutInput& in_;
  const LayoutOptions& opt_;
  std::size_t n_orig_ = 0;
  CutMesh cut_;
  CutMesh base_;                       // base mesh over compact ids, labels = accepted edge ids
  std::vector<VertexId> base_vertices_;  // compact -> original id
  std::vector<std::uint32_t> compact_;   // original id -> compact (kNone for non-base)
  std::vector<BaseEdge> edges_;
  std::unordered_map<std::uint64_t, std::uint32_t> edge_index_;  // (ca, cb) sorted -> edge
  std::vector<std::uint8_t> accepted_;
  std::vector<std::uint8_t> straightened_, forest_restricted_;  // per edge: how its path was found (for the counts)
  std::vector<LayoutPath> paths_;
  LayoutStats stats_;
  DijkstraWorkspace ws_;
  std::vector<Spoke> scratch_;
  // Scratch of recut_along_diagonal (flags all clear between calls).
  RecutScratch recut_;
  // presolve_ahead's solutions, per edge (empty until the first), and per base face a count of the
  // re-cuts committed on its patch.
  std::vector<PresolvedSquare> presolved_;
  std::vector<std::uint32_t> patch_version_;
  std::vector<RecutScratch> presolve_scratch_;
  std::vector<std::vector<SurfacePoint>> geodesic_;  // per edge, original-mesh points, a -> b

  std::uint32_t edge_of(std::uint32_t ca, std::uint32_t cb) const {
    const std::uint64_t key = (std::uint64_t{std::min(ca, cb)} << 32) | std::max(ca, cb);
    auto it = edge_index_.find(key);
    return it == edge_index_.end() ? kNone : it->second;
  }
};

Status LayoutBuilder::setup() {
  if (in_.original == nullptr)
    return make_error(ErrorKind::invalid_input, "layout_bad_input", "no original mesh given");
  const TriangleMesh& orig = *in_.original;
  n_orig_ = orig.vertex_count();
  if (orig.faces.empty() || in_.base_faces.empty())
    return make_error(ErrorKind::invalid_input, "layout_bad_input", "the original or the base mesh has no faces");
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
        return make_error(ErrorKind::invalid_input, "layout_bad_input", "a base face refers to a vertex that is not an original vertex");
      if (cut_.vface[v] == kNone)
        return make_error(ErrorKind::invalid_input, "layout_bad_input", "a base vertex is not used by any original face");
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
        if (r >= n_orig_) return make_error(ErrorKind::invalid_input, "layout_bad_input", "the decimation forest refers to a vertex that does not exist");
        ++steps;
      }
      if (steps > n_orig_) return make_error(ErrorKind::invalid_input, "layout_bad_input", "the decimation forest has a cycle");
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
      if (chain.size() > n_orig_)
        return internal_error("boundary chain does not close");
    }
    if (v != y)
      return make_error(ErrorKind::invalid_input, "layout_boundary_mismatch",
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

// Compares the cut original with the cut base after tentatively cutting base edge e (both
// already marked). Skipped where the outcome is forced: cutting a disk component, or a genus-0
// component without separating it, cannot differ once the path uses the right sectors.
// Grows the pieces on the two sides of a cut edge (half-edges h0 and its twin) across uncut edges
// in lock-step, until they meet (returns -1: the cut does not separate there) or one side runs out
// (returns that side, 0 or 1; its faces are in visited[side] and flagged side + 1 in flags). With
// only_side >= 0 just that side is grown, to completion or until it reaches the other side's face.
// Flags are cleared again by the caller through `visited`.
int grow_sides(const CutMesh& m, std::uint32_t h0, int only_side, std::vector<std::uint8_t>& flags,
               std::array<std::vector<FaceId>, 2>& visited) {
  if (flags.size() < m.face_count()) flags.resize(m.face_count(), 0);
  visited[0].clear();
  visited[1].clear();
  const std::array<FaceId, 2> start{h0 / 3, m.opp[h0] / 3};
  std::array<std::size_t, 2> head{0, 0};
  for (int sd = 0; sd < 2; ++sd) {
    if (only_side >= 0 && sd != only_side) continue;
    flags[start[sd]] = static_cast<std::uint8_t>(sd + 1);
    visited[sd].push_back(start[sd]);
  }
  for (;;) {
    for (int sd = 0; sd < 2; ++sd) {
      if (only_side >= 0 && sd != only_side) continue;
      if (head[sd] == visited[sd].size()) return sd;
      const FaceId f = visited[sd][head[sd]++];
      for (std::uint32_t k = 0; k < 3; ++k) {
        const std::uint32_t h = 3 * f + k;
        if (m.is_cut(h)) continue;
        const FaceId g = m.opp[h] / 3;
        if (g == start[1 - sd]) return -1;
        if (flags[g] == 0) {
          flags[g] = static_cast<std::uint8_t>(sd + 1);
          visited[sd].push_back(g);
        } else if (flags[g] != sd + 1) {
          return -1;
        }
      }
    }
  }
}

// Whether the two sides of the cut edge h (both now boundary half-edges) lie on one boundary loop.
bool sides_on_one_loop(const CutMesh& m, std::uint32_t h0) {
  const std::uint32_t other = m.opp[h0];
  std::uint32_t h = h0;
  for (std::size_t guard = 0; guard < m.opp.size(); ++guard) {
    std::uint32_t g = CutMesh::next(h);
    while (!m.is_cut(g)) g = CutMesh::next(m.opp[g]);
    h = g;
    if (h == other) return true;
    if (h == h0) return false;
  }
  return false;
}

void clear_flags(std::vector<std::uint8_t>& flags, const std::array<std::vector<FaceId>, 2>& visited) {
  for (const auto& v : visited)
    for (FaceId f : v) flags[f] = 0;
}

// Topology of one piece of a cut surface, given as its faces (flags[f] == flag for exactly these).
ComponentTopology piece_topology(const CutMesh& m, const std::vector<FaceId>& faces,
                                 const std::vector<std::uint8_t>& flags, std::uint8_t flag,
                                 const std::function<std::uint32_t(VertexId)>& base_id) {
  ComponentTopology c;
  std::vector<VertexId> verts;
  for (FaceId f : faces) {
    c.chi += 1;
    for (std::uint32_t k = 0; k < 3; ++k) {
      const std::uint32_t h = 3 * f + k;
      if (m.is_cut(h) || h < m.opp[h]) c.chi -= 1;
      verts.push_back(m.tri[f][k]);
    }
  }
  std::sort(verts.begin(), verts.end());
  verts.erase(std::unique(verts.begin(), verts.end()), verts.end());
  std::vector<Spoke> sp;
  for (VertexId v : verts) {
    const std::uint32_t bid = base_id(v);
    if (!m.blocked[v] && bid == kNone) {
      c.chi += 1;
      continue;
    }
    bool boundary = false;
    m.spokes(v, sp, &boundary);
    const std::size_t n_faces = boundary ? sp.size() - 1 : sp.size();
    bool any_cut = false;
    for (std::size_t i = 0; i < n_faces; ++i) {
      if (!m.spoke_cut(sp[i])) continue;
      any_cut = true;
      if (flags[sp[i].out / 3] != flag) continue;
      c.chi += 1;
      if (bid != kNone)
        c.corners.push_back((std::uint64_t{bid} << 32) | static_cast<std::uint32_t>(m.spoke_label(sp[i]) + 1));
    }
    if (!any_cut) {
      c.chi += 1;
      if (bid != kNone) c.corners.push_back(std::uint64_t{bid} << 32);
    }
  }
  std::vector<std::uint32_t> cut_halfedges;
  for (FaceId f : faces)
    for (std::uint32_t k = 0; k < 3; ++k)
      if (m.is_cut(3 * f + k)) cut_halfedges.push_back(3 * f + k);
  std::sort(cut_halfedges.begin(), cut_halfedges.end());
  std::vector<std::uint8_t> seen(cut_halfedges.size(), 0);
  for (std::size_t i = 0; i < cut_halfedges.size(); ++i) {
    if (seen[i]) continue;
    c.loops += 1;
    std::uint32_t h = cut_halfedges[i];
    for (std::size_t guard = 0; guard <= cut_halfedges.size(); ++guard) {
      const auto it = std::lower_bound(cut_halfedges.begin(), cut_halfedges.end(), h);
      if (it == cut_halfedges.end() || *it != h) break;
      const auto j = static_cast<std::size_t>(it - cut_halfedges.begin());
      if (seen[j]) break;
      seen[j] = 1;
      std::uint32_t g = CutMesh::next(h);
      while (!m.is_cut(g)) g = CutMesh::next(m.opp[g]);
      h = g;
    }
  }
  std::sort(c.corners.begin(), c.corners.end());
  return c;
}

// Compares the cut original with the cut base after tentatively cutting base edge e (both already
// marked; verts is the new path). Where the new path joins two components of the cut graph the
// outcome is forced and nothing is compared. Otherwise both cuts are grown from the two sides of
// the new path / base edge: they must agree on whether it separates, and if it does, the pieces on
// the same side must have the same Euler characteristic, boundary loops and base-vertex sectors
// (the rest of the component then agrees by subtraction); if it does not, both must split one
// boundary loop or both must join two. Cost: the smaller piece, or one boundary loop.
bool LayoutBuilder::topology_ok(std::uint32_t e, const std::vector<VertexId>& verts) {
  if (!opt_.check_topology) return true;
  // An edge joining two different components of the accepted cut graph (boundary chains
  // included) joins two different boundary loops, or reaches a vertex not yet on the cut: such an
  // arc never separates and never changes the genus, whichever way it runs, so both cuts agree.
  if (cut_component(edges_[e].ca) != cut_component(edges_[e].cb)) return true;
  ++stats_.topology_checks;
  const std::uint32_t h_cut = cut_.find_halfedge(verts[0], verts[1], scratch_);
  if (h_cut == kNone || cut_.opp[h_cut] == kNone) return false;
  std::uint32_t h_base = base_.find_halfedge(edges_[e].ca, edges_[e].cb, scratch_);
  if (h_base == kNone || base_.opp[h_base] == kNone) return false;
  if (base_vertices_[base_.src(h_base)] != verts[0]) h_base = base_.opp[h_base];  // same direction as the path

  const int cut_side = grow_sides(cut_, h_cut, -1, side_, visited_);
  const int base_side = grow_sides(base_, h_base, cut_side < 0 ? 0 : cut_side, base_side_, base_visited_);
  bool ok = false;
  if (cut_side < 0 && base_side < 0) {
    // Neither separates: Euler characteristic and sectors change alike, only the loop count can
    // differ (+1 when the ends were on one loop, which the cut splits; -1 when it joins two loops).
    ok = sides_on_one_loop(cut_, h_cut) == sides_on_one_loop(base_, h_base);
  } else if (cut_side >= 0 && base_side == cut_side) {
    const auto flag = static_cast<std::uint8_t>(cut_side + 1);
    ok = piece_topology(cut_, visited_[cut_side], side_, flag, [this](VertexId v) { return base_id(v); }) ==
         piece_topology(base_, base_visited_[cut_side], base_side_, flag, [](VertexId v) { return v; });
  }
  clear_flags(side_, visited_);
  clear_flags(base_side_, base_visited_);
  return ok;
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
Status LayoutBuilder::rip_up_around(const std::vector<std::uint32_t>& stuck, std::vector<std::uint32_t>& ripped) {
  std::vector<VertexId> ends;
  for (std::uint32_t e : stuck) {
    ends.push_back(edges_[e].a);
    ends.push_back(edges_[e].b);
  }
  std::sort(ends.begin(), ends.end());
  ends.erase(std::unique(ends.begin(), ends.end()), ends.end());
  auto is_end = [&](VertexId v) { return std::binary_search(ends.begin(), ends.end(), v); };
  for (std::uint32_t e = 0; e < edges_.size(); ++e) {
    if (!accepted_[e] || edges_[e].boundary || (!is_end(edges_[e].a) && !is_end(edges_[e].b))) continue;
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
    if (paths_[e].kind == LayoutPath::Kind::geodesic) --stats_.geodesic_paths;
    else --stats_.fallback_paths;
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

// A fallback exists because the geodesic of its base edge was refused, mostly for running along
// or across a neighbouring path; its replacement (edge path or corridor geodesic) then runs beside
// that neighbour, and one of the two patches becomes a wedge a few degrees wide at the shared base
// vertex, where every level has slivers (bunny_hr with a tree-moved base: a 4-degree corner,
// level-5 min Q 0.09). Once every path is in place, the two patches of such a path form a disk
// with four corners (the path's base vertices and the two opposite ones). Mapped by mean-value
// coordinates onto the unit square, each side by arc length, the disk's diagonal between the
// path's base vertices splits both corners about evenly and keeps to the middle of the disk; the
// path is replaced by the preimage of that diagonal, straight in every face of the cut mesh
// since the map is linear there. False: the path stays (the union is not a disk with four
// corners, the map folds, the diagonal meets the disk's boundary, or the four patch corners along
// the path would not get better; see must_improve).
// Builds the square map's system for path e (see recut_along_diagonal) on the current cut mesh;
// reads the mesh only, so several threads can build for different paths at once, each with its
// own scratch. The scratch flags of sq.faces and sq.locals are left set (the caller clears them).
// False: the union is not a disk with four corners or has a zero-length edge or flat angle.
Result<bool> LayoutBuilder::build_square_system(std::uint32_t e, RecutScratch& scratch, SquareSystem& sq) const {
  const BaseEdge& be = edges_[e];
  const std::vector<VertexId>& old = paths_[e].vertices;
  const std::int32_t lab = static_cast<std::int32_t>(e);
  auto is_rim = [&](std::uint32_t h) {  // a half-edge on the boundary of the two patches' union
    return cut_.opp[h] == kNone || (cut_.label[h] >= 0 && cut_.label[h] != lab);
  };
  std::vector<std::uint8_t>& in_union = scratch.in_union;
  std::vector<std::int64_t>& local_of = scratch.local_of;
  in_union.resize(cut_.face_count(), 0);
  local_of.resize(cut_.vertex_count(), -1);
  std::vector<FaceId>& faces = sq.faces;
  std::vector<FaceId> stack;

  // The union: faces reached from the path across uncut edges and the path itself.
  for (std::size_t i = 0; i + 1 < old.size(); ++i) {
    const std::uint32_t h = cut_.find_halfedge(old[i], old[i + 1], scratch.spokes);
    if (h == kNone) return internal_error("a path step is not a mesh edge");
    for (std::uint32_t g : {h, cut_.opp[h]})
      if (g != kNone && !in_union[g / 3]) {
        in_union[g / 3] = 1;
        faces.push_back(g / 3);
        stack.push_back(g / 3);
      }
  }
  while (!stack.empty()) {
    const FaceId f = stack.back();
    stack.pop_back();
    for (std::uint32_t h = 3 * f; h < 3 * f + 3; ++h) {
      if (is_rim(h)) continue;
      const FaceId g = cut_.opp[h] / 3;
      if (!in_union[g]) {
        in_union[g] = 1;
        faces.push_back(g);
        stack.push_back(g);
      }
    }
  }

  // Its boundary must be one loop a -> x -> b -> y -> a through exactly four base vertices.
  std::unordered_map<VertexId, std::uint32_t> rim_out;
  for (FaceId f : faces)
    for (std::uint32_t h = 3 * f; h < 3 * f + 3; ++h)
      if (is_rim(h) && !rim_out.emplace(cut_.src(h), h).second) return false;
  std::vector<VertexId> loop;
  for (VertexId v = be.a;;) {
    auto it = rim_out.find(v);
    if (it == rim_out.end() || loop.size() > rim_out.size()) return false;
    loop.push_back(v);
    v = cut_.dst(it->second);
    if (v == be.a) break;
  }
  if (loop.size() != rim_out.size()) return false;
  std::vector<std::size_t> corners;
  for (std::size_t i = 0; i < loop.size(); ++i)
    if (base_id(loop[i]) != kNone) corners.push_back(i);
  if (corners.size() != 4 || loop[corners[2]] != be.b) return false;

  // Square parameters: corners (0,0) a, (1,0) x, (1,1) b, (0,1) y; sides by arc length. Local
  // indices: the loop first, then the unknowns (inner vertices).
  std::vector<VertexId>& locals = sq.locals;
  std::vector<double>& pu = sq.pu;
  std::vector<double>& pv = sq.pv;
  const std::size_t n = loop.size();
  constexpr double kCornerU[4] = {0, 1, 1, 0}, kCornerV[4] = {0, 0, 1, 1};
  for (int k = 0; k < 4; ++k) {
    const std::size_t i0 = corners[k], i1 = k == 3 ? n : corners[k + 1];
    double total = 0;
    for (std::size_t i = i0; i < i1; ++i) total += distance(cut_.pos[loop[i]], cut_.pos[loop[(i + 1) % n]]);
    double run = 0;
    for (std::size_t i = i0; i < i1; ++i) {
      const double f = total > 0 ? run / total : 0;
      sq.add_local(loop[i], local_of);
      pu.back() = kCornerU[k] + f * (kCornerU[(k + 1) % 4] - kCornerU[k]);
      pv.back() = kCornerV[k] + f * (kCornerV[(k + 1) % 4] - kCornerV[k]);
      run += distance(cut_.pos[loop[i]], cut_.pos[loop[(i + 1) % n]]);
    }
  }
  for (FaceId f : faces)
    for (VertexId w : cut_.tri[f])
      if (local_of[w] < 0) sq.add_local(w, local_of);
  sq.first_unknown = n;
  if (locals.size() == n) return false;

  // Floater's mean value weights: w_ij = (tan(alpha/2) + tan(beta/2)) / |x_j - x_i|.
  const Eigen::Index m = static_cast<Eigen::Index>(locals.size() - n);
  std::vector<Eigen::Triplet<double>>& triplets = sq.triplets;
  triplets.reserve(static_cast<std::size_t>(m) * 13);
  sq.rhs_u = Eigen::VectorXd::Zero(m);
  sq.rhs_v = Eigen::VectorXd::Zero(m);
  std::vector<Spoke>& sp = scratch.spokes;
  for (Eigen::Index r = 0; r < m; ++r) {
    const VertexId c = locals[n + static_cast<std::size_t>(r)];
    cut_.spokes(c, sp);
    double diagonal = 0;
    auto add = [&](VertexId w, double weight) {
      diagonal += weight;
      const std::size_t j = static_cast<std::size_t>(local_of[w]);
      if (j >= n) {
        triplets.emplace_back(r, static_cast<Eigen::Index>(j - n), -weight);
      } else {
        sq.rhs_u[r] += weight * pu[j];
        sq.rhs_v[r] += weight * pv[j];
      }
    };
    for (const Spoke& s : sp) {
      if (s.out == kNone) return false;
      const VertexId w = s.w, x = cut_.dst(CutMesh::next(s.out));
      const Vec3 dw = cut_.pos[w] - cut_.pos[c], dx = cut_.pos[x] - cut_.pos[c];
      const double lw = norm(dw), lx = norm(dx);
      const double denom = lw * lx + dot(dw, dx);
      if (lw == 0 || lx == 0 || !(denom > 0)) return false;  // a zero-length edge or a flat angle
      const double tan_half = norm(cross(dw, dx)) / denom;
      add(w, tan_half / lw);
      add(x, tan_half / lx);
    }
    triplets.emplace_back(r, r, diagonal);
  }
  return true;
}

// Solves the square map's system (the unknowns' u and v); false: singular or not finite.
bool solve_square_system(const SquareSystem& sq, Eigen::VectorXd& su, Eigen::VectorXd& sv) {
  const Eigen::Index m = sq.rhs_u.size();
  Eigen::SparseMatrix<double> system(m, m);
  system.setFromTriplets(sq.triplets.begin(), sq.triplets.end());
  // SparseLU with its default COLAMD ordering: on these small systems (dragon edge-path layout:
  // ~100 unknowns each) BiCGSTAB, natural and AMD orderings were all measured slower.
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.compute(system);
  if (lu.info() != Eigen::Success) return false;
  su = lu.solve(sq.rhs_u);
  sv = lu.solve(sq.rhs_v);
  if (lu.info() != Eigen::Success) return false;
  for (Eigen::Index r = 0; r < m; ++r)
    if (!std::isfinite(su[r]) || !std::isfinite(sv[r])) return false;
  return true;
}

// The re-cuts are sequential (each changes its two patches and the next one's choice depends on
// it), but most of their cost is the square map's sparse solve, which depends only on the two
// patches. When the re-cut at position i of a loop needs a solve, this solves in parallel its
// system and those of the next re-cuts expected (expected(j): the path the loop would re-cut at
// position j as things are now, kNone for none) whose two patches no earlier expected re-cut from
// i on touches, so they still hold when their turn comes. A re-cut uses a solution only for exactly
// the system it was computed from (same fingerprint), so the result is that of solving each in
// turn; a wrong expectation costs only time.
void LayoutBuilder::presolve_ahead(std::size_t i, std::size_t count,
                                   const std::function<std::uint32_t(std::size_t)>& expected) {
  // Look at most this far ahead and solve at most this many at once: enough to keep both cores
  // busy on systems of very different sizes, few enough that the expectation still holds.
  constexpr std::size_t kLookahead = 64, kBatch = 32;
  const int threads = resolve_thread_count(opt_.threads);
  if (threads <= 1) return;  // nothing to overlap: each re-cut solves its own
  presolved_.resize(edges_.size());
  patch_version_.resize(in_.base_faces.size(), 0);
  std::vector<std::uint32_t> batch;
  std::vector<FaceId> claimed;
  for (std::size_t j = i; j < count && j < i + kLookahead && batch.size() < kBatch; ++j) {
    const std::uint32_t e = expected(j);
    if (e == kNone) continue;
    const BaseEdge& be = edges_[e];
    if (be.boundary || be.left == kNone || be.right == kNone) continue;
    const bool conflict = contains(claimed, be.left) || contains(claimed, be.right);
    claimed.push_back(be.left);
    claimed.push_back(be.right);
    if (conflict || presolved_current(e) || std::find(batch.begin(), batch.end(), e) != batch.end()) continue;
    batch.push_back(e);
  }
  if (batch.size() < 2) return;  // only the current one: it solves itself
  // Build every system first, then solve the largest first: the batch's cost is mostly a few
  // large solves (the dragon's 2,000-face base: 29,670 unknowns, 0.2 s), so they must not start
  // last. Per-thread scratch kept across batches: its flags span the whole cut mesh.
  std::vector<RecutScratch>& scratch = presolve_scratch_;
  scratch.resize(static_cast<std::size_t>(threads));
  const std::size_t workers = std::min<std::size_t>(scratch.size(), batch.size());
  std::vector<SquareSystem> systems(batch.size());
  std::vector<std::uint8_t> built(batch.size(), 0);
  std::atomic<std::size_t> next{0};
  parallel_for(workers, static_cast<int>(workers), [&](std::size_t t) {
    RecutScratch& sc = scratch[t];
    for (std::size_t k; (k = next.fetch_add(1)) < batch.size();) {
      presolved_[batch[k]].valid = false;
      Result<bool> ok = build_square_system(batch[k], sc, systems[k]);
      for (FaceId f : systems[k].faces) sc.in_union[f] = 0;
      for (VertexId v : systems[k].locals) sc.local_of[v] = -1;
      built[k] = ok && *ok;  // if not, the re-cut itself finds the same and says so
    }
  });
  std::vector<std::size_t> order;
  for (std::size_t k = 0; k < batch.size(); ++k)
    if (built[k]) order.push_back(k);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
    return systems[x].rhs_u.size() > systems[y].rhs_u.size();
  });
  next = 0;
  parallel_for(order.size(), static_cast<int>(workers), [&](std::size_t i) {
    const std::size_t k = order[i];
    const std::uint32_t e = batch[k];
    PresolvedSquare& ps = presolved_[e];
    ps.solved = solve_square_system(systems[k], ps.su, ps.sv);
    ps.fingerprint = fingerprint(systems[k]);
    ps.versions = {patch_version_[edges_[e].left], patch_version_[edges_[e].right]};
    ps.valid = true;
  });
}

// Whether a solution for path e is at hand and its two patches have not changed since.
bool LayoutBuilder::presolved_current(std::uint32_t e) const {
  if (e >= presolved_.size() || !presolved_[e].valid) return false;
  const BaseEdge& be = edges_[e];
  return presolved_[e].versions == std::array<std::uint32_t, 2>{patch_version_[be.left], patch_version_[be.right]};
}

Result<bool> LayoutBuilder::recut_along_diagonal(std::uint32_t e, RecutGoal goal) {
  const BaseEdge& be = edges_[e];
  if (be.boundary || be.left == kNone || be.right == kNone) return false;
  const std::vector<VertexId> old = paths_[e].vertices;
  if (old.size() < 2) return false;
  // Scratch flags stay all clear between calls (cleared on every return), so the cost is that of
  // the two patches, not of the whole mesh (the dragon's edge-path layout re-cuts 18k paths).
  SquareSystem sq;
  std::vector<std::uint8_t>& in_union = recut_.in_union;
  std::vector<std::int64_t>& local_of = recut_.local_of;
  std::vector<FaceId>& faces = sq.faces;
  std::vector<VertexId>& locals = sq.locals;
  struct Clear {
    std::vector<std::uint8_t>& in_union;
    std::vector<std::int64_t>& local_of;
    std::vector<FaceId>& faces;
    std::vector<VertexId>& locals;
    ~Clear() {
      for (FaceId f : faces)
        if (f < in_union.size()) in_union[f] = 0;
      for (VertexId v : locals)
        if (v < local_of.size()) local_of[v] = -1;
    }
  } clear{in_union, local_of, faces, locals};
  Result<bool> built = build_square_system(e, recut_, sq);
  if (!built || !*built) return built;
  const std::size_t union_faces = faces.size();
  std::vector<double>& pu = sq.pu;
  std::vector<double>& pv = sq.pv;
  auto uv_index = [&](VertexId w) { return static_cast<std::size_t>(local_of[w]); };
  const std::size_t first_unknown = sq.first_unknown;
  std::vector<Spoke>& sp = recut_.spokes;

  Eigen::VectorXd su, sv;
  PresolvedSquare* presolved = e < presolved_.size() ? &presolved_[e] : nullptr;
  bool solved = false;
  if (presolved != nullptr && presolved->valid && presolved->fingerprint == fingerprint(sq)) {
    ++stats_.recut_presolved;
    solved = presolved->solved;
    su = std::move(presolved->su);
    sv = std::move(presolved->sv);
    presolved->valid = false;  // moved out; a later re-cut of e solves again
  } else {
    solved = solve_square_system(sq, su, sv);
  }
  if (!solved) return false;
  const Eigen::Index m = su.size();
  for (Eigen::Index r = 0; r < m; ++r) {
    pu[first_unknown + static_cast<std::size_t>(r)] = su[r];
    pv[first_unknown + static_cast<std::size_t>(r)] = sv[r];
  }
  for (FaceId f : faces) {
    const Triangle& t = cut_.tri[f];
    const std::size_t i = uv_index(t[0]), j = uv_index(t[1]), k = uv_index(t[2]);
    const double area2 = (pu[j] - pu[i]) * (pv[k] - pv[i]) - (pu[k] - pu[i]) * (pv[j] - pv[i]);
    if (!(area2 > 0)) return false;  // folded or flat: the map is not one-to-one
  }

  // Walk the diagonal from a towards b, splitting every edge it crosses. The old path is taken
  // out first (its edges uncut, its inner vertices free), all inside one journal transaction.
  cut_.begin();
  auto give_up = [&]() -> Result<bool> {
    cut_.rollback();
    return false;
  };
  for (std::size_t i = 0; i + 1 < old.size(); ++i) {
    const std::uint32_t h = cut_.find_halfedge(old[i], old[i + 1], scratch_);
    cut_.set_label(h, -1);
    if (cut_.opp[h] != kNone) cut_.set_label(cut_.opp[h], -1);
  }
  for (std::size_t i = 1; i + 1 < old.size(); ++i) cut_.unblock(old[i]);
  const double dir = 1 / std::sqrt(2.0);  // the diagonal's direction (dir, dir)
  const double snap = opt_.snap_fraction;
  std::vector<VertexId> verts{be.a};
  VertexId c = be.a;
  for (std::size_t guard = 0; c != be.b; ++guard) {
    if (guard > 4 * union_faces + 16) return give_up();
    // The face around c whose corner holds the diagonal's direction (c, p, q counter-clockwise).
    cut_.spokes(c, sp);
    std::uint32_t best = kNone;
    double best_score = -kInf;
    const std::size_t ic = uv_index(c);
    for (const Spoke& s : sp) {
      if (s.out == kNone || !in_union[s.out / 3]) continue;
      const std::size_t ip = uv_index(s.w), iq = uv_index(cut_.dst(CutMesh::next(s.out)));
      const double up = pu[ip] - pu[ic], vp = pv[ip] - pv[ic], uq = pu[iq] - pu[ic], vq = pv[iq] - pv[ic];
      const double lp = std::hypot(up, vp), lq = std::hypot(uq, vq);
      if (lp == 0 || lq == 0) continue;
      // Sines of the angles from side c-p to the direction and from the direction to side c-q.
      const double score = std::min((up * dir - vp * dir) / lp, (dir * vq - dir * uq) / lq);
      if (score > best_score) {
        best_score = score;
        best = s.out;
      }
    }
    if (best == kNone || best_score < -kOnEdge) return give_up();
    const std::uint32_t h_pq = CutMesh::next(best);
    const VertexId p = cut_.src(h_pq), q = cut_.dst(h_pq);
    const std::size_t ip = uv_index(p), iq = uv_index(q);
    const double eu = pu[iq] - pu[ip], ev = pv[iq] - pv[ip];
    const double den = eu * dir - ev * dir;
    if (den == 0) return give_up();
    const double s = ((pu[ic] - pu[ip]) * dir - (pv[ic] - pv[ip]) * dir) / den;
    VertexId next = kNone;
    if (s <= snap) {
      next = p;
    } else if (s >= 1 - snap) {
      next = q;
    } else {
      if (cut_.is_cut(h_pq)) return give_up();  // the diagonal would leave the disk
      const std::size_t old_faces = cut_.face_count();
      next = cut_.split_edge(h_pq, s);
      const double nu = (1 - s) * pu[ip] + s * pu[iq], nv = (1 - s) * pv[ip] + s * pv[iq];
      local_of.resize(cut_.vertex_count(), -1);
      sq.add_local(next, local_of);
      pu.back() = nu;
      pv.back() = nv;
      in_union.resize(cut_.face_count(), 0);
      for (FaceId f = static_cast<FaceId>(old_faces); f < cut_.face_count(); ++f) {
        in_union[f] = 1;  // the new faces are pieces of union faces
        faces.push_back(f);
      }
    }
    if (next != be.b && (cut_.blocked[next] || std::find(verts.begin(), verts.end(), next) != verts.end()))
      return give_up();
    verts.push_back(next);
    c = next;
  }
  if (Status st = mark_path(e, verts); !st) return st.error();
  // The worse level-1 middle triangle of the path's two faces (see recut_bulging_sides).
  auto middle = [&] { return std::min(middle_quality(be.left), middle_quality(be.right)); };
  const CornerSpan before = corners_along(e);
  const double middle_before = goal == RecutGoal::straighten ? middle() : 0;
  paths_[e].vertices = verts;
  const CornerSpan after = corners_along(e);
  const bool keep_thin_open = after.smallest >= std::min(before.smallest, kThinCornerDeg);
  bool kept = keep_thin_open;
  switch (goal) {
    case RecutGoal::keep_corners: break;
    case RecutGoal::open_thin: kept = after.smallest > before.smallest; break;
    case RecutGoal::narrow_wide: kept = keep_thin_open && after.widest < before.widest; break;
    case RecutGoal::straighten:  // better, without a new wide corner
      kept = keep_thin_open && middle() > middle_before && after.widest <= std::max(before.widest, kWideCornerDeg);
      break;
  }
  if (!kept) {
    paths_[e].vertices = old;
    return give_up();
  }
  for (VertexId v : verts)
    if (Status st = refine_around(v); !st) return st.error();
  cut_.commit();
  if (!patch_version_.empty()) {
    ++patch_version_[be.left];
    ++patch_version_[be.right];
  }
  return true;
}

// Smallest of the four patch corners along path e (its two patches at its two ends).
LayoutBuilder::CornerSpan LayoutBuilder::corners_along(std::uint32_t e) const {
  const BaseEdge& be = edges_[e];
  CornerSpan span;
  for (FaceId f : {be.left, be.right}) {
    if (f == kNone) continue;
    const Triangle& t = in_.base_faces[f];
    for (VertexId v : {be.a, be.b}) {
      const VertexId other = t[0] != be.a && t[0] != be.b ? t[0] : (t[1] != be.a && t[1] != be.b ? t[1] : t[2]);
      const std::uint32_t side = edge_of(compact_[v], compact_[other]);
      if (side == kNone) continue;
      const CornerSpan c = corner_angles(v, e, side);
      span.smallest = std::min(span.smallest, c.smallest);
      span.widest = std::max(span.widest, c.widest);
    }
  }
  return span;
}

// Angles (degrees) at base vertex v between paths e1 and e2 (both ending at v), seen at the scale
// of the levels: the smallest and the widest angle between the chords from v to the two paths'
// points at 1/32, 1/8 and 1/4 of their lengths (the corner triangles of levels 5, 3 and 2).
LayoutBuilder::CornerSpan LayoutBuilder::corner_angles(VertexId v, std::uint32_t e1, std::uint32_t e2) const {
  constexpr std::array<double, 3> kFractions = {1.0 / 32, 1.0 / 8, 1.0 / 4};
  // The points of path e at kFractions of its length from its end at v, in one walk.
  auto points_at = [&](std::uint32_t e) {
    const std::vector<VertexId>& vs = paths_[e].vertices;
    const bool from_a = vs.front() == v;
    const std::size_t n = vs.size();
    auto at = [&](std::size_t i) { return cut_.pos[vs[from_a ? i : n - 1 - i]]; };
    double total = 0;
    for (std::size_t i = 1; i < n; ++i) total += distance(at(i - 1), at(i));
    std::array<Vec3, 3> out;
    out.fill(at(n - 1));
    std::size_t k = 0;
    double run = 0;
    for (std::size_t i = 1; i < n && k < kFractions.size(); ++i) {
      const double step = distance(at(i - 1), at(i));
      for (; k < kFractions.size() && step > 0 && run + step >= kFractions[k] * total; ++k)
        out[k] = at(i - 1) + ((kFractions[k] * total - run) / step) * (at(i) - at(i - 1));
      run += step;
    }
    return out;
  };
  const std::array<Vec3, 3> p1 = points_at(e1), p2 = points_at(e2);
  CornerSpan span;
  for (std::size_t k = 0; k < kFractions.size(); ++k) {
    const Vec3 d1 = p1[k] - cut_.pos[v], d2 = p2[k] - cut_.pos[v];
    const double l = norm(d1) * norm(d2);
    if (l == 0) return CornerSpan{0, 180};
    const double a = std::acos(std::clamp(dot(d1, d2) / l, -1.0, 1.0)) * 180 / kPi;
    span.smallest = std::min(span.smallest, a);
    span.widest = std::max(span.widest, a);
  }
  return span;
}

// The arc-length midpoint of path e: level 1's point on that base edge.
Vec3 LayoutBuilder::path_midpoint(std::uint32_t e) const {
  const std::vector<VertexId>& vs = paths_[e].vertices;
  double total = 0;
  for (std::size_t i = 1; i < vs.size(); ++i) total += distance(cut_.pos[vs[i - 1]], cut_.pos[vs[i]]);
  double run = 0;
  for (std::size_t i = 1; i < vs.size(); ++i) {
    const double step = distance(cut_.pos[vs[i - 1]], cut_.pos[vs[i]]);
    if (step > 0 && run + step >= 0.5 * total)
      return cut_.pos[vs[i - 1]] + ((0.5 * total - run) / step) * (cut_.pos[vs[i]] - cut_.pos[vs[i - 1]]);
    run += step;
  }
  return cut_.pos[vs.back()];
}

// Q of level 1's middle triangle of base face f (its three sides' midpoints); 1 when a side has no
// path (boundary faces are measured the same way: the boundary chain is the path).
double LayoutBuilder::middle_quality(FaceId f) const {
  if (f == kNone) return 1;
  const Triangle& t = in_.base_faces[f];
  std::array<Vec3, 3> m;
  for (int k = 0; k < 3; ++k) {
    const std::uint32_t e = edge_of(compact_[t[k]], compact_[t[(k + 1) % 3]]);
    if (e == kNone || paths_[e].vertices.size() < 2) return 1;
    m[k] = path_midpoint(e);
  }
  return triangle_quality(m[0], m[1], m[2]);
}

// See kMiddleQuality: worst faces first, each side tried in order of how far its midpoint lies
// from its chord's (relative to the chord) until the middle triangle is no longer bad. Where the
// bulge is forced by the surface (bun_zipper's sides around its holes) no re-cut helps.
Status LayoutBuilder::recut_bulging_sides() {
  auto base_quality = [&](FaceId f) {
    const Triangle& t = in_.base_faces[f];
    return triangle_quality(cut_.pos[t[0]], cut_.pos[t[1]], cut_.pos[t[2]]);
  };
  auto is_bad = [&](FaceId f) {
    const double q = middle_quality(f);
    return q < kMiddleQuality && q < 0.5 * base_quality(f);
  };
  // The sides in order of bulge (most first).
  auto sides_by_bulge = [&](FaceId f) {
    const Triangle& t = in_.base_faces[f];
    std::array<std::pair<double, std::uint32_t>, 3> sides{};
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t e = edge_of(compact_[t[k]], compact_[t[(k + 1) % 3]]);
      sides[k] = {-1.0, kNone};
      if (e == kNone || edges_[e].boundary) continue;
      const Vec3 a = cut_.pos[t[k]], b = cut_.pos[t[(k + 1) % 3]];
      const double chord = distance(a, b);
      sides[k] = {chord > 0 ? distance(path_midpoint(e), 0.5 * (a + b)) / chord : 0, e};
    }
    std::sort(sides.begin(), sides.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
    return sides;
  };
  std::vector<std::pair<double, FaceId>> bad;
  for (FaceId f = 0; f < in_.base_faces.size(); ++f)
    if (is_bad(f)) bad.push_back({middle_quality(f), f});
  std::sort(bad.begin(), bad.end());
  auto expected = [&](std::size_t j) { return is_bad(bad[j].second) ? sides_by_bulge(bad[j].second)[0].second : kNone; };
  for (std::size_t i = 0; i < bad.size(); ++i) {
    // The most bulging side first; when its re-cut does not help, the next.
    for (const auto& [bulge, e] : sides_by_bulge(bad[i].second)) {
      if (e == kNone || !is_bad(bad[i].second)) break;
      if (!presolved_current(e)) presolve_ahead(i, bad.size(), expected);
      Result<bool> recut = recut_along_diagonal(e, RecutGoal::straighten);
      if (!recut) return recut.error();
      if (*recut) ++stats_.recut_bulging_sides;
    }
  }
  return Status::success();
}

// Two geodesics from one base vertex can run side by side for a while (on fandisk, a path that
// crosses a crease follows its neighbour up to the crease and then turns away); the patch between
// them is then a thin wedge at that vertex and every level has slivers there (fandisk with a
// tree-moved base: a 1.4-degree corner, level-5 min Q 0.035). Such a corner is opened by
// re-cutting one of its two paths along the diagonal of that path's two patches: the one whose
// other patch has the wider corner there, so the diagonal has room to share. The opposite, a
// corner opened nearly flat (paths leaving a base vertex almost in opposite directions), makes a
// cap of every level's corner triangle; it is narrowed the same way through the side whose other
// patch has the narrower corner there. Thin corners first, narrowest first; then wide ones, widest
// first.
Status LayoutBuilder::recut_bad_corners() {
  struct Corner {
    double key;  // see badness: the worst corner first
    FaceId face;
    int corner;
  };
  auto base_angle = [&](FaceId f, int k) {
    const Triangle& t = in_.base_faces[f];
    const Vec3 p = cut_.pos[t[k]];
    const Vec3 d1 = cut_.pos[t[(k + 1) % 3]] - p, d2 = cut_.pos[t[(k + 2) % 3]] - p;
    return std::acos(std::clamp(dot(d1, d2) / (norm(d1) * norm(d2)), -1.0, 1.0)) * 180 / kPi;
  };
  auto side = [&](FaceId f, int k, int step) {  // the base edge from corner k to corner k + step
    const Triangle& t = in_.base_faces[f];
    return edge_of(compact_[t[k]], compact_[t[(k + step) % 3]]);
  };
  auto surface_angles = [&](FaceId f, int k) {
    return corner_angles(in_.base_faces[f][k], side(f, k, 1), side(f, k, 2));
  };
  // A bad corner's sort key (thin: its smallest angle; wide: minus its widest, so the worst comes
  // first); nullopt for a corner that is not bad.
  auto badness = [&](FaceId f, int k, bool thin) -> std::optional<double> {
    const CornerSpan a = surface_angles(f, k);
    const double base = base_angle(f, k);
    if (thin && a.smallest < std::min(kThinCornerDeg, 0.5 * base)) return a.smallest;
    if (!thin && a.widest > kWideCornerDeg && a.widest > base + kWideCornerSlackDeg) return -a.widest;
    return std::nullopt;
  };
  // Of the two sides at a corner, the one whose patch on the other side has the widest (thin
  // corner) or the narrowest (wide corner) corner at this vertex.
  auto pick_side = [&](const Corner& c, bool thin) {
    const VertexId v = in_.base_faces[c.face][c.corner];
    std::uint32_t pick = kNone;
    double best = thin ? -1 : 361;
    for (int step : {1, 2}) {
      const std::uint32_t e = side(c.face, c.corner, step);
      if (e == kNone || edges_[e].boundary) continue;
      const FaceId other = edges_[e].left == c.face ? edges_[e].right : edges_[e].left;
      if (other == kNone) continue;
      int ko = 0;
      while (ko < 3 && in_.base_faces[other][ko] != v) ++ko;
      if (ko == 3) continue;
      const double a = surface_angles(other, ko).smallest;
      if (thin ? a > best : a < best) {
        best = a;
        pick = e;
      }
    }
    return pick;
  };
  auto pass = [&](bool thin) -> Status {
    std::vector<Corner> bad;
    for (FaceId f = 0; f < in_.base_faces.size(); ++f)
      for (int k = 0; k < 3; ++k)
        if (const std::optional<double> key = badness(f, k, thin)) bad.push_back({*key, f, k});
    std::sort(bad.begin(), bad.end(), [](const Corner& x, const Corner& y) { return x.key < y.key; });
    auto still_bad = [&](const Corner& c) { return badness(c.face, c.corner, thin).has_value(); };
    auto expected = [&](std::size_t j) { return still_bad(bad[j]) ? pick_side(bad[j], thin) : kNone; };
    for (std::size_t i = 0; i < bad.size(); ++i) {
      if (!still_bad(bad[i])) continue;  // changed meanwhile
      const std::uint32_t pick = pick_side(bad[i], thin);
      if (pick == kNone) continue;
      if (!presolved_current(pick)) presolve_ahead(i, bad.size(), expected);
      Result<bool> recut = recut_along_diagonal(pick, thin ? RecutGoal::open_thin : RecutGoal::narrow_wide);
      if (!recut) return recut.error();
      if (*recut) ++(thin ? stats_.recut_paths : stats_.recut_wide_corners);
    }
    return Status::success();
  };
  if (opt_.recut_thin_corners)
    if (Status s = pass(true); !s) return s;
  if (opt_.recut_wide_corners)
    if (Status s = pass(false); !s) return s;
  return Status::success();
}

Result<PatchLayout> LayoutBuilder::run() {
  const auto t0 = std::chrono::steady_clock::now();
  if (Status s = setup(); !s) return s.error();
  if (Status s = accept_boundary_paths(); !s) return s.error();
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
  std::stable_sort(interior.begin(), interior.end(), [&](std::uint32_t x, std::uint32_t y) {
    return edges_[x].length < edges_[y].length;
  });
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
                          std::to_string(inserted) + " points had been inserted for " + std::to_string(n_orig_) +
                          " original vertices; another base mesh may lay out");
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
        std::stable_sort(ripped.begin(), ripped.end(),
                         [&](std::uint32_t x, std::uint32_t y) { return edges_[x].length < edges_[y].length; });
        deferred.insert(deferred.end(), ripped.begin(), ripped.end());
        queue = std::move(deferred);
        continue;
      }
    }
    if (deferred.size() == queue.size()) {
      const BaseEdge& be = edges_[deferred.front()];
      return make_error(ErrorKind::cannot_process, "layout_invalid",
                        "no valid path found for base edge between original vertices " + std::to_string(be.a) +
                            " and " + std::to_string(be.b) + " (" + std::to_string(deferred.size()) +
                            " base edges left without a path)");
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
    if (region_face[r] == kNone) region_face[r] = bf;
    else if (region_face[r] != bf) region_bad[r] = 1;
  }
  for (std::uint32_t r = 0; r < nr; ++r) {
    if (region_bad[r] || region_face[r] == kNone) {
      note("a region of the cut is bounded by paths of different base faces");
      continue;
    }
    ++face_region_count[region_face[r]];
  }
  for (std::size_t k = 0; k < nb; ++k)
    if (face_region_count[k] != 1) note("a base face has " + std::to_string(face_region_count[k]) + " regions");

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
        if (cut_.is_cut(h)) ++boundary_halfedges;
        else ++interior_halfedges;
      }
      P.faces.push_back(lt);
      patch_area += triangle_area(cut_.pos[cut_.tri[f][0]], cut_.pos[cut_.tri[f][1]], cut_.pos[cut_.tri[f][2]]);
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
                      "the cut along the paths failed its checks (" + std::to_string(bad) + " problems; first: " +
                          first_problem + ")");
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
  L.paths = std::move(paths_);
  stats_.extract_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  L.stats = stats_;
  return L;
}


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
    if (!edges_[e].boundary) edges_from[edges_[e].ca].push_back(e);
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
  for (int t = 1; t < n_threads; ++t) solvers.push_back(std::make_unique<GeodesicSolver>(solver.copy_precomputation()));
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
        if (s <= snap) nxt = x;
        else if (s >= 1 - snap) nxt = y;
        else {
          split_h = h_xy;
          split_s = s;
        }
      } else {
        reached = true;
        if (lc <= kOnEdge) {  // q on edge x - y
          const double s = ly / (lx + ly);
          if (s <= snap) nxt = x;
          else if (s >= 1 - snap) nxt = y;
          else {
            split_h = h_xy;
            split_s = s;
          }
        } else if (ly <= kOnEdge) {  // on edge cur - x
          if (lx <= snap) break;
          if (lx >= 1 - snap) nxt = x;
          else {
            split_h = h_cx;
            split_s = lx;
          }
        } else if (lx <= kOnEdge) {  // on edge cur - y
          if (ly <= snap) break;
          if (ly >= 1 - snap) nxt = y;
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

}  // namespace

Result<PatchLayout> build_layout(const LayoutInput& input, const LayoutOptions& options) {
  LayoutBuilder builder(input, options);
  return builder.run();
}

}  // namespace pdemesh
