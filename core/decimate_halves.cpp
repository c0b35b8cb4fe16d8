// Split decimation of large inputs (DecimateOptions::split_min_faces). The collapse loop is bound
// by memory latency on one core; the second core can only help on a part of the mesh that no
// collapse elsewhere reads. So the faces are cut in two halves at the median along the longest
// bounding-box axis, and each half is decimated by its own Decimator on its own thread with its
// seam vertices (those with faces on both sides) pinned: never removed, never collapsed into, and
// keeping two faces on their side. Then every collapse of a half changes only faces of that half,
// its link and valence tests see complete rings (the vertices involved are not on the seam), and
// no edge between two seam vertices is ever created, so the two halves' results glue back into a
// manifold mesh of the same topology. That mesh (the halves' coarse faces and the seam band still
// at full resolution) is then decimated in one piece, with the caller's options, to the target.
// The result depends only on the input and the options, not on thread timing.
#include "core/decimate_internal.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numeric>
#include <utility>
#include <vector>

#include "core/normals.h"
#include "core/parallel.h"

namespace pdemesh::decimate_detail {
namespace {

// Each half stops at kHalfTargetScale times its share of the target, so the band and the
// coarse faces around it meet the final target together, in one weight order. Measured, base
// mean Q with the halves split at any size (whole -> split): scale 4: bunny_hr 200 faces 0.711 ->
// 0.637, bun_zipper 0.714 -> 0.659; 16: 0.732 and 0.701 (camelhead 0.603 -> 0.577 at every
// scale); the dragon's final pass then starts from 38k faces and takes 0.19 s of its 1.77 s.
constexpr std::size_t kHalfTargetScale = 16;

struct Half {
  TriangleMesh mesh;                 // the half's faces on its own vertex ids
  std::vector<VertexId> to_global;   // half vertex -> original vertex
  std::vector<std::uint8_t> pinned;  // per half vertex: on the seam
  std::unique_ptr<Decimator> dec;
  DecimateResult result;
  BigVector<Quadric> quadrics;  // per half vertex after its run (empty without quadrics)
  bool built = false;
};

// Cuts half p (faces with side p) out of `original` (see above). A seam vertex whose faces on one side form
// several fans (the cut passes it more than once) gets one half vertex per fan, so each half is
// manifold; all its copies are pinned.
void cut_half(const TriangleMesh& original, const std::vector<std::uint8_t>& side,
              const std::vector<std::uint8_t>& seam, int p, Half& h) {
  const std::size_t nv = original.positions.size();
  std::vector<VertexId> local_of(nv, kNone);
  struct Corner {
    VertexId x;       // seam vertex
    std::uint32_t f;  // original face
    std::uint32_t k;  // face index within the half
    std::uint32_t c;  // corner
  };
  std::vector<Corner> corners;
  std::vector<std::uint32_t> label;
  std::vector<VertexId> fan_vertex;
  auto add_vertex = [&](VertexId g, std::uint8_t on_seam) {
    h.to_global.push_back(g);
    h.pinned.push_back(on_seam);
    return static_cast<VertexId>(h.to_global.size() - 1);
  };
  for (std::uint32_t f = 0; f < original.faces.size(); ++f) {
    if (side[f] != p) continue;
    const std::uint32_t k = static_cast<std::uint32_t>(h.mesh.faces.size());
    Triangle t = original.faces[f];
    for (std::uint32_t c = 0; c < 3; ++c) {
      const VertexId g = t[c];
      if (seam[g]) {
        corners.push_back({g, f, k, c});
      } else {
        if (local_of[g] == kNone) local_of[g] = add_vertex(g, 0);
        t[c] = local_of[g];
      }
    }
    h.mesh.faces.push_back(t);
  }
  // The seam corners, grouped by vertex, then by fan: two faces around x are in one fan when
  // they share another vertex (in a manifold mesh, the edge to it).
  std::sort(corners.begin(), corners.end(),
            [](const Corner& l, const Corner& r) { return l.x < r.x || (l.x == r.x && l.k < r.k); });
  for (std::size_t i = 0; i < corners.size();) {
    std::size_t j = i;
    while (j < corners.size() && corners[j].x == corners[i].x) ++j;
    const std::size_t n = j - i;
    label.resize(n);
    std::iota(label.begin(), label.end(), 0u);
    auto root = [&](std::uint32_t e) {
      while (label[e] != e) e = label[e] = label[label[e]];
      return e;
    };
    const VertexId x = corners[i].x;
    for (std::uint32_t e1 = 0; e1 < n; ++e1) {
      const Triangle& t1 = original.faces[corners[i + e1].f];
      for (std::uint32_t e2 = e1 + 1; e2 < n; ++e2) {
        const Triangle& t2 = original.faces[corners[i + e2].f];
        bool share = false;
        for (VertexId y : t1) share = share || (y != x && (y == t2[0] || y == t2[1] || y == t2[2]));
        if (share) label[root(e2)] = root(e1);
      }
    }
    fan_vertex.assign(n, kNone);
    for (std::uint32_t e = 0; e < n; ++e) {
      const std::uint32_t r = root(e);
      if (fan_vertex[r] == kNone) fan_vertex[r] = add_vertex(x, 1);
      h.mesh.faces[corners[i + e].k][corners[i + e].c] = fan_vertex[r];
    }
    i = j;
  }
  h.mesh.positions.resize(h.to_global.size());
  for (std::size_t l = 0; l < h.to_global.size(); ++l)
    h.mesh.positions[l] = original.positions[h.to_global[l]];
}

struct UnionFind {
  std::vector<std::uint32_t> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  std::uint32_t find(std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[a] = b;
  }
};

}  // namespace

bool decimate_in_halves(const TriangleMesh& original, const DecimateOptions& options, int threads,
                        const std::vector<std::uint8_t>& corners, DecimateResult& result,
                        BigVector<Vec3>& normals) {
  const std::size_t nv = original.positions.size();
  const std::size_t nf = original.faces.size();
  if (nf < 2 || nf * 3 >= kNone / 2) return false;
  std::vector<std::uint8_t> used(nv, 0);
  for (const Triangle& t : original.faces) {
    for (VertexId x : t) {
      if (x >= nv) return false;
      used[x] = 1;
    }
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return false;
  }
  Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::infinity()};
  Vec3 hi = lo * -1.0;
  for (VertexId x = 0; x < nv; ++x) {
    if (!used[x]) continue;
    const Vec3& q = original.positions[x];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z)) return false;
    lo = Vec3{std::min(lo.x, q.x), std::min(lo.y, q.y), std::min(lo.z, q.z)};
    hi = Vec3{std::max(hi.x, q.x), std::max(hi.y, q.y), std::max(hi.z, q.z)};
  }
  const Vec3 extent = hi - lo;
  const int axis = extent.x >= extent.y && extent.x >= extent.z ? 0 : (extent.y >= extent.z ? 1 : 2);
  auto coordinate = [axis](const Vec3& q) { return axis == 0 ? q.x : (axis == 1 ? q.y : q.z); };
  // Faces ordered by centroid (ties by index, so the halves are equal in size on flat inputs).
  std::vector<std::pair<double, std::uint32_t>> order(nf);
  for (std::uint32_t f = 0; f < nf; ++f) {
    const Triangle& t = original.faces[f];
    order[f] = {coordinate(original.positions[t[0]]) + coordinate(original.positions[t[1]]) +
                    coordinate(original.positions[t[2]]),
                f};
  }
  std::nth_element(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(nf / 2), order.end());
  std::vector<std::uint8_t> side(nf, 0);
  for (std::size_t i = nf / 2; i < nf; ++i) side[order[i].second] = 1;
  std::vector<std::uint8_t> sides(nv, 0), seam(nv, 0);
  for (std::uint32_t f = 0; f < nf; ++f) {
    for (VertexId x : original.faces[f]) sides[x] |= static_cast<std::uint8_t>(1u << side[f]);
  }
  std::size_t seam_vertices = 0;
  for (VertexId x = 0; x < nv; ++x) {
    seam[x] = sides[x] == 3;
    seam_vertices += seam[x];
  }
  std::array<Half, 2> halves;

  // The original vertex normals (the same sums, in the same order, as Decimator::build's).
  {
    const std::vector<Vec3> n = compute_vertex_normals(original);
    normals.assign(n.begin(), n.end());
  }

  DecimateOptions half_options = options;
  half_options.relax_bounds_when_stuck = false;  // the seam's pass relaxes, with everything in view
  half_options.flip_between_levels = false;      // a flip could join two seam vertices
  parallel_for(2, threads, [&](std::size_t p) {
    Half& h = halves[p];
    cut_half(original, side, seam, static_cast<int>(p), h);
    h.dec = std::make_unique<Decimator>(h.mesh, half_options);
    h.built = h.dec->build().ok();
  });
  if (!halves[0].built || !halves[1].built) return false;

  // Components: each keeps its share of the target in the final pass.
  UnionFind components(nv);
  for (const Triangle& t : original.faces) {
    components.unite(t[0], t[1]);
    components.unite(t[0], t[2]);
  }
  std::vector<std::size_t> component_faces(nv, 0);
  for (const Triangle& t : original.faces) ++component_faces[components.find(t[0])];
  std::size_t component_count = 0, used_vertices = 0;
  for (VertexId x = 0; x < nv; ++x) {
    if (!used[x]) continue;
    ++used_vertices;
    component_count += components.find(x) == x;
  }
  // The genus (only for the default target), from Euler's formula: E = (3F + B) / 2 with B the
  // boundary half-edges (those without a twin in either half, nor across the seam).
  auto genus = [&] {
    std::vector<std::uint64_t> twinless;
    for (const Half& h : halves) h.dec->twinless_half_edges(h.to_global, twinless);
    std::sort(twinless.begin(), twinless.end());
    UnionFind loops(nv);
    std::vector<std::uint8_t> on_boundary(nv, 0);
    std::size_t boundary_half_edges = 0;
    for (const std::uint64_t e : twinless) {
      const VertexId a = static_cast<VertexId>(e >> 32), b = static_cast<VertexId>(e & 0xffffffffu);
      if (std::binary_search(twinless.begin(), twinless.end(), (std::uint64_t(b) << 32) | a)) continue;
      ++boundary_half_edges;
      loops.unite(a, b);
      on_boundary[a] = on_boundary[b] = 1;
    }
    std::size_t loop_count = 0;
    for (VertexId x = 0; x < nv; ++x) loop_count += on_boundary[x] && loops.find(x) == x;
    const long edges = static_cast<long>((3 * nf + boundary_half_edges) / 2);
    const long chi = static_cast<long>(used_vertices) - edges + static_cast<long>(nf);
    return static_cast<int>((2 * static_cast<long>(component_count) - chi - static_cast<long>(loop_count)) /
                            2);
  };
  std::size_t target = options.target_faces;
  if (target == 0)
    target = std::max<std::size_t>(nf / 300, 100 + 50 * static_cast<std::size_t>(std::max(0, genus())));
  target = std::min(target, nf);

  parallel_for(2, threads, [&](std::size_t p) {
    Half& h = halves[p];
    h.dec->pin(h.pinned);
    if (!corners.empty()) {
      std::vector<std::uint8_t> kept(h.to_global.size());
      for (std::size_t l = 0; l < kept.size(); ++l) kept[l] = corners[h.to_global[l]];
      h.dec->keep(std::move(kept));
    }
    h.dec->use_original_normals(normals, h.to_global);
    h.dec->share_targets(nf, kHalfTargetScale, {});
    h.dec->run(target, h.result);
    h.dec->assemble(h.result);
    h.quadrics = h.dec->quadrics();
    h.dec.reset();  // its arrays are not needed any more: the seam's Decimator comes next
  });

  // Glue the halves' results (their base vertices are original vertices; seam vertices are in
  // both) and decimate that mesh to the target.
  std::vector<VertexId> merged_of(nv, kNone), merged_to_global;
  TriangleMesh merged;
  for (const Half& h : halves) {
    for (const Triangle& t : h.result.base_mesh.faces) {
      Triangle m;
      for (int c = 0; c < 3; ++c) {
        const VertexId g = h.to_global[h.result.base_to_original[t[c]]];
        if (merged_of[g] == kNone) {
          merged_of[g] = static_cast<VertexId>(merged_to_global.size());
          merged_to_global.push_back(g);
        }
        m[c] = merged_of[g];
      }
      merged.faces.push_back(m);
    }
  }
  merged.positions.resize(merged_to_global.size());
  for (std::size_t m = 0; m < merged_to_global.size(); ++m)
    merged.positions[m] = original.positions[merged_to_global[m]];
  DecimateResult seam_result;
  seam_result.quality_floor_used = options.min_quality;
  seam_result.normal_bound_used_deg = options.max_normal_change_deg;
  seam_result.original_normal_bound_used_deg = options.max_original_normal_deviation_deg;
  {
    Decimator dec(merged, options);
    if (!dec.build().ok()) return false;  // cannot happen for a cleaned input (see above)
    dec.use_original_normals(normals, merged_to_global);
    if (options.quadric_weight > 0) {
      // Each glued vertex stands for what it absorbed in its half; a seam vertex's copies (one
      // per half and fan, each with its side's faces) add up to all its faces.
      BigVector<Quadric> q(merged_to_global.size());
      for (const Half& h : halves) {
        for (std::size_t l = 0; l < h.quadrics.size(); ++l) {
          if (h.result.original_to_base[l] == kNone) continue;
          const VertexId m = merged_of[h.to_global[l]];
          if (m != kNone) q[m] += h.quadrics[l];
        }
      }
      dec.use_quadrics(std::move(q));
    }
    if (!corners.empty()) {
      std::vector<std::uint8_t> kept(merged_to_global.size());
      for (std::size_t m = 0; m < kept.size(); ++m) kept[m] = corners[merged_to_global[m]];
      dec.keep(std::move(kept));
    }
    std::vector<std::size_t> faces_of_vertex(merged_to_global.size());
    for (std::size_t m = 0; m < merged_to_global.size(); ++m)
      faces_of_vertex[m] = component_faces[components.find(merged_to_global[m])];
    dec.share_targets(nf, 1, std::move(faces_of_vertex));
    dec.run(target, seam_result);
    dec.assemble(seam_result);
  }

  // Back to original vertex ids: a vertex removed in a half points to its half's parent, one
  // removed in the seam's pass to that pass's parent, so every chain still ends at a base vertex.
  result = DecimateResult{};
  result.base_mesh = std::move(seam_result.base_mesh);
  result.base_to_original.resize(seam_result.base_to_original.size());
  result.original_to_base.assign(nv, kNone);
  for (std::size_t b = 0; b < result.base_to_original.size(); ++b) {
    const VertexId g = merged_to_global[seam_result.base_to_original[b]];
    result.base_to_original[b] = g;
    result.original_to_base[g] = static_cast<VertexId>(b);
  }
  result.collapsed_into.assign(nv, kNone);
  for (const Half& h : halves) {
    for (std::size_t l = 0; l < h.to_global.size(); ++l) {
      if (h.result.collapsed_into[l] != kNone)
        result.collapsed_into[h.to_global[l]] = h.to_global[h.result.collapsed_into[l]];
    }
  }
  for (std::size_t m = 0; m < merged_to_global.size(); ++m) {
    if (seam_result.collapsed_into[m] != kNone)
      result.collapsed_into[merged_to_global[m]] = merged_to_global[seam_result.collapsed_into[m]];
  }
  find_forest_roots(used, result);

  auto add_refusals = [&](const DecimateResult::Refusals& r) {
    result.refusals.link += r.link;
    result.refusals.quality += r.quality;
    result.refusals.normal += r.normal;
    result.refusals.boundary += r.boundary;
    result.refusals.feature += r.feature;
    result.refusals.valence += r.valence;
    result.refusals.topology_minimum += r.topology_minimum;
  };
  for (const Half& h : halves) {
    result.collapses += h.result.collapses;
    result.freezing_levels = std::max(result.freezing_levels, h.result.freezing_levels);
    if (result.collapses_per_level.size() < h.result.collapses_per_level.size())
      result.collapses_per_level.resize(h.result.collapses_per_level.size(), 0);
    for (std::size_t k = 0; k < h.result.collapses_per_level.size(); ++k)
      result.collapses_per_level[k] += h.result.collapses_per_level[k];
    add_refusals(h.result.refusals);
  }
  add_refusals(seam_result.refusals);
  result.collapses += seam_result.collapses;
  result.freezing_levels += seam_result.freezing_levels;
  result.collapses_per_level.insert(result.collapses_per_level.end(), seam_result.collapses_per_level.begin(),
                                    seam_result.collapses_per_level.end());
  result.stop_reason = seam_result.stop_reason;
  result.level_flips = seam_result.level_flips;
  result.quality_floor_used = seam_result.quality_floor_used;
  result.normal_bound_used_deg = seam_result.normal_bound_used_deg;
  result.original_normal_bound_used_deg = seam_result.original_normal_bound_used_deg;
  result.relaxed_collapses = seam_result.relaxed_collapses;
  result.components = seam_result.components;
  result.target_faces = target;
  result.halves = 2;
  result.seam_vertices = seam_vertices;
  result.seam_pass_faces = merged.faces.size();
  return true;
}

}  // namespace pdemesh::decimate_detail
