// The one mesh type that flows between pipeline stages: an indexed triangle mesh.
// Stages that need adjacency build their own (static or mutable) structures from it; keeping the
// shared type plain keeps the stages siblings rather than a chain of includes (STYLE.md, habit 6).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/vec3.h"

namespace pdemesh {

using VertexId = std::uint32_t;
using FaceId = std::uint32_t;
inline constexpr std::uint32_t kInvalidId = 0xFFFFFFFFu;

using Triangle = std::array<VertexId, 3>;  // counter-clockwise seen from outside

struct TriangleMesh {
  std::vector<Vec3> positions;
  std::vector<Triangle> faces;
  std::vector<Vec3> normals;  // optional per-vertex normals: empty, or one per position

  std::size_t vertex_count() const { return positions.size(); }
  std::size_t face_count() const { return faces.size(); }
};

// A point on the surface of a mesh: a vertex, a point on an edge, or a point inside a face.
// Edges are named by their two end vertices, so a SurfacePoint does not depend on any edge
// numbering: the point is (1 - t) * position(a) + t * position(b).
struct SurfacePoint {
  enum class Kind : std::uint8_t { vertex, edge, face };
  Kind kind = Kind::vertex;
  VertexId vertex = kInvalidId;         // kind == vertex
  VertexId edge_a = kInvalidId;         // kind == edge
  VertexId edge_b = kInvalidId;         // kind == edge
  double t = 0.0;                       // kind == edge: 0 at edge_a, 1 at edge_b
  FaceId face = kInvalidId;             // kind == face
  std::array<double, 3> barycentric{};  // kind == face: weights of the face's three corners

  static SurfacePoint at_vertex(VertexId v) {
    SurfacePoint p;
    p.kind = Kind::vertex;
    p.vertex = v;
    return p;
  }
  static SurfacePoint on_edge(VertexId a, VertexId b, double t) {
    SurfacePoint p;
    p.kind = Kind::edge;
    p.edge_a = a;
    p.edge_b = b;
    p.t = t;
    return p;
  }
  static SurfacePoint in_face(FaceId f, std::array<double, 3> bary) {
    SurfacePoint p;
    p.kind = Kind::face;
    p.face = f;
    p.barycentric = bary;
    return p;
  }
};

inline Vec3 position_of(const TriangleMesh& mesh, const SurfacePoint& p) {
  switch (p.kind) {
    case SurfacePoint::Kind::vertex: return mesh.positions[p.vertex];
    case SurfacePoint::Kind::edge:
      return mesh.positions[p.edge_a] * (1.0 - p.t) + mesh.positions[p.edge_b] * p.t;
    case SurfacePoint::Kind::face: {
      const Triangle& f = mesh.faces[p.face];
      return mesh.positions[f[0]] * p.barycentric[0] + mesh.positions[f[1]] * p.barycentric[1] +
             mesh.positions[f[2]] * p.barycentric[2];
    }
  }
  return {};
}

}  // namespace pdemesh
