// Stage 6: subdivision-connectivity levels 0..L of a base mesh (PIPELINE.md §6; paper §2.6).
//
// Level k puts one uniform mask on every base face: the barycentric grid points (i, j, l) / 2^k,
// i + j + l = 2^k, triangulated regularly into 4^k faces with the base face's orientation. Where the
// points land in 3D is the caller's business (a LevelEvaluator: through the PDE patch, or through the
// inverse parameterization onto the original surface); this stage owns the connectivity.
//
// Vertex identity is global: base vertices are shared, the 2^k - 1 points of a base edge are shared
// by its two faces (parameterised from the edge's lower base-vertex id to the higher, so both faces
// ask for the same point), interior points belong to their face. Each point is evaluated exactly
// once, so a level is watertight wherever the base mesh is closed.
//
// Numbering is NESTED: level k's vertices are the first vertices of level k+1 at bit-identical
// positions (only the finest grid is evaluated; coarser levels are prefixes of it). Order:
//   base vertices 0..n-1; then, for k = 1..L, the points new at level k: first the edge points
//   (base edge by edge index, increasing t from the lower id), then the interior points (base face
//   by face, row by row of the face's grid).
// Faces are nested too: faces 4t..4t+3 of level k+1 are the four children of face t of level k
// (corner children at corners 0, 1, 2 of the parent, then the middle one).
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <functional>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

// Where the grid points go in 3D. All three are called from several threads at once (option
// `threads`); they must be thread-safe and pure (same answer for the same arguments). vertex and
// edge are called once per point; interior also at the trial barycentrics of the relaxation.
struct LevelEvaluator {
  std::function<Vec3(VertexId base_vertex)> vertex;
  // Point of base edge (a, b), a < b, at fraction t in (0, 1) from a.
  std::function<Vec3(VertexId a, VertexId b, double t)> edge;
  // Point strictly inside base face f; barycentric weights of the face's corners in their order.
  std::function<Vec3(FaceId f, const std::array<double, 3>& barycentric)> interior;
};

// The measurements behind these defaults: docs/decisions/resample.md.
struct ResampleOptions {
  int levels = 4;   // finest level L (0..10); level k has faces * 4^k faces
  int threads = 0;  // worker threads for the evaluations; 0 = all cores
  // Relaxation of the interior points (beyond the paper): where the inverse parameterization is
  // strongly non-uniform (next to a zigzag or kinked patch side) the uniform mask maps to slivers.
  // A point with an incident sliver (Q < 0.15) moves within its base face where that raises its
  // incident minimum Q at every level it belongs to; edge points and base vertices stay, so nesting
  // and watertightness hold. At most this many sweeps; 0 = the uniform mask, bit for bit.
  int relax_iterations = 8;
  // Interior points new at levels 1..relax_levels may move (the finer ones stay where the uniform
  // mask puts them).
  int relax_levels = 10;
  const std::atomic<bool>* cancel = nullptr;  // raised by another thread: stop, return `canceled`
};

struct ResampleResult {
  std::vector<TriangleMesh> levels;  // levels[k] for k = 0..L
  // Origin of every vertex of the finest level on the base mesh (level k uses the first
  // levels[k].vertex_count() entries): SurfacePoint::at_vertex(base vertex), on_edge(a, b, t) with
  // a < b, or in_face(base face, barycentric).
  std::vector<SurfacePoint> origins;
  std::size_t base_edges = 0;
  std::size_t boundary_edges = 0;  // base edges with one face
  std::size_t evaluations = 0;     // evaluator calls (finest level's vertex count + relaxation trials)
  std::size_t relax_moves = 0;     // relaxation moves taken (points moved, summed over sweeps)
  std::size_t relax_refused =
      0;  // points with a sliver for which no improving move was found (summed over sweeps)
  int threads_used = 0;
};

// Barycentric weights, w.r.t. face's corners in order, of the point at fraction t from a to b on the
// face's side (a, b) (either direction); all zeros when (a, b) is not a side of the face. Lets an
// evaluator answer LevelEvaluator::edge through one of the two faces' own parameterizations.
inline std::array<double, 3> edge_barycentric(const Triangle& face, VertexId a, VertexId b, double t) {
  std::array<double, 3> w{};
  for (int s = 0; s < 3; ++s) {
    const int n = (s + 1) % 3;
    if ((face[s] == a && face[n] == b) || (face[s] == b && face[n] == a)) {
      // a gets 1 - t and b gets t in both directions, so the weights are bit-identical whichever
      // face is asked.
      w[face[s] == a ? s : n] = 1.0 - t;
      w[face[s] == a ? n : s] = t;
      return w;
    }
  }
  return w;
}

// \pre base_faces index vertices 0..base_vertex_count-1, every vertex used by some face.
// Errors: invalid_option "resample_invalid_levels" (levels outside 0..10, or the finest level would
// exceed 2^31 faces); invalid_input "resample_bad_vertex_id", "resample_degenerate_face" (a face
// repeats a vertex), "resample_unused_vertex", "resample_non_manifold_edge" (an edge in more than two
// faces), "resample_inconsistent_orientation" (an edge used twice in the same direction);
// invalid_input "resample_missing_evaluator"; cannot_process "resample_non_finite_position" (an
// evaluator returned NaN/inf), "resample_evaluator_failed" (an evaluator threw); too_large
// "resample_out_of_memory"; canceled "canceled".
Result<ResampleResult> resample_levels(std::size_t base_vertex_count, const std::vector<Triangle>& base_faces,
                                       const LevelEvaluator& evaluator, const ResampleOptions& options = {});

}  // namespace pdemesh
