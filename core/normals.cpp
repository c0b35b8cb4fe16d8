#include "core/normals.h"

namespace pdemesh {

std::vector<Vec3> compute_vertex_normals(const TriangleMesh& mesh) {
  std::vector<Vec3> normals(mesh.positions.size());
  for (const Triangle& t : mesh.faces) {
    if (t[0] >= normals.size() || t[1] >= normals.size() || t[2] >= normals.size()) continue;
    const Vec3 n =
        triangle_normal_unnormalized(mesh.positions[t[0]], mesh.positions[t[1]], mesh.positions[t[2]]);
    for (VertexId v : t) normals[v] += n;
  }
  for (Vec3& n : normals) n = normalized(n);
  return normals;
}

}  // namespace pdemesh
