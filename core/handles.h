// Topological noise removal (issue 20 item 3; the idea of Guskov & Wood 2001, "Topological noise
// removal"): an opt-in repair before decimation that removes handles and tunnels whose shortest
// non-contractible loop is shorter than a given size, so a scan's tiny handles (the dragon: genus 55,
// loops a fraction of an edge long) no longer pin the decimation far above its target.
//
// Balls are grown from seeds spread over the surface; a ball that is not a disk holds a short loop
// that the rest of the surface does not bound. The smallest such ball (Dijkstra on edges), or a thin
// band around the loop it closed, is cut out when the rest stays connected (a cut that would split
// off a thin finger changes the component count, not the genus: refused), and every hole left is
// filled with a faired disk. The paper keeps the topology: off by default.
#pragma once

#include <cstddef>
#include <optional>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"
#include "core/topology.h"

namespace pdemesh {

struct HandleOptions {
  // Loops shorter than this percentage of the bounding-box diagonal are removed; 0 = nothing is
  // done (the input comes back unchanged).
  double size_percent = 0;
  // Passes over the surface; after the first only near the previous pass's cuts. A pass that cuts
  // nothing ends the repair early.
  int max_passes = 4;
  // Smoothing steps of the new fill vertices per refinement round (uniform Laplacian: a membrane
  // spanning the hole's rim).
  int fill_smoothing_steps = 8;
  int threads = 0;  // for the screen over the whole surface; 0 = all cores
  // Also remove pockets: a piece behind a neck shorter than the size and many times larger than a
  // disk on it (a bubble; it keeps the topology but pins the decimation like a handle). Off: on
  // the dragon it brought the strict base from 13,274 to 11,994 faces only, and the removed pieces
  // (up to a ball's extent) put level 4 at 1.76 % Hausdorff instead of 0.78 %
  // (docs/decisions/handles.md).
  bool pockets = false;
};

struct HandleResult {
  TriangleMesh mesh;  // the input's kept faces first (in input order), then the fill faces
  // Per output face: the input face it is (kept faces) or, for a fill face, an input face on the
  // rim of its hole (so per-face attributes such as a material can be carried over).
  std::vector<FaceId> face_origin;
  std::size_t fill_face_begin = 0;  // faces from here on are fill faces
  // Per output vertex: the input vertex it is, or kInvalidId for a new fill vertex.
  std::vector<VertexId> vertex_origin;

  std::optional<int> genus_before, genus_after;  // nullopt: not a manifold (nothing is done then)
  std::size_t handles_removed = 0;               // genus decrease, summed over the cuts
  std::size_t cuts = 0;                          // regions cut out and filled
  // Of the cuts: a band across a thin tube (an annulus: a tunnel closed off) and a region that
  // held a whole handle (the ball had genus itself).
  std::size_t band_cuts = 0, enclosed_cuts = 0;
  // Pockets: pieces behind a neck shorter than the size, many times larger than a disk on it (a
  // scan's bubbles; each pins the decimation as a triangle of edges that bounds no face).
  std::size_t pockets_removed = 0;
  std::size_t refused_separating = 0;  // short loops kept because a cut would split the surface
  std::size_t refused_boundary = 0;    // balls that reached an open boundary (left as they are)
  std::size_t seeds = 0;               // balls grown, over all passes
  std::size_t candidates = 0;          // of the screen's balls, those that were not disks
  int passes = 0;
  std::size_t faces_removed = 0, faces_added = 0, vertices_added = 0;
  double seconds = 0;
};

// The input must be edge- and vertex-manifold and consistently oriented (what clean_mesh makes).
// Errors: invalid_option (invalid_remove_handles), invalid_input (not_manifold), internal
// (handle_removal_inconsistent: the result's Euler characteristic does not match the cuts).
// `topology`: analyze_topology(mesh) when the caller has it (the cleaning stage measured it).
Result<HandleResult> remove_handles(const TriangleMesh& mesh, const HandleOptions& options,
                                    const MeshTopology* topology = nullptr);

}  // namespace pdemesh
