// Topology analysis (core/topology.h). Linear or n log n, like the cleaning that relies on it: the
// 871k-face dragon is analysed more than once while it is read and cleaned.
#include "core/topology.h"

#include <algorithm>
#include <cstdint>
#include <vector>

#include "core/topology_internal.h"

namespace pdemesh {
namespace topology_detail {

namespace {

std::uint64_t edge_key(VertexId a, VertexId b) {
  const VertexId lo = std::min(a, b), hi = std::max(a, b);
  return (std::uint64_t{lo} << 32) | hi;
}

}  // namespace

std::vector<HalfEdge> sorted_half_edges(const std::vector<Triangle>& faces, std::size_t vertex_count,
                                        const std::vector<char>* skip) {
  std::vector<std::uint32_t> start(vertex_count + 1, 0);
  for (std::uint32_t f = 0; f < faces.size(); ++f) {
    if (skip && (*skip)[f]) continue;
    const Triangle& t = faces[f];
    for (std::uint32_t l = 0; l < 3; ++l) ++start[std::min(t[l], t[(l + 1) % 3]) + 1];
  }
  for (std::size_t v = 0; v < vertex_count; ++v) start[v + 1] += start[v];
  std::vector<HalfEdge> edges(start[vertex_count]);
  std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
  for (std::uint32_t f = 0; f < faces.size(); ++f) {
    if (skip && (*skip)[f]) continue;
    const Triangle& t = faces[f];
    for (std::uint32_t l = 0; l < 3; ++l) {
      const VertexId a = t[l], b = t[(l + 1) % 3];
      edges[fill[std::min(a, b)]++] = {edge_key(a, b), f, l};
    }
  }
  for (std::size_t v = 0; v < vertex_count; ++v) {
    for (std::uint32_t i = start[v] + 1; i < start[v + 1]; ++i) {
      const HalfEdge e = edges[i];
      std::uint32_t j = i;
      while (j > start[v] && edges[j - 1].key > e.key) {
        edges[j] = edges[j - 1];
        --j;
      }
      edges[j] = e;
    }
  }
  return edges;
}

void compute_bbox(const std::vector<Vec3>& positions, MeshTopology& topo) {
  if (positions.empty()) return;
  topo.bbox_min = topo.bbox_max = positions[0];
  for (const Vec3& p : positions) {
    for (int i = 0; i < 3; ++i) {
      topo.bbox_min[i] = std::min(topo.bbox_min[i], p[i]);
      topo.bbox_max[i] = std::max(topo.bbox_max[i], p[i]);
    }
  }
  topo.bbox_diagonal = norm(topo.bbox_max - topo.bbox_min);
}

}  // namespace topology_detail

using topology_detail::compute_bbox;
using topology_detail::corner_of;
using topology_detail::DisjointSets;
using topology_detail::HalfEdge;
using topology_detail::has_repeated_index;
using topology_detail::sorted_half_edges;

MeshTopology analyze_topology(const TriangleMesh& mesh) {
  MeshTopology topo;
  compute_bbox(mesh.positions, topo);
  const std::vector<Triangle>& faces = mesh.faces;
  const std::size_t nv = mesh.positions.size();
  std::vector<char> skip(faces.size(), 0);
  for (std::size_t f = 0; f < faces.size(); ++f) skip[f] = has_repeated_index(faces[f]) ? 1 : 0;

  DisjointSets vertex_sets(nv);
  std::vector<char> referenced(nv, 0);
  for (std::size_t f = 0; f < faces.size(); ++f) {
    if (skip[f]) continue;
    ++topo.faces;
    const Triangle& t = faces[f];
    for (VertexId v : t) referenced[v] = 1;
    vertex_sets.unite(t[0], t[1]);
    vertex_sets.unite(t[0], t[2]);
  }

  const std::vector<HalfEdge> edges = sorted_half_edges(faces, nv, &skip);
  DisjointSets boundary_sets(nv);
  std::vector<char> on_boundary(nv, 0);
  DisjointSets corners(faces.size() * 3);
  // Per component (indexed by its root): V - E + F and the boundary loop count.
  std::vector<std::int64_t> euler(nv, 0), loops(nv, 0);
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i + 1;
    while (j < edges.size() && edges[j].key == edges[i].key) ++j;
    const VertexId a = static_cast<VertexId>(edges[i].key >> 32);
    const VertexId b = static_cast<VertexId>(edges[i].key & 0xFFFFFFFFu);
    ++topo.edges;
    euler[vertex_sets.find(a)] -= 1;
    const std::size_t count = j - i;
    if (count == 1) {
      boundary_sets.unite(a, b);
      on_boundary[a] = on_boundary[b] = 1;
    } else if (count > 2) {
      ++topo.non_manifold_edges;
    } else {
      const HalfEdge& x = edges[i];
      const HalfEdge& y = edges[i + 1];
      if (faces[x.face][x.local] == faces[y.face][y.local]) ++topo.orientation_conflict_edges;
    }
    const std::uint32_t ca = corner_of(faces, edges[i].face, a);
    const std::uint32_t cb = corner_of(faces, edges[i].face, b);
    for (std::size_t k = i + 1; k < j; ++k) {
      corners.unite(ca, corner_of(faces, edges[k].face, a));
      corners.unite(cb, corner_of(faces, edges[k].face, b));
    }
    i = j;
  }

  std::vector<std::uint32_t> first_root(nv, kInvalidId);
  std::vector<char> non_manifold_vertex(nv, 0);
  for (std::uint32_t f = 0; f < faces.size(); ++f) {
    if (skip[f]) continue;
    euler[vertex_sets.find(faces[f][0])] += 1;
    for (std::uint32_t k = 0; k < 3; ++k) {
      const VertexId v = faces[f][k];
      const std::uint32_t root = corners.find(f * 3 + k);
      if (first_root[v] == kInvalidId) {
        first_root[v] = root;
      } else if (first_root[v] != root) {
        non_manifold_vertex[v] = 1;
      }
    }
  }
  for (VertexId v = 0; v < nv; ++v) {
    if (!referenced[v]) continue;
    ++topo.vertices;
    const std::uint32_t root = vertex_sets.find(v);
    euler[root] += 1;
    if (root == v) ++topo.components;
    if (non_manifold_vertex[v]) ++topo.non_manifold_vertices;
    if (on_boundary[v] && boundary_sets.find(v) == v) {
      ++topo.boundary_loops;
      ++loops[root];
    }
  }
  if (topo.non_manifold_edges == 0 && topo.non_manifold_vertices == 0) {
    std::int64_t twice_genus = 0;
    bool orientable = true;
    for (VertexId v = 0; v < nv; ++v) {
      if (!referenced[v] || vertex_sets.find(v) != v) continue;
      const std::int64_t g2 = 2 - euler[v] - loops[v];
      if (g2 % 2 != 0) orientable = false;
      twice_genus += g2;
    }
    if (orientable) topo.genus = static_cast<int>(twice_genus / 2);
  }
  return topo;
}

}  // namespace pdemesh
