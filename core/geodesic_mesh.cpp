// The exact geodesics' mesh precomputation (core/geodesic.h): edges with their faces and opposite
// vertices (also laid out in each edge's frame), vertex-face and vertex-edge lists, the flags that
// make a vertex a pseudo-source (saddle, boundary, next to a degenerate face) and the ordered fans
// in which pseudo-sources limit their emission to the shadow. Built once per solver (or copied);
// queries only read it.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "core/geodesic_internal.h"

namespace pdemesh::geodesic {

// An interior vertex is a saddle (a pseudo-source) when its angle sum exceeds 2 pi by more than
// this. It must stay below kConeSlack: behind a vertex with a smaller excess the two fronts that
// pass on either side leave an uncovered wedge of at most that angle, which the slack covers.
constexpr double kSaddleExcess = 1e-11;
// Edges shorter than this fraction of the mean edge length carry no windows: their two vertices are
// joined directly, as the vertices of a degenerate face (kDegenerateArea) are.
constexpr double kTinyEdge = 1e-12;

Solver::Solver(const TriangleMesh& mesh) { build(mesh); }

// The mesh precomputation of `o`, copied (a copy is an order of magnitude faster than build()).
Solver::Solver(const Solver& o)
    : pos(o.pos),
      faces(o.faces),
      face_ok(o.face_ok),
      edges(o.edges),
      face_edges(o.face_edges),
      opp2(o.opp2),
      vf_offset(o.vf_offset),
      vf_faces(o.vf_faces),
      ve_offset(o.ve_offset),
      ve_edges(o.ve_edges),
      vflags(o.vflags),
      fan_offset(o.fan_offset),
      fan(o.fan),
      fan_closed(o.fan_closed),
      tiny_edge(o.tiny_edge),
      retry_step(o.retry_step),
      boundary_edges(o.boundary_edges),
      saddles(o.saddles),
      pseudo_count(o.pseudo_count),
      status(o.status) {}

void Solver::build(const TriangleMesh& mesh) {
  pos.assign(mesh.positions.begin(), mesh.positions.end());
  faces.assign(mesh.faces.begin(), mesh.faces.end());
  const std::size_t nv = pos.size(), nf = faces.size();
  for (const Vec3& p : pos) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      status = make_error(ErrorKind::invalid_input, "geodesic_non_finite_position",
                          "a vertex position is not a finite number");
      return;
    }
  }
  face_ok.assign(nf, 1);
  for (std::size_t f = 0; f < nf; ++f) {
    const Triangle& t = faces[f];
    if (t[0] >= nv || t[1] >= nv || t[2] >= nv) {
      status = make_error(ErrorKind::invalid_input, "geodesic_index_out_of_range",
                          "a face refers to a vertex that does not exist");
      return;
    }
    if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0]) face_ok[f] = 0;
  }
  // Half-edges sorted by their undirected key give the edges and their faces.
  struct HalfEdge {
    std::uint64_t key;
    FaceId face;
    std::uint8_t corner;
  };
  BigVector<HalfEdge> he;
  he.reserve(3 * nf);
  for (std::size_t f = 0; f < nf; ++f) {
    if (!face_ok[f]) continue;
    for (std::uint8_t i = 0; i < 3; ++i) {
      const VertexId a = faces[f][i], b = faces[f][(i + 1) % 3];
      const std::uint64_t key = (std::uint64_t{std::min(a, b)} << 32) | std::max(a, b);
      he.push_back({key, static_cast<FaceId>(f), i});
    }
  }
  // Sorted by (key, face): bucketed by the smaller vertex (a counting sort), then each bucket
  // (a vertex's few edges) by (larger vertex, face); the same order as one comparison sort of
  // the whole list, which was a tenth of the precomputation.
  {
    std::vector<std::uint32_t> start(nv + 1, 0);
    for (const HalfEdge& h : he) ++start[(h.key >> 32) + 1];
    for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
    BigVector<HalfEdge> sorted(he.size());
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (const HalfEdge& h : he) sorted[fill[h.key >> 32]++] = h;
    auto before = [](const HalfEdge& x, const HalfEdge& y) {
      return x.key != y.key ? x.key < y.key : x.face < y.face;
    };
    for (std::size_t v = 0; v < nv; ++v) {
      HalfEdge* b = sorted.data() + start[v];
      const std::size_t n = start[v + 1] - start[v];
      for (std::size_t i = 1; i < n; ++i)
        for (std::size_t j = i; j > 0 && before(b[j], b[j - 1]); --j) std::swap(b[j], b[j - 1]);
    }
    he = std::move(sorted);
  }
  face_edges.assign(nf, {kInvalidId, kInvalidId, kInvalidId});
  edges.reserve(he.size() / 2 + 16);
  double length_sum = 0;
  for (std::size_t i = 0; i < he.size();) {
    std::size_t j = i;
    while (j < he.size() && he[j].key == he[i].key) ++j;
    if (j - i > 2) {
      status = make_error(ErrorKind::invalid_input, "geodesic_non_manifold_edge",
                          "an edge has more than two faces; clean the mesh first");
      return;
    }
    Edge e;
    e.v = {static_cast<VertexId>(he[i].key >> 32), static_cast<VertexId>(he[i].key & 0xFFFFFFFFu)};
    for (std::size_t k = i; k < j; ++k) {
      const FaceId f = he[k].face;
      e.f[k - i] = f;
      e.opp[k - i] = faces[f][(he[k].corner + 2) % 3];
      face_edges[f][he[k].corner] = static_cast<std::uint32_t>(edges.size());
    }
    e.length = distance(pos[e.v[0]], pos[e.v[1]]);
    length_sum += e.length;
    if (j - i == 1) ++boundary_edges;
    edges.push_back(e);
    i = j;
  }
  opp2.assign(edges.size(), {});
  for (std::size_t i = 0; i < edges.size(); ++i) {
    const Edge& e = edges[i];
    if (!(e.length > 0)) continue;
    const Vec3 a3 = pos[e.v[0]];
    const Vec3 u = (pos[e.v[1]] - a3) / e.length;
    for (int k = 0; k < 2; ++k) {
      if (e.opp[k] == kInvalidId) continue;
      const Vec3 ac = pos[e.opp[k]] - a3;
      opp2[i][k] = {dot(ac, u), norm(cross(u, ac))};
    }
  }
  tiny_edge = edges.empty() ? 0.0 : kTinyEdge * length_sum / static_cast<double>(edges.size());
  retry_step = edges.empty() ? 0.0 : length_sum / static_cast<double>(edges.size());

  vf_offset.assign(nv + 1, 0);
  for (std::size_t f = 0; f < nf; ++f)
    if (face_ok[f])
      for (VertexId v : faces[f]) ++vf_offset[v + 1];
  for (std::size_t v = 0; v < nv; ++v) vf_offset[v + 1] += vf_offset[v];
  vf_faces.resize(vf_offset[nv]);
  {
    std::vector<std::uint32_t> fill(vf_offset.begin(), vf_offset.end() - 1);
    for (std::size_t f = 0; f < nf; ++f)
      if (face_ok[f])
        for (VertexId v : faces[f]) vf_faces[fill[v]++] = static_cast<std::uint32_t>(f);
  }

  ve_offset.assign(nv + 1, 0);
  for (const Edge& e : edges) ++ve_offset[e.v[0] + 1], ++ve_offset[e.v[1] + 1];
  for (std::size_t v = 0; v < nv; ++v) ve_offset[v + 1] += ve_offset[v];
  ve_edges.resize(ve_offset[nv]);
  {
    std::vector<std::uint32_t> fill(ve_offset.begin(), ve_offset.end() - 1);
    for (std::size_t i = 0; i < edges.size(); ++i)
      for (int k = 0; k < 2; ++k)
        ve_edges[fill[edges[i].v[k]]++] = {edges[i].length, edges[i].v[1 - k], static_cast<std::uint32_t>(i)};
  }

  vflags.assign(nv, 0);
  for (const Edge& e : edges)
    if (e.f[1] == kInvalidId) vflags[e.v[0]] |= kBoundary, vflags[e.v[1]] |= kBoundary;
  std::vector<double> angle_sum(nv, 0.0);
  // Corner angles of the non-degenerate faces (the only ones in fans), for build_fans.
  corner_angles.assign(nf, {0.0, 0.0, 0.0});
  for (std::size_t f = 0; f < nf; ++f) {
    if (!face_ok[f]) continue;
    const Triangle& t = faces[f];
    double max_len = 0;
    for (int i = 0; i < 3; ++i) max_len = std::max(max_len, distance(pos[t[i]], pos[t[(i + 1) % 3]]));
    const double twice_area = norm(cross(pos[t[1]] - pos[t[0]], pos[t[2]] - pos[t[0]]));
    if (!(max_len > 0) || twice_area <= kDegenerateArea * max_len * max_len) {
      for (VertexId v : t) vflags[v] |= kDegenerate;
      continue;
    }
    for (int i = 0; i < 3; ++i) {
      const Vec3 a = pos[t[(i + 1) % 3]] - pos[t[i]], b = pos[t[(i + 2) % 3]] - pos[t[i]];
      corner_angles[f][i] = std::atan2(norm(cross(a, b)), dot(a, b));
      angle_sum[t[i]] += corner_angles[f][i];
    }
  }
  for (std::size_t v = 0; v < nv; ++v) {
    if (!(vflags[v] & kBoundary) && angle_sum[v] > 2 * kPi + kSaddleExcess) {
      vflags[v] |= kSaddle;
      ++saddles;
    }
    if (vflags[v] != 0) ++pseudo_count;
  }
  build_fans();
  corner_angles.clear();
  corner_angles.shrink_to_fit();
  status = Status::success();
}

VertexId Solver::third_vertex(const Triangle& t, VertexId a, VertexId b) {
  for (VertexId x : t)
    if (x != a && x != b) return x;
  return kInvalidId;
}

FaceId Solver::face_across(FaceId g, VertexId a, VertexId b) const {
  for (int k = 0; k < 3; ++k) {
    const Edge& e = edges[face_edges[g][k]];
    if ((e.v[0] == a && e.v[1] == b) || (e.v[0] == b && e.v[1] == a)) return e.f[0] == g ? e.f[1] : e.f[0];
  }
  return kInvalidId;
}

void Solver::build_fans() {
  const std::size_t nv = pos.size();
  fan_offset.assign(nv + 1, 0);
  fan_closed.assign(nv, 0);
  fan.clear();
  std::vector<FanEntry> strip;
  for (std::size_t vi = 0; vi < nv; ++vi) {
    fan_offset[vi] = static_cast<std::uint32_t>(fan.size());
    const VertexId v = static_cast<VertexId>(vi);
    if (!(vflags[v] & (kSaddle | kBoundary)) || (vflags[v] & kDegenerate)) continue;
    const std::uint32_t count = vf_offset[v + 1] - vf_offset[v];
    if (count == 0) continue;
    // Start at a boundary edge when there is one, so an open fan is walked end to end (only a
    // boundary vertex has one).
    FaceId start = vf_faces[vf_offset[v]];
    VertexId first = kInvalidId;
    for (std::uint32_t i = vf_offset[v];
         i < vf_offset[v + 1] && first == kInvalidId && (vflags[v] & kBoundary); ++i) {
      const FaceId g = vf_faces[i];
      for (VertexId x : faces[g])
        if (x != v && face_across(g, v, x) == kInvalidId) start = g, first = x;
    }
    bool closed = first == kInvalidId;
    if (closed) first = faces[start][0] != v ? faces[start][0] : faces[start][1];
    strip.clear();
    FaceId g = start;
    VertexId x = first;
    double theta = 0;
    while (g != kInvalidId && strip.size() <= count) {
      const VertexId y = third_vertex(faces[g], v, x);
      const Triangle& tg = faces[g];
      const double a = corner_angles[g][tg[0] == v ? 0 : tg[1] == v ? 1 : 2];
      const double l2 = distance(pos[v], pos[y]);
      strip.push_back({g, x, y, theta, a, distance(pos[v], pos[x]), {l2 * std::cos(a), l2 * std::sin(a)}});
      theta += a;
      const FaceId next = face_across(g, v, y);
      if (next == start) break;
      g = next;
      x = y;
    }
    if (strip.size() != count) continue;  // not a single strip: emit everywhere
    fan_closed[v] = closed;
    fan.insert(fan.end(), strip.begin(), strip.end());
  }
  fan_offset[nv] = static_cast<std::uint32_t>(fan.size());
}

std::uint32_t Solver::find_edge(VertexId a, VertexId b) const {
  for (std::uint32_t i = vf_offset[a]; i < vf_offset[a + 1]; ++i) {
    const FaceId f = vf_faces[i];
    for (int k = 0; k < 3; ++k) {
      const Edge& e = edges[face_edges[f][k]];
      if ((e.v[0] == a && e.v[1] == b) || (e.v[0] == b && e.v[1] == a)) return face_edges[f][k];
    }
  }
  return kInvalidId;
}

}  // namespace pdemesh::geodesic
