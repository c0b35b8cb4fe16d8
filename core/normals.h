// Per-vertex normals of a triangle mesh: the area-weighted average of the face normals around a
// vertex (what the output files carry, and what decimation compares new faces against).
#pragma once

#include <vector>

#include "core/mesh.h"
#include "core/vec3.h"

namespace pdemesh {

// Area-weighted vertex normals (zero for isolated vertices); faces with an index out of range are
// skipped.
std::vector<Vec3> compute_vertex_normals(const TriangleMesh& mesh);

}  // namespace pdemesh
