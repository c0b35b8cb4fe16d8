#include "core/mesh_info.h"

#include <nlohmann/json.hpp>

namespace pdemesh {

namespace {
nlohmann::json info_vec_json(const Vec3& v) { return nlohmann::json::array({v.x, v.y, v.z}); }
nlohmann::json info_genus_json(const MeshTopology& t) {
  return t.genus ? nlohmann::json(*t.genus) : nlohmann::json(nullptr);
}
}  // namespace

std::string mesh_info_json(const CleanResult& cleaned) {
  const CleanReport& r = cleaned.report;
  const MeshTopology& in = cleaned.input_topology;
  const MeshTopology& out = cleaned.topology;
  nlohmann::json j;
  j["raw_vertices"] = r.raw_vertices;
  j["raw_faces"] = r.raw_faces;
  j["vertices"] = in.vertices;
  // SOURCES.md's F: triangles as indexed, without those whose indices repeat in the file.
  j["faces"] = r.raw_faces - r.raw_repeated_index_faces;
  j["welded_faces"] = in.faces;
  j["components"] = in.components;
  j["boundary_loops"] = in.boundary_loops;
  j["genus"] = info_genus_json(in);
  j["non_manifold_edges"] = r.non_manifold_edges;
  j["non_manifold_vertices"] = r.non_manifold_vertices;
  j["orientation_conflict_edges"] = r.orientation_conflict_edges;
  j["welded_vertices"] = r.welded_vertices;
  j["unreferenced_vertices_removed"] = r.unreferenced_vertices_removed;
  j["degenerate_faces_removed"] = r.degenerate_faces_removed;
  j["zero_area_faces"] = r.zero_area_faces;
  j["duplicate_faces_removed"] = r.duplicate_faces_removed;
  j["bbox_min"] = info_vec_json(in.bbox_min);
  j["bbox_max"] = info_vec_json(in.bbox_max);
  j["bbox_diagonal"] = in.bbox_diagonal;
  j["repaired"] = {{"vertices", out.vertices},
                   {"faces", out.faces},
                   {"components", out.components},
                   {"boundary_loops", out.boundary_loops},
                   {"genus", info_genus_json(out)},
                   {"vertices_split", r.vertices_split},
                   {"faces_removed_for_non_manifold", r.faces_removed_for_non_manifold},
                   {"faces_flipped", r.faces_flipped},
                   {"edges_cut_for_orientation", r.edges_cut_for_orientation}};
  return j.dump();
}

}  // namespace pdemesh
