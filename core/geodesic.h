// Exact geodesic distances and shortest paths on a triangle mesh (PIPELINE.md §2).
//
// Two exact methods (GeodesicMethod), both built on "windows": intervals of an edge whose distance
// field comes from one source unfolded into the plane of the edge's face; saddle, boundary and
// degenerate-neighbourhood vertices restart the front as pseudo-sources.
// - windows: Surazhsky, Surazhsky, Kirsanov, Gortler, Hoppe, "Fast exact and approximate geodesics
//   on meshes" (SIGGRAPH 2005), the practical form of Mitchell-Mount-Papadimitriou's continuous
//   Dijkstra. Windows are propagated across faces in order of their minimum distance, and the
//   overlapping windows of an edge are trimmed so each point keeps the shorter one: the exact field
//   on every edge, in order, so queries stop early at targets or a distance.
// - front: vertex-oriented triangle propagation after Qin, Han, Yu, Yu, Zhang, "Fast and exact
//   discrete geodesic computation based on triangle-oriented wavefront propagation" (SIGGRAPH
//   2016). A face is crossed by the batch of windows waiting on one of its edges, in the order in
//   which vertices settle; exact at the vertices, about 3x faster over a whole mesh.
//
// Input: a triangle mesh whose edges have at most two faces (a cleaned mesh: core/clean.h). It may
// have boundaries, zero-area and needle triangles, zero-length edges. Orientation is not used (the
// unfolding is intrinsic), so an inconsistently oriented mesh still gives correct distances.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "core/status.h"

namespace pdemesh {

// How a propagation is computed. Both are exact at the vertices and give the same paths.
enum class GeodesicMethod : std::uint8_t {
  // `front` for a full propagation from a vertex (no targets, max_distance or face mask),
  // `windows` otherwise.
  automatic,
  // Surazhsky et al.'s windows (MMP): the exact distance field on every edge, in order of
  // distance, so it can stop early at targets or a distance.
  windows,
  // Vertex-oriented triangle propagation after Qin, Han, Yu, Yu, Zhang (SIGGRAPH 2016): windows
  // cross faces in batches, in the order in which the vertices settle; exact at the vertices only,
  // about 3x faster over a whole mesh. Full propagations from a vertex only (else geodesic_bad_option).
  front,
};

struct GeodesicOptions {
  GeodesicMethod method = GeodesicMethod::automatic;
  // Stop as soon as every listed vertex has its final distance (empty: propagate over the whole
  // reachable surface). Other vertices then hold upper bounds only.
  std::vector<VertexId> targets;
  // Do not propagate beyond this geodesic distance (mesh units); vertices farther away come out as
  // infinity.
  double max_distance = std::numeric_limits<double>::infinity();
  // Cap on windows created (0 = no cap). Reaching it stops the propagation early (result says so).
  std::size_t max_windows = 0;
  // Restrict propagation to these faces: empty = all faces, else one flag per face (non-zero =
  // allowed). The edges between allowed and forbidden faces act as boundary.
  std::vector<std::uint8_t> allowed_faces;
  // The same restriction as a list of the allowed faces (repeats are fine); its cost is
  // proportional to the list, not to the mesh. Non-empty: used instead of allowed_faces (giving
  // both is geodesic_bad_face_mask).
  std::vector<FaceId> allowed_face_list;
  // With targets: only the targets' distances and paths are wanted, so windows that lie on no
  // shortest path to a target are dropped (an ellipse test around each target). The targets and
  // trace_path to them stay exact; other vertices hold upper bounds only (settled_distance is 0).
  bool targets_only = false;
  // Fill GeodesicResult::distance (one entry per vertex). False: it stays empty and the distances
  // are read with GeodesicSolver::vertex_distance(), so a query costs what it touches, not the mesh size.
  bool dense_distance = true;
  // The windows method frees an edge's windows once the front has passed it (exact: every later
  // window is longer there); bunny_hr: 15k alive at most instead of 1.25 M. False keeps them all.
  bool retire_passed_edges = true;
};

struct GeodesicResult {
  // Per vertex; infinity where unreachable (or beyond max_distance). Empty when
  // GeodesicOptions::dense_distance is false.
  std::vector<double> distance;
  bool complete = false;         // every vertex distance is final (the front ran out)
  bool targets_settled = false;  // every requested target has its final distance
  // "exhausted" (front ran out), "targets_settled", "max_distance", "window_cap".
  std::string stop_reason;
  double settled_distance = 0;         // all vertices with distance <= this are final
  std::size_t windows_created = 0;     // including the pieces made by trimming
  std::size_t windows_propagated = 0;  // windows pushed across a face
  std::size_t windows_peak = 0;        // most windows alive at once (memory driver)
  // Edges whose windows were freed behind the front (retire_passed_edges), and windows that still
  // reached one without being provably longer (0 in every mesh measured; work, not exactness).
  std::size_t edges_retired = 0;
  std::size_t retire_fallbacks = 0;
  std::size_t pseudo_sources = 0;  // vertices that restarted the front
  double seconds = 0;              // wall time of the propagation
  std::string method;              // "windows" or "front": the method that ran
};

// Precomputes the mesh adjacency once (edges, edge->faces, opposite vertices, corner angles,
// saddle/boundary flags) and then answers many single-source queries. Not thread-safe: one solver
// per thread (the mesh precomputation can be shared by constructing several solvers).
class GeodesicSolver {
 public:
  explicit GeodesicSolver(const TriangleMesh& mesh);
  ~GeodesicSolver();
  GeodesicSolver(GeodesicSolver&&) noexcept;
  GeodesicSolver& operator=(GeodesicSolver&&) noexcept;
  GeodesicSolver(const GeodesicSolver&) = delete;
  GeodesicSolver& operator=(const GeodesicSolver&) = delete;

  // A new solver for the same mesh (e.g. one per thread) with this one's precomputation copied
  // instead of recomputed, and no query state.
  GeodesicSolver copy_precomputation() const;

  // Whether the mesh was usable. Errors: geodesic_index_out_of_range, geodesic_non_finite_position,
  // geodesic_non_manifold_edge (an edge with more than two faces).
  const Status& status() const;

  // Single-source propagation from a vertex. Errors: the construction error, geodesic_bad_source,
  // geodesic_bad_target, geodesic_bad_face_mask, geodesic_bad_option, geodesic_out_of_memory.
  Result<GeodesicResult> propagate(VertexId source, const GeodesicOptions& options = {});
  // From any surface point (vertex, point on an edge, point inside a face).
  Result<GeodesicResult> propagate(const SurfacePoint& source, const GeodesicOptions& options = {});

  // Shortest path from `target` back to the source of the last propagate(), as surface points:
  // target vertex first, source last; straight inside every face and across every edge when the two
  // faces are unfolded; it passes through vertices only where the geodesic does (saddle or boundary
  // vertices, or exactly along a straight line through a vertex). Errors: geodesic_no_propagation,
  // geodesic_bad_target, geodesic_unreachable, geodesic_target_not_settled, geodesic_trace_failed.
  Result<std::vector<SurfacePoint>> trace_path(VertexId target) const;

  // Distance of vertex v in the last propagate() (as GeodesicResult::distance would hold it);
  // infinity before any propagation or for an out-of-range v.
  double vertex_distance(VertexId v) const;
  // Vertices the last propagate() gave a distance (finite or not yet final), in no order.
  const std::vector<VertexId>& reached_vertices() const;

  // Mesh statistics from the precomputation.
  std::size_t edge_count() const;
  std::size_t boundary_edge_count() const;
  std::size_t saddle_vertex_count() const;         // interior, angle sum > 2 pi
  std::size_t pseudo_source_vertex_count() const;  // saddle + boundary + next to degenerate faces

 private:
  GeodesicSolver() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One-off: builds a solver and propagates once.
Result<GeodesicResult> exact_geodesic_distances(const TriangleMesh& mesh, VertexId source,
                                                const GeodesicOptions& options = {});

// Length of a polyline of surface points (sum of straight 3D segments).
double path_length(const TriangleMesh& mesh, const std::vector<SurfacePoint>& path);

}  // namespace pdemesh
