// Sharp features (core/features.h). Detection is local (a dihedral angle per edge, a turn per
// curve vertex); what makes the features constraints is in the decimation (kept corners, removals
// only along curves) and the layout (the chains as fixed patch boundaries).
#include "core/features.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <unordered_set>

namespace pdemesh {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::uint64_t edge_key(VertexId a, VertexId b) {
  return (std::uint64_t{std::min(a, b)} << 32) | std::max(a, b);
}

}  // namespace

bool FeatureGraph::is_feature_edge(VertexId a, VertexId b) const {
  if (a >= neighbours.size()) return false;
  return std::find(neighbours[a].begin(), neighbours[a].end(), b) != neighbours[a].end();
}

FeatureGraph detect_features(const TriangleMesh& mesh, double angle_deg) {
  FeatureGraph g;
  const std::size_t nv = mesh.positions.size();
  if (!(angle_deg > 0) || nv == 0) return g;
  for (const Triangle& t : mesh.faces) {
    if (t[0] >= nv || t[1] >= nv || t[2] >= nv) return g;
  }
  const auto& P = mesh.positions;
  std::unordered_map<std::uint64_t, std::uint32_t> directed;  // a -> b to its face
  directed.reserve(mesh.faces.size() * 3);
  for (std::uint32_t f = 0; f < mesh.faces.size(); ++f) {
    const Triangle& t = mesh.faces[f];
    for (int i = 0; i < 3; ++i) directed[(std::uint64_t{t[i]} << 32) | t[(i + 1) % 3]] = f;
  }
  auto unit_normal = [&](std::uint32_t f) {
    const Triangle& t = mesh.faces[f];
    return normalized(triangle_normal_unnormalized(P[t[0]], P[t[1]], P[t[2]]));
  };
  const double cos_angle = std::cos(angle_deg * kPi / 180.0);
  std::vector<std::pair<VertexId, VertexId>> creases, boundary;
  for (std::uint32_t f = 0; f < mesh.faces.size(); ++f) {
    const Triangle& t = mesh.faces[f];
    for (int i = 0; i < 3; ++i) {
      const VertexId a = t[i], b = t[(i + 1) % 3];
      const auto twin = directed.find((std::uint64_t{b} << 32) | a);
      if (twin == directed.end()) {
        boundary.push_back({a, b});
        continue;
      }
      if (a > b) continue;  // each interior edge once
      const Vec3 n1 = unit_normal(f), n2 = unit_normal(twin->second);
      // A zero-area face has no normal to measure a crease with.
      if (squared_norm(n1) == 0 || squared_norm(n2) == 0 || dot(n1, n2) >= cos_angle) continue;
      creases.push_back({a, b});
    }
  }
  if (creases.empty()) return g;
  // Scans have sharp edges everywhere at any angle (bunny_hr: 446 at 40 degrees, 33 at 70), in
  // short wiggly runs; a modelled crease is long and turns rarely. So creases are kept per
  // connected network: at least kFeatureMinLength of the bounding-box diagonal long, with at most
  // kFeatureMaxCornerDensity corners (vertices with != 2 feature edges or a sharp turn) per
  // diagonal of length (docs/decisions/features.md: fandisk 900 % and 2.8; the scans' longest
  // 22-59 % with 12-45).
  Vec3 lo = P[mesh.faces[0][0]], hi = lo;
  for (const Triangle& t : mesh.faces) {
    for (VertexId x : t) {
      lo = {std::min(lo.x, P[x].x), std::min(lo.y, P[x].y), std::min(lo.z, P[x].z)};
      hi = {std::max(hi.x, P[x].x), std::max(hi.y, P[x].y), std::max(hi.z, P[x].z)};
    }
  }
  const double diagonal = distance(lo, hi);
  std::vector<std::uint32_t> degree(nv, 0);
  std::vector<std::uint8_t> boundary_at(nv, 0);
  for (const auto& [a, b] : boundary) {
    ++degree[a];
    ++degree[b];
    boundary_at[a] = boundary_at[b] = 1;
  }
  std::vector<std::vector<VertexId>> crease_nb(nv);
  for (const auto& [a, b] : creases) {
    ++degree[a];
    ++degree[b];
    crease_nb[a].push_back(b);
    crease_nb[b].push_back(a);
  }
  const double cos_turn = std::cos(kFeatureTurnDeg * kPi / 180.0);
  auto sharp_turn = [&](VertexId v) {
    const std::vector<VertexId>& n = crease_nb[v];
    if (boundary_at[v] || n.size() != 2) return false;
    return dot(normalized(P[v] - P[n[0]]), normalized(P[n[1]] - P[v])) < cos_turn;
  };
  std::vector<VertexId> parent(nv);
  for (VertexId v = 0; v < nv; ++v) parent[v] = v;
  auto find = [&](VertexId x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const auto& [a, b] : creases) parent[find(a)] = find(b);
  std::unordered_map<VertexId, std::pair<double, std::size_t>> network;  // root -> length, corners
  for (const auto& [a, b] : creases) network[find(a)].first += distance(P[a], P[b]);
  for (VertexId v = 0; v < nv; ++v) {
    if (!crease_nb[v].empty() && (degree[v] != 2 || sharp_turn(v))) ++network[find(v)].second;
  }
  std::vector<std::pair<VertexId, VertexId>> kept;
  for (const auto& e : creases) {
    const auto& [length, corners] = network[find(e.first)];
    if (length >= kFeatureMinLength * diagonal &&
        static_cast<double>(corners) <= kFeatureMaxCornerDensity * length / diagonal) {
      kept.push_back(e);
    }
  }
  if (kept.empty()) return g;
  g.neighbours.assign(nv, {});
  std::vector<std::uint8_t> crease_at(nv, 0);
  std::unordered_set<std::uint64_t> crease;
  for (const auto& [a, b] : boundary) {
    g.neighbours[a].push_back(b);
    g.neighbours[b].push_back(a);
  }
  g.boundary_edges = boundary.size();
  for (const auto& [a, b] : kept) {
    g.neighbours[a].push_back(b);
    g.neighbours[b].push_back(a);
    crease_at[a] = crease_at[b] = 1;
    crease.insert(edge_key(a, b));
  }
  g.crease_edges = kept.size();
  g.corner.assign(nv, 0);
  g.on_crease = crease_at;
  for (VertexId v = 0; v < nv; ++v) {
    const std::vector<VertexId>& n = g.neighbours[v];
    if (n.empty()) continue;
    if (n.size() != 2) {
      g.corner[v] = 1;
      continue;
    }
    if (boundary_at[v]) continue;  // the boundary's own corners: DecimateOptions::boundary_feature_deg
    const Vec3 in = normalized(P[v] - P[n[0]]), out = normalized(P[n[1]] - P[v]);
    if (dot(in, out) < cos_turn) g.corner[v] = 1;
  }
  // Curves that return to where they started (closed loops, or a chain from a corner back to it)
  // get two more corners at a third and two thirds of their length: a base edge cannot be a loop.
  std::unordered_set<std::uint64_t> walked;
  std::vector<VertexId> chain;
  auto walk = [&](VertexId start, VertexId first) {
    chain.assign({start});
    VertexId prev = start, x = first;
    for (;;) {
      walked.insert(edge_key(prev, x));
      chain.push_back(x);
      if (g.corner[x] || x == start) break;
      const std::vector<VertexId>& n = g.neighbours[x];
      const VertexId next = n[0] == prev ? n[1] : n[0];
      prev = x;
      x = next;
    }
  };
  auto split_in_three = [&]() {
    std::vector<double> arc(chain.size(), 0.0);
    for (std::size_t i = 1; i < chain.size(); ++i)
      arc[i] = arc[i - 1] + distance(P[chain[i - 1]], P[chain[i]]);
    const double length = arc.back();
    std::size_t last = 0;
    for (double share : {1.0 / 3.0, 2.0 / 3.0}) {
      std::size_t i =
          static_cast<std::size_t>(std::lower_bound(arc.begin(), arc.end(), share * length) - arc.begin());
      if (last + 2 >= chain.size()) break;  // no inner vertex left after the last one marked
      i = std::clamp<std::size_t>(i, last + 1, chain.size() - 2);
      g.corner[chain[i]] = 1;
      last = i;
    }
  };
  auto is_crease = [&](VertexId a, VertexId b) { return crease.count(edge_key(a, b)) > 0; };
  for (VertexId c = 0; c < nv; ++c) {
    if (!g.corner[c]) continue;
    for (VertexId w : std::vector<VertexId>(g.neighbours[c])) {
      if (!is_crease(c, w) || walked.count(edge_key(c, w))) continue;
      walk(c, w);
      if (chain.back() == c && chain.size() >= 4) split_in_three();
    }
  }
  for (VertexId c = 0; c < nv; ++c) {
    if (!crease_at[c] || g.corner[c]) continue;
    const std::vector<VertexId>& n = g.neighbours[c];
    if (walked.count(edge_key(c, n[0]))) continue;
    walk(c, n[0]);  // a closed loop without corners: c is on it, and becomes one
    g.corner[c] = 1;
    if (chain.size() >= 4) split_in_three();
  }
  // Count the curves between the final corners, and the corners on creases.
  walked.clear();
  for (VertexId c = 0; c < nv; ++c) {
    if (!g.corner[c] || !crease_at[c]) continue;
    ++g.corners;
    for (VertexId w : std::vector<VertexId>(g.neighbours[c])) {
      if (!is_crease(c, w) || walked.count(edge_key(c, w))) continue;
      walk(c, w);
      ++g.curves;
    }
  }
  return g;
}

std::vector<std::vector<VertexId>> feature_chains(const TriangleMesh& mesh, const FeatureGraph& features,
                                                  const std::vector<std::uint8_t>& is_base,
                                                  const std::vector<std::uint64_t>& base_feature_edges) {
  std::vector<std::vector<VertexId>> chains;
  const std::size_t nv = mesh.positions.size();
  if (features.empty() || features.neighbours.size() != nv || is_base.size() != nv) return chains;
  // Boundary edges are feature edges too; a crease chain never uses one (a vertex with a boundary
  // edge has two of them, so two feature edges make it a boundary vertex, more a corner).
  std::unordered_set<std::uint64_t> boundary;
  {
    std::unordered_set<std::uint64_t> directed;
    directed.reserve(mesh.faces.size() * 3);
    for (const Triangle& t : mesh.faces)
      for (int i = 0; i < 3; ++i) directed.insert((std::uint64_t{t[i]} << 32) | t[(i + 1) % 3]);
    for (const Triangle& t : mesh.faces) {
      for (int i = 0; i < 3; ++i) {
        const VertexId a = t[i], b = t[(i + 1) % 3];
        if (!directed.count((std::uint64_t{b} << 32) | a)) boundary.insert(edge_key(a, b));
      }
    }
  }
  std::vector<VertexId> chain;
  for (std::uint64_t key : base_feature_edges) {
    const VertexId a = static_cast<VertexId>(key >> 32), b = static_cast<VertexId>(key & 0xffffffffu);
    if (a >= nv || b >= nv) continue;
    bool found = false;
    for (VertexId first : features.neighbours[a]) {
      if (boundary.count(edge_key(a, first))) continue;
      chain.assign({a});
      VertexId prev = a, x = first;
      while (chain.size() <= nv) {
        chain.push_back(x);
        if (is_base[x] || features.neighbours[x].size() != 2) break;
        const std::vector<VertexId>& n = features.neighbours[x];
        const VertexId next = n[0] == prev ? n[1] : n[0];
        prev = x;
        x = next;
      }
      if (chain.back() == b && chain.size() >= 2) {
        found = true;
        break;
      }
    }
    if (found) chains.push_back(chain);
  }
  return chains;
}

}  // namespace pdemesh
