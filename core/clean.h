// Cleaning (PIPELINE.md §0): turns a raw mesh as read from a file into one that every later stage
// can rely on: welded, no unreferenced vertices, no repeated-index or duplicate faces, edge- and
// vertex-manifold, consistently oriented per component.
//
// The counts follow ../shared/data/SOURCES.md so `pdemesh info` can be checked against it:
// topology is measured on the welded mesh with repeated-index triangles left out and zero-area
// triangles kept (removing those would open holes and change genus and boundary loops).
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"
#include "core/topology.h"

namespace pdemesh {

struct CleanOptions {
  double weld_tolerance = 0;  // relative to the bbox diagonal; 0 = identical positions (bitwise, -0 == 0)
  bool repair_non_manifold = true;  // split non-manifold edges/vertices; false = error if any
  bool orient = true;               // make orientation consistent per component
  // Drop triangles with area below (1e-9 * bbox diagonal)^2 / 2 (SOURCES.md's definition). Off by
  // default: on scanned meshes (the dragon has 14.5k of them) removing them opens holes and changes
  // the topology that later stages must preserve; decimation collapses them instead.
  bool remove_zero_area_faces = false;
};

struct CleanReport {
  std::size_t raw_vertices = 0;                    // positions in the input
  std::size_t raw_faces = 0;                       // triangles in the input
  std::size_t raw_repeated_index_faces = 0;        // of those, with a repeated index as indexed
  std::size_t vertices = 0;                        // in the cleaned mesh (after splitting)
  std::size_t faces = 0;                           // in the cleaned mesh
  std::size_t welded_vertices = 0;                 // input positions merged into another one
  std::size_t unreferenced_vertices_removed = 0;   // welded vertices used by no kept face
  std::size_t degenerate_faces_removed = 0;        // repeated index after welding (+ zero area if asked)
  std::size_t zero_area_faces = 0;                 // found (kept unless remove_zero_area_faces)
  std::size_t duplicate_faces_removed = 0;         // same three vertices as an earlier face
  std::size_t non_manifold_edges = 0;              // as found after welding, before repair
  std::size_t non_manifold_vertices = 0;           // as found after welding, before repair
  std::size_t orientation_conflict_edges = 0;      // as found: edges whose two faces disagree
  std::size_t vertices_split = 0;                  // copies added to make vertices manifold
  std::size_t faces_removed_for_non_manifold = 0;  // last resort when splitting did not suffice
  std::size_t faces_flipped = 0;                   // to make orientation consistent
  std::size_t edges_cut_for_orientation = 0;       // non-orientable components cut open
  int repair_rounds = 0;                           // split/orient passes run (0 for a clean mesh)
};

struct CleanResult {
  TriangleMesh mesh;
  CleanReport report;
  MeshTopology input_topology;  // welded, before duplicate removal and repair (SOURCES.md "welded")
  MeshTopology topology;        // of the cleaned mesh
  // The way back to the raw mesh, for what readers found per raw vertex and face (core/appearance.h).
  // Welding merges raw vertices with equal positions but different UVs, colours or normals, so the
  // link is per face corner: raw_corners[f][k] is the raw vertex corner k of cleaned face f came
  // from (in the cleaned face's corner order, after any orientation flip), raw_face[f] the raw face.
  std::vector<std::array<VertexId, 3>> raw_corners;
  std::vector<FaceId> raw_face;
};

// Errors: empty_input, index_out_of_range, non_finite_position, invalid_option, no_triangles,
// non_manifold (repair off), non_manifold_repair_failed.
Result<CleanResult> clean_mesh(const TriangleMesh& raw, const CleanOptions& options = {});

}  // namespace pdemesh
