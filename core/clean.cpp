// Mesh cleaning (PIPELINE.md §0). Everything here is linear or n log n: the 871k-face dragon must be
// read and cleaned in well under a second, so adjacency is built by sorting half-edge keys rather
// than with hash maps of edges, and fans are found with one union-find over face corners.
#include "core/clean.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <unordered_map>
#include <vector>

#include "core/topology_internal.h"

namespace pdemesh {
namespace {

// SOURCES.md's zero-area definition: area below (1e-9 * bbox diagonal)^2 / 2. Relative to the
// model's size so the threshold does not depend on units.
constexpr double kZeroAreaRelative = 1e-9;
// Repair rounds: one round splits everything in practice; further rounds only remove the faces
// that a pathological configuration (a fan touching the same edge twice) leaves non-manifold.
constexpr int kMaxRepairRounds = 4;

using topology_detail::compute_bbox;
using topology_detail::corner_of;
using topology_detail::DisjointSets;
using topology_detail::HalfEdge;
using topology_detail::has_repeated_index;
using topology_detail::sorted_half_edges;

// Keeps the faces not marked in `drop` and the vertices they use (in their old order).
TriangleMesh compact(const TriangleMesh& mesh, const std::vector<char>& drop) {
  TriangleMesh out;
  std::vector<VertexId> new_id(mesh.positions.size(), kInvalidId);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    if (drop[f]) continue;
    for (VertexId v : mesh.faces[f]) new_id[v] = 0;
  }
  VertexId next = 0;
  for (std::size_t v = 0; v < new_id.size(); ++v) {
    if (new_id[v] == kInvalidId) continue;
    new_id[v] = next++;
    out.positions.push_back(mesh.positions[v]);
  }
  out.faces.reserve(mesh.faces.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    if (drop[f]) continue;
    const Triangle& t = mesh.faces[f];
    out.faces.push_back({new_id[t[0]], new_id[t[1]], new_id[t[2]]});
  }
  return out;
}

// Welding: every position maps to the first position equal to it (bit-identical, or within the
// tolerance). Returns the representative of each input position.
std::vector<VertexId> weld_map(const std::vector<Vec3>& positions, double tolerance) {
  const std::size_t n = positions.size();
  std::vector<VertexId> rep(n);
  if (tolerance <= 0) {
    // Sorting by bit pattern beats a hash map of 3 doubles on 0.4M vertices. -0.0 is folded into
    // 0.0 (adding +0.0 does that): they are the same point, and SOURCES.md's counts merge them too
    // (the teapot has both).
    std::vector<VertexId> order(n);
    std::iota(order.begin(), order.end(), 0u);
    auto bits = [&](VertexId i, int k) { return std::bit_cast<std::uint64_t>(positions[i][k] + 0.0); };
    std::sort(order.begin(), order.end(), [&](VertexId a, VertexId b) {
      for (int k = 0; k < 3; ++k) {
        const std::uint64_t ba = bits(a, k), bb = bits(b, k);
        if (ba != bb) return ba < bb;
      }
      return a < b;
    });
    for (std::size_t i = 0; i < n;) {
      std::size_t j = i + 1;
      while (j < n && bits(order[j], 0) == bits(order[i], 0) && bits(order[j], 1) == bits(order[i], 1) &&
             bits(order[j], 2) == bits(order[i], 2)) {
        ++j;
      }
      for (std::size_t k = i; k < j; ++k) rep[order[k]] = order[i];
      i = j;
    }
    return rep;
  }
  // Uniform grid with cells of the tolerance size: a match can only be in the 27 cells around.
  struct CellHash {
    std::size_t operator()(const std::array<std::int64_t, 3>& c) const {
      return static_cast<std::size_t>(c[0] * 73856093LL ^ c[1] * 19349663LL ^ c[2] * 83492791LL);
    }
  };
  std::unordered_map<std::array<std::int64_t, 3>, std::vector<VertexId>, CellHash> grid;
  const double tol2 = tolerance * tolerance;
  for (VertexId i = 0; i < n; ++i) {
    const Vec3& p = positions[i];
    const std::array<std::int64_t, 3> c{static_cast<std::int64_t>(std::floor(p.x / tolerance)),
                                        static_cast<std::int64_t>(std::floor(p.y / tolerance)),
                                        static_cast<std::int64_t>(std::floor(p.z / tolerance))};
    VertexId found = kInvalidId;
    for (int dx = -1; dx <= 1 && found == kInvalidId; ++dx) {
      for (int dy = -1; dy <= 1 && found == kInvalidId; ++dy) {
        for (int dz = -1; dz <= 1 && found == kInvalidId; ++dz) {
          auto it = grid.find({c[0] + dx, c[1] + dy, c[2] + dz});
          if (it == grid.end()) continue;
          for (VertexId r : it->second) {
            if (squared_norm(positions[r] - p) <= tol2) {
              found = r;
              break;
            }
          }
        }
      }
    }
    if (found == kInvalidId) {
      grid[c].push_back(i);
      found = i;
    }
    rep[i] = found;
  }
  return rep;
}

// Per face of the mesh being cleaned: the raw face and the raw vertex of each corner. Faces are only
// dropped (compact) or flipped (repair), never reordered, so this follows them with two operations.
struct Provenance {
  std::vector<std::array<VertexId, 3>> corners;
  std::vector<FaceId> face;

  void drop(const std::vector<char>& dropped) {
    std::size_t out = 0;
    for (std::size_t f = 0; f < face.size(); ++f) {
      if (dropped[f]) continue;
      corners[out] = corners[f];
      face[out] = face[f];
      ++out;
    }
    corners.resize(out);
    face.resize(out);
  }
  void flip(const std::vector<char>& flipped) {
    for (std::size_t f = 0; f < face.size(); ++f) {
      if (flipped[f]) std::swap(corners[f][1], corners[f][2]);
    }
  }
};

struct RepairRound {
  TriangleMesh mesh;
  std::vector<char> flipped;  // per face: corners 1 and 2 were swapped
  std::size_t vertices_split = 0;
  std::size_t faces_flipped = 0;
  std::size_t edges_cut = 0;
};

// One round of repair: pair the faces of every edge (opposite directions first), orient each
// component by a breadth-first walk over the pairs (cutting the pairs that contradict it, which
// only happens on non-orientable surfaces), then give each fan of face corners around a vertex its
// own vertex. The first fan of a vertex keeps the vertex id so clean inputs come out unchanged.
RepairRound repair_round(const TriangleMesh& mesh, bool orient) {
  const std::vector<Triangle>& faces = mesh.faces;
  const std::size_t nf = faces.size();
  std::vector<std::uint32_t> partner(nf * 3, kInvalidId);  // (face*3+local edge) -> same for the other face
  const std::vector<HalfEdge> edges = sorted_half_edges(faces, mesh.positions.size());
  std::vector<std::pair<double, std::uint32_t>> fan;  // (angle around the edge, half-edge)
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i + 1;
    while (j < edges.size() && edges[j].key == edges[i].key) ++j;
    const VertexId lo = static_cast<VertexId>(edges[i].key >> 32);
    const VertexId hi = static_cast<VertexId>(edges[i].key & 0xFFFFFFFFu);
    auto half_edge = [&](std::size_t k) { return edges[k].face * 3 + edges[k].local; };
    auto forward = [&](std::uint32_t he) { return faces[he / 3][he % 3] == lo; };
    if (j - i == 2) {
      // Opposite directions, or the same (orientation will flip one of them).
      partner[half_edge(i)] = half_edge(i + 1);
      partner[half_edge(i + 1)] = half_edge(i);
    } else if (j - i > 2) {
      // Non-manifold edge: sort its faces by angle around the edge and pair neighbours that bound
      // the same wedge of space with opposite directions, which separates sheets that only touch
      // along the edge (pairing by index order would glue them crosswise).
      const Vec3 origin = mesh.positions[lo];
      const Vec3 axis = normalized(mesh.positions[hi] - origin);
      auto off_axis = [&](std::size_t k) {
        const Triangle& t = faces[edges[k].face];
        const VertexId c = t[0] != lo && t[0] != hi ? t[0] : (t[1] != lo && t[1] != hi ? t[1] : t[2]);
        const Vec3 w = mesh.positions[c] - origin;
        return w - axis * dot(w, axis);
      };
      // Reference direction from the first face that is not flat along the edge (zero-area faces
      // have no direction and all get angle 0).
      Vec3 u;
      for (std::size_t k = i; k < j && squared_norm(u) == 0; ++k) u = normalized(off_axis(k));
      const Vec3 v = cross(axis, u);
      fan.clear();
      for (std::size_t k = i; k < j; ++k) {
        const Vec3 w_perp = off_axis(k);
        fan.push_back({std::atan2(dot(w_perp, v), dot(w_perp, u)), half_edge(k)});
      }
      std::sort(fan.begin(), fan.end());
      const std::size_t n = fan.size();
      std::size_t best_offset = 0, best_pairs = 0;
      for (std::size_t offset = 0; offset < 2; ++offset) {
        std::size_t good = 0;
        for (std::size_t k = 0; k + 1 < n; k += 2) {
          good += forward(fan[(k + offset) % n].second) != forward(fan[(k + 1 + offset) % n].second) ? 1 : 0;
        }
        if (good > best_pairs) {
          best_pairs = good;
          best_offset = offset;
        }
      }
      for (std::size_t k = 0; k + 1 < n; k += 2) {
        const std::uint32_t a = fan[(k + best_offset) % n].second, b = fan[(k + 1 + best_offset) % n].second;
        if (forward(a) == forward(b)) continue;
        partner[a] = b;
        partner[b] = a;
      }
    }
    i = j;
  }

  RepairRound out;
  std::vector<char> flip(nf, 0);
  if (orient) {
    std::vector<char> visited(nf, 0);
    std::vector<std::uint32_t> component;
    for (std::uint32_t seed = 0; seed < nf; ++seed) {
      if (visited[seed]) continue;
      component.clear();
      component.push_back(seed);
      visited[seed] = 1;
      for (std::size_t q = 0; q < component.size(); ++q) {
        const std::uint32_t f = component[q];
        for (std::uint32_t l = 0; l < 3; ++l) {
          const std::uint32_t p = partner[f * 3 + l];
          if (p == kInvalidId) continue;
          const std::uint32_t g = p / 3, lg = p % 3;
          const bool raw_same = faces[g][lg] == faces[f][l];
          if (!visited[g]) {
            visited[g] = 1;
            flip[g] = raw_same ? !flip[f] : flip[f];
            component.push_back(g);
          } else if ((flip[f] != flip[g]) != raw_same) {
            partner[f * 3 + l] = kInvalidId;
            partner[p] = kInvalidId;
            ++out.edges_cut;
          }
        }
      }
      // Keep the orientation most faces already have.
      std::size_t flipped = 0;
      for (std::uint32_t f : component) flipped += flip[f] ? 1 : 0;
      if (flipped * 2 > component.size()) {
        for (std::uint32_t f : component) flip[f] = !flip[f];
      }
    }
  }

  DisjointSets corners(nf * 3);
  for (std::uint32_t he = 0; he < nf * 3; ++he) {
    const std::uint32_t p = partner[he];
    if (p == kInvalidId || p < he) continue;
    const std::uint32_t f = he / 3, l = he % 3, g = p / 3;
    const VertexId u = faces[f][l], v = faces[f][(l + 1) % 3];
    corners.unite(f * 3 + l, corner_of(faces, g, u));
    corners.unite(f * 3 + (l + 1) % 3, corner_of(faces, g, v));
  }
  out.mesh.positions = mesh.positions;
  std::vector<VertexId> id_of_root(nf * 3, kInvalidId);
  std::vector<char> vertex_taken(mesh.positions.size(), 0);
  out.mesh.faces.resize(nf);
  for (std::uint32_t f = 0; f < nf; ++f) {
    Triangle t;
    for (std::uint32_t k = 0; k < 3; ++k) {
      const std::uint32_t root = corners.find(f * 3 + k);
      VertexId& id = id_of_root[root];
      if (id == kInvalidId) {
        const VertexId v = faces[f][k];
        if (!vertex_taken[v]) {
          vertex_taken[v] = 1;
          id = v;
        } else {
          id = static_cast<VertexId>(out.mesh.positions.size());
          out.mesh.positions.push_back(mesh.positions[v]);
          ++out.vertices_split;
        }
      }
      t[k] = id;
    }
    if (flip[f]) {
      std::swap(t[1], t[2]);
      ++out.faces_flipped;
    }
    out.mesh.faces[f] = t;
  }
  out.flipped = std::move(flip);
  return out;
}

// Faces beyond the first two on an edge that is still non-manifold after splitting, and the
// second face of an edge whose orientation could not be made consistent.
std::vector<char> faces_to_drop(const TriangleMesh& mesh) {
  std::vector<char> drop(mesh.faces.size(), 0);
  const std::vector<HalfEdge> edges = sorted_half_edges(mesh.faces, mesh.positions.size());
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i + 1;
    while (j < edges.size() && edges[j].key == edges[i].key) ++j;
    if (j - i > 2) {
      for (std::size_t k = i + 2; k < j; ++k) drop[edges[k].face] = 1;
    } else if (j - i == 2) {
      const HalfEdge& a = edges[i];
      const HalfEdge& b = edges[i + 1];
      if (mesh.faces[a.face][a.local] == mesh.faces[b.face][b.local]) drop[b.face] = 1;
    }
    i = j;
  }
  return drop;
}

}  // namespace

Result<CleanResult> clean_mesh(const TriangleMesh& raw, const CleanOptions& options) {
  if (raw.positions.empty() || raw.faces.empty()) {
    return make_error(ErrorKind::invalid_input, "empty_input", "the mesh has no vertices or no faces");
  }
  if (!(options.weld_tolerance >= 0) || !std::isfinite(options.weld_tolerance)) {
    return make_error(ErrorKind::invalid_option, "invalid_option",
                      "weld tolerance must be a finite number >= 0");
  }
  for (const Vec3& p : raw.positions) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      return make_error(ErrorKind::invalid_input, "non_finite_position",
                        "a vertex position is NaN or infinite");
    }
  }
  for (const Triangle& t : raw.faces) {
    for (VertexId v : t) {
      if (v >= raw.positions.size()) {
        return make_error(ErrorKind::invalid_input, "index_out_of_range",
                          "a face refers to a vertex that does not exist");
      }
    }
  }

  CleanResult result;
  CleanReport& report = result.report;
  report.raw_vertices = raw.positions.size();
  report.raw_faces = raw.faces.size();
  MeshTopology raw_box;
  compute_bbox(raw.positions, raw_box);
  const double diagonal = raw_box.bbox_diagonal;

  // Weld, then drop repeated-index (and optionally zero-area) faces.
  const std::vector<VertexId> rep = weld_map(raw.positions, options.weld_tolerance * diagonal);
  TriangleMesh welded;
  welded.positions = raw.positions;
  welded.faces.reserve(raw.faces.size());
  std::size_t representatives = 0;
  for (VertexId v = 0; v < rep.size(); ++v) representatives += rep[v] == v ? 1 : 0;
  report.welded_vertices = raw.positions.size() - representatives;
  const double zero_area = 0.5 * (kZeroAreaRelative * diagonal) * (kZeroAreaRelative * diagonal);
  Provenance provenance;
  provenance.corners.reserve(raw.faces.size());
  provenance.face.reserve(raw.faces.size());
  for (FaceId raw_f = 0; raw_f < raw.faces.size(); ++raw_f) {
    const Triangle& t0 = raw.faces[raw_f];
    if (has_repeated_index(t0)) ++report.raw_repeated_index_faces;
    const Triangle t{rep[t0[0]], rep[t0[1]], rep[t0[2]]};
    if (has_repeated_index(t)) {
      ++report.degenerate_faces_removed;
      continue;
    }
    const Vec3& a = raw.positions[t[0]];
    if (triangle_area(a, raw.positions[t[1]], raw.positions[t[2]]) < zero_area) {
      ++report.zero_area_faces;
      if (options.remove_zero_area_faces) {
        ++report.degenerate_faces_removed;
        continue;
      }
    }
    welded.faces.push_back(t);
    provenance.corners.push_back(t0);
    provenance.face.push_back(raw_f);
  }
  welded = compact(welded, std::vector<char>(welded.faces.size(), 0));
  report.unreferenced_vertices_removed = representatives - welded.positions.size();
  if (welded.faces.empty()) {
    return make_error(ErrorKind::invalid_input, "no_triangles",
                      "no non-degenerate triangle is left after welding");
  }
  result.input_topology = analyze_topology(welded);
  report.non_manifold_edges = result.input_topology.non_manifold_edges;
  report.non_manifold_vertices = result.input_topology.non_manifold_vertices;
  report.orientation_conflict_edges = result.input_topology.orientation_conflict_edges;

  // Duplicate faces: same vertex set, whichever order or orientation; the first one stays.
  {
    std::vector<std::pair<Triangle, std::uint32_t>> keyed(welded.faces.size());
    for (std::uint32_t f = 0; f < welded.faces.size(); ++f) {
      Triangle t = welded.faces[f];
      std::sort(t.begin(), t.end());
      keyed[f] = {t, f};
    }
    std::sort(keyed.begin(), keyed.end());
    std::vector<char> drop(welded.faces.size(), 0);
    for (std::size_t i = 1; i < keyed.size(); ++i) {
      if (keyed[i].first == keyed[i - 1].first) {
        drop[keyed[i].second] = 1;
        ++report.duplicate_faces_removed;
      }
    }
    if (report.duplicate_faces_removed > 0) {
      welded = compact(welded, drop);
      provenance.drop(drop);
    }
  }

  TriangleMesh mesh = std::move(welded);
  // Analysing costs a sort of all half-edges: reuse the input analysis when nothing changed.
  MeshTopology topo = report.duplicate_faces_removed > 0 ? analyze_topology(mesh) : result.input_topology;
  auto needs_repair = [&](const MeshTopology& t) {
    return t.non_manifold_edges > 0 || t.non_manifold_vertices > 0 ||
           (options.orient && t.orientation_conflict_edges > 0);
  };
  if (!options.repair_non_manifold && (topo.non_manifold_edges > 0 || topo.non_manifold_vertices > 0)) {
    return make_error(ErrorKind::cannot_process, "non_manifold",
                      "the mesh has " + std::to_string(topo.non_manifold_edges) + " non-manifold edges and " +
                          std::to_string(topo.non_manifold_vertices) +
                          " non-manifold vertices and repair is off");
  }
  for (int round = 0; round < kMaxRepairRounds && needs_repair(topo); ++round) {
    if (round > 0) {
      std::vector<char> drop = faces_to_drop(mesh);
      for (char d : drop) report.faces_removed_for_non_manifold += d ? 1 : 0;
      mesh = compact(mesh, drop);
      provenance.drop(drop);
    }
    RepairRound r = repair_round(mesh, options.orient);
    provenance.flip(r.flipped);
    report.vertices_split += r.vertices_split;
    report.faces_flipped += r.faces_flipped;
    report.edges_cut_for_orientation += r.edges_cut;
    mesh = std::move(r.mesh);
    topo = analyze_topology(mesh);
    ++report.repair_rounds;
  }
  if (needs_repair(topo)) {
    return make_error(ErrorKind::cannot_process, "non_manifold_repair_failed",
                      "non-manifold edges or vertices remain after splitting (" +
                          std::to_string(topo.non_manifold_edges) + " edges, " +
                          std::to_string(topo.non_manifold_vertices) + " vertices)");
  }
  if (mesh.faces.empty()) {
    return make_error(ErrorKind::invalid_input, "no_triangles", "no triangle is left after cleaning");
  }
  report.vertices = mesh.positions.size();
  report.faces = mesh.faces.size();
  result.topology = topo;
  result.mesh = std::move(mesh);
  result.raw_corners = std::move(provenance.corners);
  result.raw_face = std::move(provenance.face);
  return result;
}

}  // namespace pdemesh
