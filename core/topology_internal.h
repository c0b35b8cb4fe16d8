// Building blocks shared by the topology analysis (core/topology.cpp) and the cleaning stage
// (core/clean.cpp), which repairs what the analysis finds with the same sorted half-edges and
// union-find over face corners; not for other code.
#pragma once

#include <cstddef>
#include <cstdint>
#include <numeric>
#include <utility>
#include <vector>

#include "core/mesh.h"
#include "core/topology.h"

namespace pdemesh::topology_detail {

class DisjointSets {
 public:
  explicit DisjointSets(std::size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0u); }
  std::uint32_t find(std::uint32_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];
      x = parent_[x];
    }
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent_[a] = b;
  }

 private:
  std::vector<std::uint32_t> parent_;
};

inline bool has_repeated_index(const Triangle& t) { return t[0] == t[1] || t[1] == t[2] || t[0] == t[2]; }

// One directed edge of a face: corner `local` to corner `local + 1`. Sorted by the undirected key,
// equal keys are the faces sharing that edge.
struct HalfEdge {
  std::uint64_t key;
  std::uint32_t face;
  std::uint32_t local;
};

// Counting sort by the smaller end vertex, then insertion sort of each (tiny) bucket by the other
// end: linear time, about 4x faster than std::sort on the dragon's 2.6M half-edges. Faces stay in
// ascending order within an edge because they are placed in order and the bucket sort is stable.
std::vector<HalfEdge> sorted_half_edges(const std::vector<Triangle>& faces, std::size_t vertex_count,
                                        const std::vector<char>* skip = nullptr);

// Corner index (face * 3 + k) of vertex v in face f.
inline std::uint32_t corner_of(const std::vector<Triangle>& faces, std::uint32_t f, VertexId v) {
  const Triangle& t = faces[f];
  return f * 3 + (t[0] == v ? 0u : (t[1] == v ? 1u : 2u));
}

// Bounding box and its diagonal (topo.bbox_*), over all positions.
void compute_bbox(const std::vector<Vec3>& positions, MeshTopology& topo);

}  // namespace pdemesh::topology_detail
