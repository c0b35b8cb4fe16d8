// The `pdemesh info --json` document of a cleaned mesh. Shared by the CLI and the pipeline's
// report.json, so both say the same.
#pragma once

#include <string>

#include "core/clean.h"

namespace pdemesh {

// Stable keys: raw_vertices, vertices, faces, components, boundary_loops, genus,
// non_manifold_edges, non_manifold_vertices, degenerate_faces_removed, duplicate_faces_removed,
// bbox_min, bbox_max, bbox_diagonal, ...; the headline topology is the welded mesh as found,
// "repaired" the mesh the pipeline uses.
std::string mesh_info_json(const CleanResult& cleaned);

}  // namespace pdemesh
