// Patch layout on the original surface (PIPELINE.md §2; paper §2.3): every base edge becomes a path
// on the original surface between its two base vertices, and the original is cut along all paths
// into one patch per base face, each a topological disk bounded by exactly its three paths.
//
// Validity comes by construction (Praun, Sweldens, Schröder 2001, "Consistent mesh
// parameterizations"): boundary chains first, then a spanning tree of the base edges, then the rest,
// shortest first; each path is traced on the original already cut open along the accepted paths and
// leaves / arrives in the sector the base mesh's rotation order asks for. After each path whose
// outcome is not forced, the cut original is compared with the cut base mesh (per component: Euler
// characteristic, boundary loops and which base-vertex sectors it holds).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/mesh.h"
#include "core/patch.h"
#include "core/status.h"

namespace pdemesh {

class GeodesicSolver;

struct LayoutInput {
  // Cleaned: manifold, consistently oriented, may have boundaries / several components.
  const TriangleMesh* original = nullptr;
  // Base mesh faces, as ORIGINAL vertex ids, oriented like the original.
  std::vector<Triangle> base_faces;
  // Decimation forest: original vertex -> vertex it collapsed into, kInvalidId for base vertices.
  // May be empty (then the forest-restricted fallback is not available).
  std::vector<VertexId> collapsed_into;
  // Optional: an exact-geodesic solver already built on `original` (its precomputation depends
  // only on the original, so the pipeline builds it while the base mesh is decimated). Not owned;
  // the layout runs its propagations on it. Null: the layout builds its own.
  GeodesicSolver* geodesic_solver = nullptr;
  // Patch boundaries given in advance (sharp features, DecimateResult::feature_paths): chains of
  // original edges, as original vertex ids, each between the two vertices of a base edge and
  // through no other base vertex. Taken as they are, like boundary chains, and never re-cut; a
  // chain that is no base edge's, or crosses an accepted one, is left out (LayoutStats counts it).
  std::vector<std::vector<VertexId>> fixed_paths = {};
};

// The measurements behind these defaults: docs/decisions/layout.md.
struct LayoutOptions {
  // Threads for the per-base-vertex geodesic propagations (independent: each thread has its own
  // solver); 0 = all cores. The cut itself is sequential by construction.
  int threads = 0;
  // Try the exact geodesic (core/geodesic.h) first and keep it where it passes the layout rules;
  // false: every interior path is an edge-graph shortest path on the progressively cut surface.
  // With a decimation forest, each propagation is restricted to the forest regions of its source
  // base vertex and that vertex's base neighbours (and stops once its targets are settled).
  bool use_geodesics = true;
  // A geodesic crossing within this fraction of an edge's length of one of its end vertices is
  // snapped onto that vertex (dimensionless). Avoids sliver triangles from near-vertex crossings.
  double snap_fraction = 1e-4;
  // Compare the cut original with the cut base mesh after each path whose topology is not forced
  // (components that are not disks). Off only for experiments: the final patch checks stay on.
  bool check_topology = true;
  // Replace each edge-graph fallback path by the exact geodesic inside a corridor of faces around
  // it, where that passes every layout check (see try_straightened in layout_edge_paths.cpp):
  // edge paths zigzag and make sliver triangles in the fine levels. Needs use_geodesics.
  bool straighten_fallbacks = true;
  // Once every path is in place, replace each fallback path by the diagonal of its two patches
  // mapped onto a square (see layout_recut.cpp): a fallback runs beside the neighbour whose geodesic
  // it could not cross, and the thin wedge between them makes slivers in every level. Needs
  // use_geodesics: re-cutting an edge-path layout, all fallbacks, costs more than the layout.
  bool recut_fallbacks = true;
  // Then re-cut paths at patch corners thinner than 12 degrees (and than half the base triangle's
  // angle there), the same way: two geodesics from one base vertex may run side by side.
  bool recut_thin_corners = true;
  // And paths at patch corners wider than 160 degrees (and than the base triangle's angle there
  // by 15): every level's corner triangle there is a cap (bunny_hr.draco.glb: a 171-degree
  // corner, level-3 min Q 0.086).
  bool recut_wide_corners = true;
  // And the most bulging side of a base face whose level-1 middle triangle (its sides' midpoints)
  // has Q below 0.15 and below half the base face's (suzanne: level-1 min Q 0.018).
  bool recut_bulging_sides = true;
  // Give up (layout_too_complex) once the cut mesh holds more than this many inserted points per
  // original vertex, plus 65,536. An edge path squeezed between accepted paths runs through the
  // refinement points beside them, and its own refinement triples those points for the next one.
  // Once that starts it passes any limit within seconds (2CylinderEngine.gltf, 57k vertices: 3.0M
  // points after 13 s), and the rest is slow: 2CylinderEngine.glb's whole layout took 266 s and
  // 1.7 GB for 3.0M points. Without it: at most 9.8 per vertex (both engine files on the bases
  // that lay out), beetle.obj 6.2, the scans below 1.5. 0 = no limit.
  double max_inserted_per_vertex = 16;
};

struct LayoutPath {
  VertexId base_a = kInvalidId;  // original vertex ids, base_a < base_b
  VertexId base_b = kInvalidId;
  std::vector<VertexId> vertices;    // ids in cut_mesh, from base_a to base_b
  std::vector<double> arc_fraction;  // 0 .. 1 along the path (arc length), same length as vertices
  enum class Kind { geodesic, fallback, boundary, fixed } kind = Kind::fallback;
};

struct LayoutStats {
  std::size_t patches = 0;
  std::size_t paths = 0;
  std::size_t geodesic_paths = 0;    // exact geodesic kept as is
  std::size_t fallback_paths = 0;    // edge-graph path on the cut surface (geodesic refused or off)
  std::size_t boundary_paths = 0;    // base edges on the mesh boundary: the boundary chain
  std::size_t fixed_paths = 0;       // base edges given their chain (LayoutInput::fixed_paths)
  std::size_t fixed_refused = 0;     // given chains left out (no such base edge, or in the way)
  std::size_t points_inserted = 0;   // cut_mesh vertices that are not original vertices
  std::size_t non_disk_patches = 0;  // patches failing the disk / corner / side checks (0 on success)
  double area_relative_error = 0;    // |sum of patch areas - original area| / original area
  double seconds = 0;                // wall time of build_layout
  double geodesic_seconds = 0;       // of which: exact geodesic propagations and tracing
  double extract_seconds = 0;        // of which: cutting into patches and checking them
  double recut_seconds = 0;          // of which: re-cutting fallbacks and thin corners (recut_paths)
  // Why geodesics were refused (each refused geodesic counts once, under its first reason).
  std::size_t geodesic_refused_cut = 0;       // touched or crossed the cut / another base vertex
  std::size_t geodesic_refused_sector = 0;    // left or arrived in the wrong sector
  std::size_t geodesic_refused_topology = 0;  // cut original no longer matched the cut base
  std::size_t geodesic_unavailable = 0;       // solver failed or gave no path
  std::size_t geodesic_windows = 0;           // windows created by all propagations (solver effort)
  std::size_t topology_checks = 0;            // cut-original vs cut-base comparisons run
  std::size_t topology_rejections = 0;        // candidate paths undone by such a comparison
  std::size_t straightened_paths =
      0;  // fallbacks replaced by a corridor geodesic (counted in fallback_paths)
  std::size_t recut_paths =
      0;  // fallbacks replaced by the diagonal of their two patches (counted in fallback_paths)
  std::size_t recut_wide_corners = 0;  // paths re-cut to narrow a patch corner wider than 160 degrees
  std::size_t recut_bulging_sides =
      0;  // paths re-cut to straighten a side that flattens level 1's middle triangle
  std::size_t recut_presolved = 0;          // re-cut attempts whose square map was solved ahead, in parallel
  std::size_t forest_restricted_paths = 0;  // fallbacks restricted to the forest regions of the two faces
  std::size_t deferred_edges = 0;           // edges retried after later edges were accepted
  std::size_t ripped_paths = 0;  // accepted paths taken out again around edges no path fitted (re-traced)
  std::size_t refinement_splits = 0;  // edges split so that every sector has a free edge
};

struct PatchLayout {
  TriangleMesh cut_mesh;           // original with path points inserted (no vertex duplicated)
  std::vector<LayoutPath> paths;   // one per base edge
  std::vector<FaceId> face_patch;  // cut_mesh face -> base face index (patch id)
  // One per base face, same order as base_faces; sides follow the base face's (a, b, c) order and
  // carry side_fractions from the path's arc_fraction.
  std::vector<PatchDisk> patches;
  std::vector<std::array<std::uint32_t, 3>> face_paths;  // base face -> path index of sides 0, 1, 2
  // Where the cut mesh lies on the original (inserting path points splits original faces): per
  // cut_mesh face the original face it is part of, and per cut_mesh vertex its point on the
  // original (at_vertex / on_edge(a, b, t) with a < b / in_face). The baker maps texels through them.
  std::vector<FaceId> cut_face_original;
  std::vector<SurfacePoint> cut_vertex_original;
  LayoutStats stats;
};

// Errors (stable codes):
//   invalid_input: layout_bad_input (null mesh, ids out of range, repeated corners),
//     layout_non_manifold (original or base mesh not manifold / not consistently oriented),
//     layout_boundary_mismatch (a base boundary edge does not follow an original boundary chain,
//     or an original boundary loop holds no base vertex);
//   cannot_process: layout_invalid (no valid set of paths found: names the base edge),
//     layout_too_complex (the cut mesh outgrew LayoutOptions::max_inserted_per_vertex), and
//     layout_invalid_patch (the final cut failed a disk / corner / side / area check);
//   internal: layout_internal (a broken invariant of the construction).
Result<PatchLayout> build_layout(const LayoutInput& input, const LayoutOptions& options = {});

}  // namespace pdemesh
