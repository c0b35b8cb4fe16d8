// Topology of the progressively cut surface (layout_internal.h): the components of the whole cut,
// for the final extraction, and the comparison of the cut original with the cut base after a path
// whose outcome is not forced (LayoutBuilder::topology_ok).
#include "core/layout_internal.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

namespace pdemesh::layout_detail {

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
        c.corners.push_back((std::uint64_t{bid} << 32) |
                            static_cast<std::uint32_t>(m.spoke_label(sp[i]) + 1));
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

namespace {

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
        c.corners.push_back((std::uint64_t{bid} << 32) |
                            static_cast<std::uint32_t>(m.spoke_label(sp[i]) + 1));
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

}  // namespace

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
  if (base_vertices_[base_.src(h_base)] != verts[0])
    h_base = base_.opp[h_base];  // same direction as the path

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

}  // namespace pdemesh::layout_detail
