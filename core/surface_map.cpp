// Base face point -> original surface point (core/surface_map.h).
#include "core/surface_map.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <utility>
#include <vector>

#include "core/layout.h"
#include "core/parameter_triangle.h"
#include "core/parameterize.h"

namespace pdemesh {

namespace {

using Corners = std::array<std::array<double, 3>, 3>;  // [corner][weight of the original face's corner]

// Weights of original face `face` for a point of it; false when the point is not on that face
// (then the caller falls back to the 3D positions).
bool weights_in(const Triangle& face, const SurfacePoint& p, FaceId face_id, std::array<double, 3>& w) {
  w = {0, 0, 0};
  switch (p.kind) {
    case SurfacePoint::Kind::vertex:
      for (int k = 0; k < 3; ++k)
        if (face[k] == p.vertex) {
          w[k] = 1;
          return true;
        }
      return false;
    case SurfacePoint::Kind::edge: {
      int found = 0;
      for (int k = 0; k < 3; ++k) {
        if (face[k] == p.edge_a) w[k] = 1 - p.t, ++found;
        if (face[k] == p.edge_b) w[k] = p.t, ++found;
      }
      return found == 2;
    }
    case SurfacePoint::Kind::face:
      if (p.face != face_id) return false;
      w = p.barycentric;
      return true;
  }
  return false;
}

// Barycentric weights of the projection of q onto the plane of triangle (a, b, c).
std::array<double, 3> project_weights(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& q) {
  const Vec3 e1 = b - a, e2 = c - a, d = q - a;
  const double d11 = dot(e1, e1), d12 = dot(e1, e2), d22 = dot(e2, e2);
  const double det = d11 * d22 - d12 * d12;
  if (!(det > 0)) return {1.0 / 3, 1.0 / 3, 1.0 / 3};
  const double r1 = dot(d, e1), r2 = dot(d, e2);
  const double w1 = (d22 * r1 - d12 * r2) / det, w2 = (d11 * r2 - d12 * r1) / det;
  return {1 - w1 - w2, w1, w2};
}

struct Tables {
  std::vector<FaceId> cut_face_original;
  std::vector<Corners> corners;                // per cut face
  std::vector<std::vector<FaceId>> disk_face;  // per base face: PatchDisk face -> cut face
};

}  // namespace

Result<BaseToOriginal> make_base_to_original(const TriangleMesh& original, const PatchLayout& layout,
                                             const std::vector<PatchParameterization>& params) {
  auto bad = [](const std::string& what) {
    return make_error(ErrorKind::invalid_input, "bake_bad_input", "base-to-original map: " + what);
  };
  const std::size_t cut_faces = layout.cut_mesh.faces.size();
  if (layout.cut_face_original.size() != cut_faces ||
      layout.cut_vertex_original.size() != layout.cut_mesh.positions.size())
    return bad("the layout carries no cut-face provenance");
  if (params.size() != layout.patches.size()) return bad("one parameterization per patch is needed");
  auto tables = std::make_shared<Tables>();
  tables->cut_face_original = layout.cut_face_original;
  tables->corners.resize(cut_faces);
  for (FaceId c = 0; c < cut_faces; ++c) {
    const FaceId f = layout.cut_face_original[c];
    if (f >= original.faces.size()) return bad("a cut face names no original face");
    const Triangle& of = original.faces[f];
    for (int i = 0; i < 3; ++i) {
      const VertexId v = layout.cut_mesh.faces[c][i];
      if (!weights_in(of, layout.cut_vertex_original[v], f, tables->corners[c][i])) {
        // Not expected (the cut mesh only splits faces, so every corner lies on its parent), but a
        // projection is a sound answer for a point that does.
        tables->corners[c][i] = project_weights(original.positions[of[0]], original.positions[of[1]],
                                                original.positions[of[2]], layout.cut_mesh.positions[v]);
      }
    }
  }
  tables->disk_face.resize(layout.patches.size());
  for (std::size_t p = 0; p < layout.patches.size(); ++p) {
    const PatchDisk& disk = layout.patches[p];
    if (disk.source_face.size() != disk.faces.size()) return bad("a patch carries no source faces");
    for (FaceId c : disk.source_face)
      if (c >= cut_faces) return bad("a patch face names no cut face");
    tables->disk_face[p] = disk.source_face;
  }
  const std::vector<PatchParameterization>* param = &params;
  return BaseToOriginal(
      [tables = std::move(tables), param](FaceId base_face, const std::array<double, 3>& bary) {
        OriginalPoint out;
        if (base_face >= param->size()) return out;
        // The baker asks in scan order: the previous answer's face, per thread, is tried first (a
        // stale hint is harmless: locate checks that it holds the point).
        struct Hint {
          const Tables* owner = nullptr;
          FaceId base = kInvalidId, face = kInvalidId;
        };
        thread_local Hint hint;
        const FaceId h = hint.owner == tables.get() && hint.base == base_face ? hint.face : kInvalidId;
        const PatchParameterization::Location l =
            (*param)[base_face].locate(parameter_triangle::from_barycentric(bary), h);
        if (!l.found()) return out;
        hint = {tables.get(), base_face, l.face};
        const std::vector<FaceId>& disk_face = tables->disk_face[base_face];
        if (l.source_face >= disk_face.size()) return out;
        const FaceId c = disk_face[l.source_face];
        const Corners& corner = tables->corners[c];
        double sum = 0;
        for (int k = 0; k < 3; ++k) {
          const double w =
              std::max(0.0, l.source_barycentric[0] * corner[0][k] + l.source_barycentric[1] * corner[1][k] +
                                l.source_barycentric[2] * corner[2][k]);
          out.barycentric[k] = w;
          sum += w;
        }
        if (!(sum > 0)) return OriginalPoint{};
        for (double& w : out.barycentric) w /= sum;
        out.face = tables->cut_face_original[c];
        return out;
      });
}

}  // namespace pdemesh
