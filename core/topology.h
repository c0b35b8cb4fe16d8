// Topology of an indexed triangle mesh as SOURCES.md (../shared/data) counts it: vertices, edges,
// components, boundary loops, genus, and the defects that make it non-manifold. Measured up front
// by the cleaning stage and on every output level, which must keep genus, loops and components.
#pragma once

#include <cstddef>
#include <optional>

#include "core/mesh.h"
#include "core/vec3.h"

namespace pdemesh {

struct MeshTopology {
  std::size_t vertices = 0;  // referenced by at least one face
  std::size_t faces = 0;
  std::size_t edges = 0;
  std::size_t components = 0;      // connected through shared vertices
  std::size_t boundary_loops = 0;  // connected components of the boundary-edge graph
  std::optional<int> genus;        // sum over components of (2 - euler - loops) / 2; nullopt if non-manifold
  std::size_t non_manifold_edges = 0;          // more than 2 incident faces
  std::size_t non_manifold_vertices = 0;       // incident faces form more than one edge-connected fan
  std::size_t orientation_conflict_edges = 0;  // 2 faces traversing the edge the same way
  Vec3 bbox_min, bbox_max;                     // over all positions
  double bbox_diagonal = 0;
};

// Faces with a repeated index are ignored (SOURCES.md's definition); indices must be in range.
MeshTopology analyze_topology(const TriangleMesh& mesh);

}  // namespace pdemesh
