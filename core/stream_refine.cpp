#include "core/stream_refine.h"

#include <cmath>

namespace pdemesh {

namespace {

Error not_nested(const std::string& what) {
  return make_error(ErrorKind::invalid_input, "stream_levels_not_nested", what);
}

// A (face, side) use of a new vertex; side j runs from corner j to corner j + 1.
struct Use {
  std::uint32_t face = kInvalidId;
  std::uint32_t side = 0;
};

}  // namespace

Result<std::vector<RefineStencil>> refine_stencils(const std::vector<Triangle>& coarse_faces,
                                                   std::size_t coarse_vertices,
                                                   const std::vector<Triangle>& fine_faces,
                                                   std::size_t fine_vertices) {
  const std::size_t F = coarse_faces.size();
  if (fine_faces.size() != 4 * F || fine_vertices < coarse_vertices)
    return not_nested("the finer level does not have four faces per coarse face");
  const std::size_t added = fine_vertices - coarse_vertices;
  std::vector<std::array<Use, 2>> uses(added);
  std::vector<std::array<VertexId, 3>> mids(F);
  for (std::size_t t = 0; t < F; ++t) {
    const Triangle& c = coarse_faces[t];
    const Triangle& k0 = fine_faces[4 * t];
    const Triangle& k1 = fine_faces[4 * t + 1];
    const Triangle& k2 = fine_faces[4 * t + 2];
    const Triangle& k3 = fine_faces[4 * t + 3];
    const VertexId m01 = k0[1], m12 = k1[2], m20 = k0[2];
    if (k0[0] != c[0] || k1[1] != c[1] || k2[2] != c[2] || k1[0] != m01 || k2[0] != m20 || k2[1] != m12 ||
        k3[0] != m01 || k3[1] != m12 || k3[2] != m20)
      return not_nested("face " + std::to_string(t) + "'s children are not its 1-to-4 split");
    mids[t] = {m01, m12, m20};
    for (std::uint32_t j = 0; j < 3; ++j) {
      const VertexId m = mids[t][j];
      if (m < coarse_vertices || m >= fine_vertices)
        return not_nested("a midpoint of face " + std::to_string(t) + " is not a new vertex");
      std::array<Use, 2>& u = uses[m - coarse_vertices];
      const int slot = u[0].face == kInvalidId ? 0 : (u[1].face == kInvalidId ? 1 : 2);
      if (slot == 2) return not_nested("a new vertex is the midpoint of more than two face sides");
      u[slot] = Use{static_cast<std::uint32_t>(t), j};
    }
  }
  // The corner opposite side j of face t in the face across that side, or kInvalidId.
  auto across = [&](std::uint32_t t, std::uint32_t j) -> VertexId {
    const std::array<Use, 2>& u = uses[mids[t][j] - coarse_vertices];
    const Use& other = u[0].face == t && u[0].side == j ? u[1] : u[0];
    if (other.face == kInvalidId || (other.face == t && other.side == j)) return kInvalidId;
    return coarse_faces[other.face][(other.side + 2) % 3];
  };
  std::vector<RefineStencil> out(added);
  for (std::size_t i = 0; i < added; ++i) {
    const std::array<Use, 2>& u = uses[i];
    if (u[0].face == kInvalidId) return not_nested("a new vertex is in none of the finer level's faces");
    const Triangle& f = coarse_faces[u[0].face];
    const std::uint32_t j = u[0].side;
    RefineStencil& s = out[i];
    s.v[0] = f[j];
    s.v[1] = f[(j + 1) % 3];
    s.v[2] = f[(j + 2) % 3];
    s.v[4] = across(u[0].face, (j + 1) % 3);
    s.v[5] = across(u[0].face, (j + 2) % 3);
    if (u[1].face != kInvalidId) {
      const Triangle& g = coarse_faces[u[1].face];
      const std::uint32_t jj = u[1].side;
      if (g[jj] != s.v[1] || g[(jj + 1) % 3] != s.v[0])
        return not_nested("the two faces of a coarse edge do not traverse it in opposite directions");
      s.v[3] = g[(jj + 2) % 3];
      s.v[6] = across(u[1].face, (jj + 1) % 3);
      s.v[7] = across(u[1].face, (jj + 2) % 3);
    }
  }
  return out;
}

PredictedFrame predict_refined(const RefineStencil& s, const std::vector<Vec3>& positions) {
  const Vec3& a = positions[s.v[0]];
  const Vec3& b = positions[s.v[1]];
  const Vec3& c = positions[s.v[2]];
  PredictedFrame out;
  const bool two_faces = s.v[3] != kInvalidId;
  bool wings = two_faces;
  for (int w = 4; w < 8; ++w) wings = wings && s.v[w] != kInvalidId;
  Vec3 n = cross(b - a, c - a);
  if (two_faces) {
    const Vec3& d = positions[s.v[3]];
    n = n + cross(a - b, d - b);
    if (wings) {
      const Vec3 w = ((positions[s.v[4]] + positions[s.v[5]]) + positions[s.v[6]]) + positions[s.v[7]];
      out.prediction = (a + b) * 0.5 + (c + d) * 0.125 - w * 0.0625;
    } else {
      out.prediction = (a + b) * 0.375 + (c + d) * 0.125;
    }
  } else {
    out.prediction = (a + b) * 0.5;
  }
  const double nl = std::sqrt(dot(n, n));
  n = nl > 0 ? n / nl : Vec3{0, 0, 1};
  const Vec3 e = b - a;
  Vec3 t = e - n * dot(e, n);
  double tl = std::sqrt(dot(t, t));
  if (!(tl > 0)) {
    t = cross(n, std::abs(n.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0});
    tl = std::sqrt(dot(t, t));
  }
  t = t / tl;
  out.normal = n;
  out.tangent = t;
  out.bitangent = cross(n, t);
  return out;
}

}  // namespace pdemesh
